"""``sweep aggregate A B C.csv --out D``: seeds from several folders, hosts or points.csv files, as one sweep.

* The combined aggregate equals the aggregate of one folder holding every
  point (the same rows, the same groups to the last bit), whatever the split.
* A ``points.csv`` gives back its rows to the last bit (floats are written
  with ``repr``), without a folder: its runs count in the tables, not in the
  figures' arrivals.
* A point found in two sources counts once when its numbers agree; different
  numbers, or seeds of different windows in one (Ṽ_s, B̃), are refused by name.
"""

from __future__ import annotations

import dataclasses
import json
import math
import shutil

import pytest

from test_sweep import _hand_made_point, _with_estimators
from turbswim_ros.sweep.aggregate import aggregate, inset_data, learning_data
from turbswim_ros.sweep.sources import SourceConflict, read_points_csv, read_sources

# KM ⟨T⟩ (smart, naive) of seeds 1..5 at two points: ratios differ per seed, so any lost or doubled
# seed moves the group's mean and interval
POINTS = {(1.0, 0.5): {1: (10.0, 20.0), 2: (12.0, 21.0), 3: (11.0, 19.0), 4: (13.0, 18.5), 5: (9.5, 22.0)},
          (2.0, 0.5): {1: (6.0, 6.5), 2: (6.2, 6.1), 3: (5.9, 6.6), 4: (6.4, 6.3), 5: (6.1, 6.2)}}


def make_points(folder, seeds, points=POINTS) -> None:
    for (vs, b), by_seed in points.items():
        for seed in seeds:
            smart, naive = by_seed[seed]
            _hand_made_point(folder / "points", seed, smart + 1.0, 0.5, naive + 1.0, 0.5, vs=vs, b=b)
            _with_estimators(folder / "points" / f"Vs{vs:.2f}_B{b:.2f}_seed{seed}", (smart, naive),
                             (0.8 * smart / naive, 1.2 * smart / naive), "block bootstrap (12 blocks)")


def numbers(rows):
    """Rows without where they were read (folder, source): what the tables are made of."""
    return sorted((dataclasses.replace(r, folder="", log="", source="") for r in rows), key=lambda r: r.name)


def same_groups(a, b) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b):
        for field, u in dataclasses.asdict(x).items():
            v = getattr(y, field)
            assert u == v or (isinstance(u, float) and math.isnan(u) and math.isnan(v)), (field, u, v)


def test_folders_and_a_points_csv_combined_equal_one_folder_of_every_point(tmp_path):
    make_points(tmp_path / "all", [1, 2, 3, 4, 5])
    whole = aggregate(tmp_path / "all", figures=False)
    make_points(tmp_path / "host_a", [1, 2])
    make_points(tmp_path / "host_b", [3, 4])
    make_points(tmp_path / "gone", [5])
    kept = aggregate(tmp_path / "gone", figures=False).files["points_csv"]   # the run folder is lost after
    shutil.rmtree(tmp_path / "gone" / "points")
    combined = aggregate([tmp_path / "host_a", tmp_path / "host_b", kept], tmp_path / "combined", figures=False)
    assert numbers(combined.rows) == numbers(whole.rows)
    same_groups(combined.groups, whole.groups)
    assert [g.n_seeds for g in combined.groups] == [5, 5]
    sources = {r.seed: r.source for r in combined.rows if r.swim_speed_ratio == 1.0}
    assert sources[1] == str(tmp_path / "host_a") and sources[3] == str(tmp_path / "host_b")
    assert sources[5].startswith(str(kept)) and "gone" in sources[5]
    assert all(r.folder == "" for r in combined.rows if r.seed == 5), "a csv row has no folder here"
    written = json.loads(combined.files["aggregate_json"].read_text())
    assert written["sources"] == [str(tmp_path / "host_a"), str(tmp_path / "host_b"), str(kept)]
    # and the combined points.csv is itself a source: aggregated again, the same groups
    again = aggregate(combined.files["points_csv"], tmp_path / "again", figures=False)
    same_groups(again.groups, whole.groups)
    # with a folder of the same runs after it, each row keeps the copy that has its folder
    both = read_sources([combined.files["points_csv"], tmp_path / "host_a"])
    kept = {r.seed: r.folder for r in both.rows if r.swim_speed_ratio == 1.0}
    assert kept[1].startswith(str(tmp_path / "host_a")) and kept[3] == "" and len(both.duplicates) == 4


def test_a_points_csv_gives_back_its_rows_to_the_last_bit(tmp_path):
    make_points(tmp_path / "a", [1, 2, 3])
    made = aggregate(tmp_path / "a", figures=False)
    read = read_points_csv(made.files["points_csv"])
    assert numbers(read) == numbers(made.rows)
    assert any(r.ratio_km_interval == "block bootstrap (12 blocks)" for r in read)
    assert all(isinstance(r.seed, int) and isinstance(r.smart_arrivals, int) for r in read)
    assert inset_data(read, "default", 1.0, 0.5) is None, "a csv row has no arrivals to pool"
    assert learning_data(read, "default", 1.0, 0.5) == []


def test_a_point_in_two_sources_counts_once_if_its_numbers_agree_and_is_refused_if_not(tmp_path, capsys):
    from turbswim_ros.cli.sweep import main

    make_points(tmp_path / "a", [1, 2, 3])
    make_points(tmp_path / "b", [3, 4])                     # seed 3 twice, the same run (as copied)
    (tmp_path / "b" / "points" / "Vs1.00_B0.50_seed3" / "completed.json").write_text(
        json.dumps({"wall_s": 999.0, "log": "run.mcap"}))    # another wall time: still the same run
    read = read_sources([tmp_path / "a", tmp_path / "b"])
    assert sorted(read.duplicates) == ["Vs1.00_B0.50_seed3", "Vs2.00_B0.50_seed3"]
    assert sorted(r.seed for r in read.rows if r.swim_speed_ratio == 1.0) == [1, 2, 3, 4]
    assert main(["aggregate", str(tmp_path / "a"), str(tmp_path / "b"), "--out", str(tmp_path / "ab"),
                 "--no-figures"]) == 0
    assert "counted once: Vs1.00_B0.50_seed3" in capsys.readouterr().err

    _with_estimators(tmp_path / "b" / "points" / "Vs1.00_B0.50_seed3", (11.5, 19.0), (0.5, 0.7), "block bootstrap")
    with pytest.raises(SourceConflict, match=r"Vs1.00_B0.50_seed3: .*\ba\b.* and .*\bb\b.* differ in .*smart_km_T"):
        read_sources([tmp_path / "a", tmp_path / "b"])
    assert main(["aggregate", str(tmp_path / "a"), str(tmp_path / "b"), "--out", str(tmp_path / "ab")]) == 2
    assert "one run cannot have two results" in capsys.readouterr().err


def test_seeds_of_other_windows_are_not_averaged_and_several_sources_need_an_output(tmp_path, capsys):
    from turbswim_ros.cli.sweep import main

    make_points(tmp_path / "a", [1, 2])
    make_points(tmp_path / "b", [3])
    meta = tmp_path / "b" / "points" / "Vs1.00_B0.50_seed3" / "point.json"
    record = json.loads(meta.read_text())
    meta.write_text(json.dumps({**record, "training_tau": 600.0}))
    with pytest.raises(SourceConflict, match="training_tau, measurement_tau = .600.0, 50.0."):
        read_sources([tmp_path / "a", tmp_path / "b"])
    assert main(["aggregate", str(tmp_path / "a"), str(tmp_path / "a")]) == 2
    assert "need an output folder (--out)" in capsys.readouterr().err
    assert main(["aggregate", str(tmp_path / "nowhere"), "--out", str(tmp_path / "x")]) == 2
    assert "no such sweep file, sweep folder or points.csv" in capsys.readouterr().err
    (tmp_path / "other.csv").write_text("a,b\n1,2\n")
    assert main(["aggregate", str(tmp_path / "other.csv"), "--out", str(tmp_path / "x")]) == 2
    assert "is not a sweep's points.csv: no column(s)" in capsys.readouterr().err
    good = aggregate(tmp_path / "a", tmp_path / "agg", figures=False).files["points_csv"].read_text().splitlines()
    (tmp_path / "cut.csv").write_text("\n".join([good[0], good[1], good[2][:40]]) + "\n")   # a copy cut short
    assert main(["aggregate", str(tmp_path / "cut.csv"), "--out", str(tmp_path / "x")]) == 2
    assert "cut.csv, line 3:" in capsys.readouterr().err


# docs/reproduction.md 5.14: what the paper's grid over eight seeds says, point by point (Ṽ_s, B̃)
PAPER_GRID_VERDICTS = {
    (0.5, 0.25): "smart faster", (1.0, 0.25): "smart faster", (1.5, 0.25): "not resolved",
    (2.0, 0.25): "not resolved", (0.5, 0.5): "smart faster", (1.0, 0.5): "smart faster",
    (1.5, 0.5): "smart faster", (2.0, 0.5): "smart faster", (0.5, 2.0): "smart faster",
    (1.0, 2.0): "smart faster", (1.5, 2.0): "not resolved", (2.0, 2.0): "smart faster"}


def test_the_shipped_table_of_the_paper_grid_gives_the_verdicts_the_docs_state(tmp_path):
    """The per-run table of docs/reproduction (8 seeds × 12 points), aggregated again from the csv alone:
    every point has its eight seeds, and the verdicts and counts are those docs/reproduction.md states."""
    from pathlib import Path

    shipped = Path(__file__).resolve().parents[1] / "docs" / "reproduction" / "paper_grid_all_seeds_points.csv"
    made = aggregate(shipped, tmp_path, figures=False)
    assert len(made.rows) == 96 and {g.n_seeds for g in made.groups} == {8}
    verdicts = {(g.swim_speed_ratio, g.reorientation_ratio): g.verdict.split(" (")[0] for g in made.groups}
    assert verdicts == PAPER_GRID_VERDICTS
    assert sum(r.ratio_km < 1.0 for r in made.rows) == 88, "the KM ratio is below 1 in 88 of the 96 runs"
    slower = sorted(r.name for r in made.rows if r.ratio_km_low > 1.0)
    assert slower == ["Vs1.50_B0.25_seed1", "Vs1.50_B0.25_seed7", "Vs1.50_B2.00_seed7", "Vs2.00_B0.25_seed8"]
