"""``sweep compare A B``: bitwise twins are identical, statistical twins agree, different sweeps differ.

* ``agree``: equal values are identical; a difference within the combined 95 %
  intervals (|a − b| ≤ z·√(s_a² + s_b²)) agrees; beyond, differs.
* Hand-made sweep folders (the summaries a sweep writes): a copy compares
  identical (exit 0), a shifted copy within its intervals agrees, a shift
  beyond them differs (exit 1) and names the point; points in only one sweep
  are listed; groups compare their ratios over seeds and their verdicts.
"""

from __future__ import annotations

import shutil

import pytest

from test_sweep import _hand_made_point, _with_estimators
from turbswim_ros.sweep.compare import agree, compare_sweeps

SEEDS = {1: (10.0, 20.0), 2: (12.0, 21.0), 3: (11.0, 19.0)}      # KM ⟨T⟩ smart, naive per seed


def make_sweep(folder, scale: float = 1.0, seeds=SEEDS) -> None:
    points = folder / "points"
    for seed, (smart, naive) in seeds.items():
        _hand_made_point(points, seed, smart, 1.0, naive, 1.0)
        _with_estimators(points / f"Vs1.00_B0.50_seed{seed}", (scale * smart, naive), (0.3, 0.9),
                         "block bootstrap")


def test_agreement_law():
    assert agree(1.0, 0.9, 1.1, 1.0, 0.5, 1.5) == "identical"
    # s = 0.1/1.96 each: combined 1.96·√2·0.051 ≈ 0.141
    assert agree(1.0, 0.9, 1.1, 1.13, 1.03, 1.23) == "agree"
    assert agree(1.0, 0.9, 1.1, 1.16, 1.06, 1.26) == "differ"
    assert agree(1.0, float("nan"), float("nan"), 1.1, 1.0, 1.2) == "no interval"


def test_a_copy_is_identical_a_small_shift_agrees_a_large_one_differs(tmp_path):
    make_sweep(tmp_path / "a")
    shutil.copytree(tmp_path / "a", tmp_path / "copy")
    same = compare_sweeps(tmp_path / "a", tmp_path / "copy")
    assert same.all_agree and {p.status for p in same.points} == {"identical"}
    assert [g.status for g in same.groups] == ["identical"]

    make_sweep(tmp_path / "near", scale=1.05)                     # within ±10 % intervals
    near = compare_sweeps(tmp_path / "a", tmp_path / "near")
    assert near.all_agree and {p.smart for p in near.points} == {"agree"}
    assert {p.naive for p in near.points} == {"identical"}

    make_sweep(tmp_path / "far", scale=1.5)
    far = compare_sweeps(tmp_path / "a", tmp_path / "far")
    assert not far.all_agree and {p.status for p in far.points} == {"differ"}
    assert "Vs1.00_B0.50_seed2" in far.markdown()


def test_points_in_one_sweep_only_are_listed(tmp_path):
    make_sweep(tmp_path / "a")
    make_sweep(tmp_path / "b", seeds={1: SEEDS[1], 4: (10.0, 20.0)})
    comparison = compare_sweeps(tmp_path / "a", tmp_path / "b")
    assert [p.name for p in comparison.points] == ["Vs1.00_B0.50_seed1"]
    assert comparison.only_a == ["Vs1.00_B0.50_seed2", "Vs1.00_B0.50_seed3"]
    assert comparison.only_b == ["Vs1.00_B0.50_seed4"]
    (group,) = comparison.groups
    assert group.seeds == (3, 2)


@pytest.mark.parametrize("scale, status", [(1.0, 0), (1.5, 1)])
def test_the_command_exits_by_agreement_and_writes_its_files(tmp_path, capsys, scale, status):
    from turbswim_ros.cli.sweep import main

    make_sweep(tmp_path / "a")
    make_sweep(tmp_path / "b", scale=scale)
    assert main(["compare", str(tmp_path / "a"), str(tmp_path / "b"), "--out", str(tmp_path / "cmp")]) == status
    assert (tmp_path / "cmp" / "compare.md").is_file() and (tmp_path / "cmp" / "compare.json").is_file()
    assert ("everything agrees" in capsys.readouterr().out) == (status == 0)


def test_a_points_csv_compares_as_its_folder_did(tmp_path):
    """A sweep whose folders are gone compares through the points.csv its aggregate wrote."""
    from turbswim_ros.sweep.aggregate import aggregate

    make_sweep(tmp_path / "a")
    make_sweep(tmp_path / "far", scale=1.5)
    kept = aggregate(tmp_path / "a", figures=False).files["points_csv"]
    assert compare_sweeps(kept, tmp_path / "a").all_agree
    assert {p.status for p in compare_sweeps(kept, tmp_path / "a").points} == {"identical"}
    far = compare_sweeps(kept, tmp_path / "far")
    assert not far.all_agree and far.a == str(kept)
