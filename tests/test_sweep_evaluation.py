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
    assert aggregate["files"]["evaluation_figure"].endswith("evaluation.png")
    before = {p.name: json.loads((sweep.point_folder(p) / "summary.json").read_text())["estimators"]
              for p in sweep.points}
    assert main(["summarize", str(path)]) == 0                 # summaries again from the logs
    assert "2 of 2 point(s) summarized again" in capsys.readouterr().err
    for point in sweep.points:
        got = json.loads((sweep.point_folder(point) / "summary.json").read_text())["estimators"]
        assert got == before[point.name], f"{point.name}: the same log must give the same summary"
    assert (sweep.folder / "evaluation.png").stat().st_size > 10_000, "the frozen-evaluation figure"


def test_the_evaluation_figure_draws_every_variant_and_skips_an_unevaluated_sweep(tmp_path):
    """Variants (e.g. the strategies of config/sweep_strategies.yaml) side by side at each point."""
    from types import SimpleNamespace

    from turbswim_ros.sweep.figure import evaluation_figure

    def record(smart, naive):
        ratio = smart / naive
        return {"smart_tau_omega": {"mean": smart, "low": smart - 2, "high": smart + 2},
                "naive_tau_omega": {"mean": naive, "low": naive - 3, "high": naive + 3},
                "ratio_smart_over_naive": {"mean": ratio, "low": ratio - 0.05, "high": ratio + 0.05}}
    rows = []
    for k, (variant, vs, b, smart) in enumerate([("adversarial_q", 1.0, 0.5, 40.0), ("surfing", 1.0, 0.5, 45.0),
                                                 ("adversarial_q", 2.0, 2.0, 20.0), ("surfing", 2.0, 2.0, 30.0)]):
        folder = tmp_path / f"p{k}"
        (folder / "evaluation").mkdir(parents=True)
        (folder / "evaluation" / "evaluation.json").write_text(json.dumps(record(smart, 55.0)))
        rows.append(SimpleNamespace(folder=str(folder), variant=variant, swim_speed_ratio=vs,
                                    reorientation_ratio=b))
    path = evaluation_figure(rows, tmp_path / "evaluation.png", title="strategies")
    assert path is not None and path.stat().st_size > 10_000
    bare = [SimpleNamespace(folder=str(tmp_path / "none"), variant="v", swim_speed_ratio=1.0,
                            reorientation_ratio=0.5)]
    assert evaluation_figure(bare, tmp_path / "no.png") is None and not (tmp_path / "no.png").exists()
