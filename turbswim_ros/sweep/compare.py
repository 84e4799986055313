"""Two sweeps side by side: do they agree, point by point and per (Ṽ_s, B̃), within their intervals?

Reproducibility has two levels (``docs/reproduction.md``): the same machine
type, build, shard count and seed give bitwise the same run; another CPU type
or library build gives the same *statistics*. :func:`compare_sweeps` tells
which holds for two sweep folders ``A`` and ``B`` (e.g. the same sweep file
run on two machines):

- **points** (same point name): ``identical`` when the Kaplan–Meier ⟨T⟩ of
  both populations are equal to the last bit; ``agree`` when each difference
  is within its combined interval, ``|a − b| ≤ z·√(s_a² + s_b²)`` with ``s``
  the half-width of each run's 95 % interval over ``z_{0.975}``; else
  ``differ``;
- **groups** (variant, B̃, Ṽ_s): the ratios ⟨T⟩_smart/⟨T⟩_naive (Kaplan–Meier,
  mean over seeds) agree when their difference is within the combined t
  intervals over seeds, and the verdicts are compared as well.

The estimator is the Kaplan–Meier mean where both summaries have it, else the
window mean (older summaries), and the table says which.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Sequence

from scipy import stats as scipy_stats

from .aggregate import GroupRow, PointRow, group_points

__all__ = ["Comparison", "GroupComparison", "PointComparison", "agree", "compare_sweeps"]

_Z = float(scipy_stats.norm.ppf(0.975))


def agree(a: float, a_low: float, a_high: float, b: float, b_low: float, b_high: float) -> str:
    """``identical``, ``agree`` (difference within the combined 95 % intervals), ``differ`` or
    ``no interval`` (an interval is missing: only equality can be told)."""
    if a == b:
        return "identical"
    if not all(math.isfinite(v) for v in (a, a_low, a_high, b, b_low, b_high)):
        return "no interval"
    s_a, s_b = (a_high - a_low) / (2 * _Z), (b_high - b_low) / (2 * _Z)
    return "agree" if abs(a - b) <= _Z * math.hypot(s_a, s_b) else "differ"


def _km(row: PointRow, population: str) -> tuple[float, float, float, str]:
    km = getattr(row, f"{population}_km_T")
    if math.isfinite(km):
        return km, getattr(row, f"{population}_km_ci_low"), getattr(row, f"{population}_km_ci_high"), \
            "Kaplan–Meier"
    return (getattr(row, f"{population}_T"), getattr(row, f"{population}_ci_low"),
            getattr(row, f"{population}_ci_high"), "window mean")


@dataclass(frozen=True)
class PointComparison:
    """One point present in both sweeps."""

    name: str
    estimator: str
    smart_a: float
    smart_b: float
    smart: str
    naive_a: float
    naive_b: float
    naive: str

    @property
    def status(self) -> str:
        states = {self.smart, self.naive}
        for worst in ("differ", "no interval", "agree"):
            if worst in states:
                return worst
        return "identical"


@dataclass(frozen=True)
class GroupComparison:
    """One (variant, B̃, Ṽ_s) present in both sweeps."""

    variant: str
    reorientation_ratio: float
    swim_speed_ratio: float
    seeds: tuple[int, int]
    ratio_a: float
    ratio_b: float
    interval_a: tuple[float, float]
    interval_b: tuple[float, float]
    status: str
    verdict_a: str
    verdict_b: str


def _group_ratio(g: GroupRow) -> tuple[float, float, float]:
    if math.isfinite(g.ratio_km):
        return g.ratio_km, g.ratio_km_ci_low, g.ratio_km_ci_high
    return g.ratio, g.ratio_ci_low, g.ratio_ci_high


@dataclass
class Comparison:
    """Everything :func:`compare_sweeps` found."""

    a: str
    b: str
    points: list[PointComparison]
    groups: list[GroupComparison]
    only_a: list[str]
    only_b: list[str]

    @property
    def all_agree(self) -> bool:
        """Every common point and group agrees (or is identical), and both verdicts match."""
        return (all(p.status in ("identical", "agree") for p in self.points)
                and all(g.status in ("identical", "agree") and g.verdict_a == g.verdict_b
                        for g in self.groups))

    def to_dict(self) -> dict[str, Any]:
        return {"a": self.a, "b": self.b, "all_agree": self.all_agree,
                "points": [{**asdict(p), "status": p.status} for p in self.points],
                "groups": [asdict(g) for g in self.groups], "only_a": self.only_a, "only_b": self.only_b}

    def markdown(self) -> str:
        lines = ["# Sweep comparison", "", f"A: `{self.a}`  ", f"B: `{self.b}`", "",
                 f"**{'everything agrees' if self.all_agree else 'some points or groups differ'}** "
                 f"({sum(p.status == 'identical' for p in self.points)} of {len(self.points)} common "
                 "points bitwise identical)", "", "## Per (Ṽ_s, B̃): ⟨T⟩_smart/⟨T⟩_naive over seeds", "",
                 "| variant | B̃ | Ṽ_s | seeds A, B | ratio A [95 %] | ratio B [95 %] | status | verdict A | "
                 "verdict B |", "|---|---|---|---|---|---|---|---|---|"]
        for g in self.groups:
            lines.append(f"| {g.variant} | {g.reorientation_ratio:g} | {g.swim_speed_ratio:g} | "
                         f"{g.seeds[0]}, {g.seeds[1]} | {g.ratio_a:.3f} [{g.interval_a[0]:.3f}, "
                         f"{g.interval_a[1]:.3f}] | {g.ratio_b:.3f} [{g.interval_b[0]:.3f}, "
                         f"{g.interval_b[1]:.3f}] | {g.status} | {g.verdict_a} | {g.verdict_b} |")
        lines += ["", "## Points: ⟨T⟩/τ_Ω", "", "| point | estimator | smart A | smart B | | naive A | "
                  "naive B | | status |", "|---|---|---|---|---|---|---|---|---|"]
        for p in self.points:
            lines.append(f"| {p.name} | {p.estimator} | {p.smart_a:.5g} | {p.smart_b:.5g} | {p.smart} | "
                         f"{p.naive_a:.5g} | {p.naive_b:.5g} | {p.naive} | {p.status} |")
        for label, names in (("only in A", self.only_a), ("only in B", self.only_b)):
            if names:
                lines += ["", f"{label}: " + ", ".join(names)]
        return "\n".join(lines) + "\n"


def _compare_points(rows_a: Sequence[PointRow], rows_b: Sequence[PointRow]) -> list[PointComparison]:
    by_name = {r.name: r for r in rows_b}
    out = []
    for a in rows_a:
        b = by_name.get(a.name)
        if b is None:
            continue
        values = {}
        for population in ("smart", "naive"):
            va, la, ha, ea = _km(a, population)
            vb, lb, hb, eb = _km(b, population)
            values[population] = (va, vb, agree(va, la, ha, vb, lb, hb), ea if ea == eb else "mixed")
        estimator = values["smart"][3]
        out.append(PointComparison(a.name, estimator, *values["smart"][:3], *values["naive"][:3]))
    return out


def _compare_groups(groups_a: Sequence[GroupRow], groups_b: Sequence[GroupRow]) -> list[GroupComparison]:
    key = lambda g: (g.variant, g.reorientation_ratio, g.swim_speed_ratio)  # noqa: E731
    by_key = {key(g): g for g in groups_b}
    out = []
    for a in groups_a:
        b = by_key.get(key(a))
        if b is None:
            continue
        ra, rb = _group_ratio(a), _group_ratio(b)
        out.append(GroupComparison(a.variant, a.reorientation_ratio, a.swim_speed_ratio, (a.n_seeds, b.n_seeds),
                                   ra[0], rb[0], ra[1:], rb[1:], agree(*ra, *rb), a.verdict, b.verdict))
    return out


def _side(target: str | Path) -> tuple[str, list[PointRow]]:
    """(what the table calls it, every completed point): a sweep folder, a sweep file's folder, or a
    points.csv (a run whose folder is gone or on another host)."""
    from .sources import read_target

    read = read_target(target, grid_only=False)
    return read.label, read.rows


def compare_sweeps(a: str | Path, b: str | Path) -> Comparison:
    """Compare two sweeps (folders, sweep files: their folders, or points.csv files), point by point
    and per group."""
    (name_a, rows_a), (name_b, rows_b) = _side(a), _side(b)
    if not rows_a or not rows_b:
        empty = name_a if not rows_a else name_b
        raise ValueError(f"{empty}: no completed point to compare")
    names_a, names_b = {r.name for r in rows_a}, {r.name for r in rows_b}
    return Comparison(name_a, name_b, _compare_points(rows_a, rows_b),
                      _compare_groups(group_points(rows_a), group_points(rows_b)),
                      sorted(names_a - names_b), sorted(names_b - names_a))
