"""The sweep's evaluation phase: every trained policy frozen on fresh seeds, resumable, tabulated.

* ``sweep evaluate`` writes ``<point>/evaluation/evaluation.json`` for every
  trained point, each evaluation seed a frozen run (no Q update);
* a second call redoes nothing (the records are untouched);
* the aggregate's ``evaluation_table.md`` has one row per (Ṽ_s, B̃) whose
  ratio is the mean of the policies' ratios, with the t interval over them.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from test_sweep import tiny_data, write_sweep
from turbswim_ros.cli.sweep import main
from turbswim_ros.sweep.evaluation import read_evaluation
from turbswim_ros.sweep.grid import read_sweep_file


def test_sweep_evaluate_freezes_every_policy_is_resumable_and_tabulated(tmp_path, capsys):
    data = tiny_data(tmp_path, seeds=[1, 2], swim_speed_ratios=[1.0], reorientation_ratios=[0.5])
    path = write_sweep(tmp_path, data)
    assert main(["run", str(path), "--processes", "2", "--no-aggregate"]) == 0
    sweep = read_sweep_file(path)
    assert main(["evaluate", str(path), "--seeds", "11", "12", "--duration", "6", "--processes", "2"]) == 0
    records = {}
    for point in sweep.points:
        folder = sweep.point_folder(point)
        record = read_evaluation(folder)
        assert record is not None, f"{point.name}: no evaluation record"
        assert [s["seed"] for s in record["seeds"]] == [11, 12]
        for seed in (11, 12):
            summary = json.loads((folder / "evaluation" / f"seed_{seed}" / "summary.json").read_text())
            assert summary["counts"]["q_updates"] == 0, f"{point.name} seed {seed}: the frozen policy learnt"
        records[point.name] = (folder / "evaluation" / "evaluation.json").stat().st_mtime_ns
    out = capsys.readouterr()
    assert "Frozen-policy evaluation" in out.out
    assert main(["evaluate", str(path), "--seeds", "11", "12", "--duration", "6", "--processes", "1"]) == 0
    assert "2 already evaluated, 0 to run" in capsys.readouterr().err, "a second call must redo nothing"
    for point in sweep.points:
        assert (sweep.point_folder(point) / "evaluation" / "evaluation.json").stat().st_mtime_ns == \
            records[point.name], "an evaluated point must not be touched again"
    table = (sweep.folder / "evaluation_table.md").read_text()
    ratios = [read_evaluation(sweep.point_folder(p))["ratio_smart_over_naive"]["mean"] for p in sweep.points]
    assert f"{np.mean(ratios):.3f}" in table, "the group's ratio is the mean over its policies"
    aggregate = json.loads((sweep.folder / "aggregate.json").read_text())
    (group,) = aggregate["evaluation"]
    assert group["ratio"] == pytest.approx(np.mean(ratios)) and group["training_seeds"] == "1 2"
