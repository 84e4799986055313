"""Aggregation of a sweep: every point's summary, the seed statistics per (Ṽ_s, B̃), table and figure.

Each completed point folder holds ``summary.json`` (made from its MCAP log:
⟨T⟩ of smart and naive swimmers over the measurement window, with a
Student-t 95 % interval over the window's arrivals) and ``point.json`` (its
grid values). :func:`collect_points` reads them as :class:`PointRow` s,
copying the numbers unchanged, and :func:`group_points` combines the seeds
of one (variant, B̃, Ṽ_s):

- the estimate is the mean over seeds of the per-seed ⟨T⟩/τ_Ω;
- its error bar is the standard error of the seed means,
  ``std(ddof=1)/sqrt(n_seeds)``: the spread that a new seed (a new flow
  realisation of the forcing and swimmer releases *and* a new learning
  history) would show, which the within-run interval ignores;
- the within-run interval is also given, combined over seeds as
  ``sqrt(Σ h_i²)/n`` (h_i the per-run 95 % half-widths): the uncertainty of
  the mean if the seeds' runs were independent samples of one process;
- the ratio ⟨T⟩_smart/⟨T⟩_naive is the mean of the per-seed ratios (smart and
  naive swimmers of one run share the flow, so the ratio is a paired
  comparison), with a Student-t 95 % interval over seeds. The verdict says
  ``smart faster`` / ``naive faster`` only when that interval excludes 1.

:func:`aggregate` writes ``points.csv``, ``table.csv``, ``table.md``,
``aggregate.json`` and the figure(s) of :mod:`.figure`.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
from scipy import stats as scipy_stats

from ..io.run_folder import write_table
from ..report.summary import finite_json
from .grid import DEFAULT_VARIANT, Sweep, read_sweep_file
from .runner import MARKER, META_FILE


@dataclass
class PointRow:
    """One completed run: its grid values and the numbers of its ``summary.json``."""

    name: str
    variant: str
    swim_speed_ratio: float
    reorientation_ratio: float
    seed: int
    smart_T: float
    smart_ci_low: float
    smart_ci_high: float
    smart_arrivals: int
    naive_T: float
    naive_ci_low: float
    naive_ci_high: float
    naive_arrivals: int
    ratio: float
    training_tau: float
    measurement_tau: float
    simulated_tau: float
    tau_omega: float
    steady_state_from: float
    wall_s: float
    start_time: float = 0.0
    control_map: str = ""
    control_map_settled_tau: float = math.nan
    folder: str = ""
    log: str = ""


@dataclass
class GroupRow:
    """The seeds of one (variant, B̃, Ṽ_s) combined (see the module docstring)."""

    variant: str
    reorientation_ratio: float
    swim_speed_ratio: float
    n_seeds: int
    seeds: str
    smart_T: float
    smart_T_se: float
    smart_T_within: float
    naive_T: float
    naive_T_se: float
    naive_T_within: float
    ratio: float
    ratio_se: float
    ratio_ci_low: float
    ratio_ci_high: float
    smart_arrivals: int
    naive_arrivals: int
    training_tau: float
    measurement_tau: float
    wall_s: float
    verdict: str
    seed_ratios: list[float] = field(default_factory=list)


def _num(value: Any) -> float:
    return math.nan if value is None else float(value)


def read_point(folder: Path) -> PointRow | None:
    """The :class:`PointRow` of a completed point folder, or ``None`` if it is not completed."""
    marker_path = folder / MARKER
    if not marker_path.is_file():
        return None
    marker = json.loads(marker_path.read_text(encoding="utf-8"))
    meta = json.loads((folder / META_FILE).read_text(encoding="utf-8"))
    summary = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
    smart, naive = summary["smart"], summary["naive"]
    p = meta["point"]
    cmap = summary.get("control_map") or {}
    return PointRow(
        name=meta["name"], variant=p["variant"], swim_speed_ratio=float(p["swim_speed_ratio"]),
        reorientation_ratio=float(p["reorientation_ratio"]), seed=int(p["seed"]),
        smart_T=_num(smart["mean_T_over_tau"]), smart_ci_low=_num(smart["ci95_over_tau"][0]),
        smart_ci_high=_num(smart["ci95_over_tau"][1]), smart_arrivals=int(smart["arrivals"]),
        naive_T=_num(naive["mean_T_over_tau"]), naive_ci_low=_num(naive["ci95_over_tau"][0]),
        naive_ci_high=_num(naive["ci95_over_tau"][1]), naive_arrivals=int(naive["arrivals"]),
        ratio=_num(summary["ratio_smart_over_naive"]), training_tau=float(meta["training_tau"]),
        measurement_tau=float(meta["measurement_tau"]),
        simulated_tau=_num(summary["simulated_time_tau_omega"]), tau_omega=_num(summary["tau_omega"]),
        steady_state_from=_num(summary["steady_state_from"]), wall_s=float(marker["wall_s"]),
        start_time=_num(summary.get("start_time", 0.0)),
        control_map="".join(str(a) for a in cmap.get("actions", [])),
        control_map_settled_tau=_num(cmap.get("unchanged_since_tau_omega")),
        folder=str(folder), log=str(marker.get("log", "")))


def collect_points(folder: str | Path, names: Iterable[str] | None = None) -> tuple[list[PointRow], list[str]]:
    """(completed rows, missing names) of the point folders under ``folder/points``.

    With ``names`` only those points are read and the ones not completed are
    listed as missing; without, every completed point folder is read.
    """
    points_folder = Path(folder) / "points"
    if names is None:
        candidates = sorted(p for p in points_folder.iterdir() if p.is_dir()) if points_folder.is_dir() else []
    else:
        candidates = [points_folder / n for n in names]
    rows, missing = [], []
    for candidate in candidates:
        row = read_point(candidate)
        if row is None:
            if names is not None:
                missing.append(candidate.name)
        else:
            rows.append(row)
    return rows, missing


def seed_statistics(values: Sequence[float], half_widths: Sequence[float] | None = None) -> dict[str, float]:
    """Mean over seeds, standard error of the seed means, and the combined within-run half-width.

    Seeds without a value (NaN: no arrivals in the window) are left out.
    """
    v = np.asarray(values, dtype=np.float64)
    keep = np.isfinite(v)
    v = v[keep]
    n = int(v.size)
    mean = float(np.mean(v)) if n else math.nan
    se = float(np.std(v, ddof=1) / math.sqrt(n)) if n >= 2 else math.nan
    within = math.nan
    if half_widths is not None and n:
        h = np.asarray(half_widths, dtype=np.float64)[keep]
        within = float(math.sqrt(np.sum(h ** 2)) / n) if np.all(np.isfinite(h)) else math.nan
    return {"mean": mean, "se": se, "within": within, "n": n}


def t_interval(values: Sequence[float], confidence: float = 0.95) -> tuple[float, float]:
    """Student-t interval of the mean over seeds (NaN with fewer than two finite values)."""
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    if v.size < 2:
        return math.nan, math.nan
    half = scipy_stats.t.ppf(0.5 + confidence / 2, v.size - 1) * np.std(v, ddof=1) / math.sqrt(v.size)
    return float(np.mean(v) - half), float(np.mean(v) + half)


def verdict(rows: Sequence[PointRow], ratio_low: float, ratio_high: float) -> str:
    """``smart faster`` / ``naive faster`` when the evidence excludes equality, else ``not resolved``."""
    if len(rows) >= 2 and math.isfinite(ratio_low):
        if ratio_high < 1.0:
            return "smart faster"
        if ratio_low > 1.0:
            return "naive faster"
        return "not resolved"
    if len(rows) == 1:   # one seed: only the within-run intervals can speak
        r = rows[0]
        if r.smart_ci_high < r.naive_ci_low:
            return "smart faster (1 seed)"
        if r.naive_ci_high < r.smart_ci_low:
            return "naive faster (1 seed)"
    return "not resolved"


def group_points(rows: Sequence[PointRow]) -> list[GroupRow]:
    """Combine the seeds of each (variant, B̃, Ṽ_s), sorted by variant, B̃, Ṽ_s."""
    groups: dict[tuple[str, float, float], list[PointRow]] = {}
    for r in rows:
        groups.setdefault((r.variant, r.reorientation_ratio, r.swim_speed_ratio), []).append(r)
    out = []
    for (variant, b, vs), members in sorted(groups.items()):
        members = sorted(members, key=lambda r: r.seed)
        smart = seed_statistics([r.smart_T for r in members],
                                [(r.smart_ci_high - r.smart_ci_low) / 2 for r in members])
        naive = seed_statistics([r.naive_T for r in members],
                                [(r.naive_ci_high - r.naive_ci_low) / 2 for r in members])
        ratios = [r.ratio for r in members]
        ratio = seed_statistics(ratios)
        low, high = t_interval(ratios)
        out.append(GroupRow(
            variant=variant, reorientation_ratio=b, swim_speed_ratio=vs, n_seeds=len(members),
            seeds=" ".join(str(r.seed) for r in members),
            smart_T=smart["mean"], smart_T_se=smart["se"], smart_T_within=smart["within"],
            naive_T=naive["mean"], naive_T_se=naive["se"], naive_T_within=naive["within"],
            ratio=ratio["mean"], ratio_se=ratio["se"], ratio_ci_low=low, ratio_ci_high=high,
            smart_arrivals=sum(r.smart_arrivals for r in members),
            naive_arrivals=sum(r.naive_arrivals for r in members),
            training_tau=members[0].training_tau, measurement_tau=members[0].measurement_tau,
            wall_s=float(np.mean([r.wall_s for r in members])), verdict=verdict(members, low, high),
            seed_ratios=ratios))
    return out


# ---------------------------------------------------------------------------- arrivals of the inset
def window_travel_times(row: PointRow) -> dict[str, np.ndarray]:
    """T/τ_Ω of the smart and naive arrivals in a point's measurement window."""
    from ..core.statistics import MASTER, NAIVE, ArrivalLog

    folder = Path(row.folder)
    log_path = folder / row.log if row.log else folder / "run.mcap"
    csv_path = log_path.parent / "arrivals.csv"
    if csv_path.is_file():
        log = ArrivalLog.load(csv_path)
    else:
        from ..report.rundata import load_run

        log = load_run(log_path).arrivals
    out = {}
    for name, code in (("smart", MASTER), ("naive", NAIVE)):
        arrival, T = log.of_population(code)
        out[name] = T[arrival >= row.steady_state_from] / row.tau_omega
    return out


def learning_data(rows: Sequence[PointRow], variant: str, swim_speed_ratio: float,
                  reorientation_ratio: float, delta_tau: float = 10.0) -> list[dict[str, Any]]:
    """⟨T|t,Δ⟩/τ_Ω of smart and naive swimmers over each seed's run (Δ = 10 τ_Ω, the paper's)."""
    from ..core.statistics import MASTER, NAIVE, ArrivalLog, windowed_mean_arrival_time

    out = []
    for r in sorted(rows, key=lambda r: r.seed):
        if not (r.variant == variant and math.isclose(r.swim_speed_ratio, swim_speed_ratio)
                and math.isclose(r.reorientation_ratio, reorientation_ratio)):
            continue
        folder = Path(r.folder)
        log_path = folder / r.log if r.log else folder / "run.mcap"
        csv_path = log_path.parent / "arrivals.csv"
        if not csv_path.is_file():
            continue
        log = ArrivalLog.load(csv_path)
        tau = r.tau_omega
        times = np.arange(0.0, max(r.simulated_tau - delta_tau, 0.0) + 1e-9, 1.0)
        curve = {"seed": r.seed, "t": times, "settled": r.control_map_settled_tau,
                 "window_from": r.training_tau, "control_map": r.control_map}
        for name, code in (("smart", MASTER), ("naive", NAIVE)):
            arrival, T = log.of_population(code)
            curve[name] = windowed_mean_arrival_time(arrival, T, r.start_time + times * tau, delta_tau * tau) / tau
        out.append(curve)
    return out


def inset_data(rows: Sequence[PointRow], variant: str, swim_speed_ratio: float,
               reorientation_ratio: float) -> dict[str, Any] | None:
    """The window arrivals of every seed of one (variant, Ṽ_s, B̃), pooled, for the inset CCDF."""
    chosen = [r for r in rows if r.variant == variant and math.isclose(r.swim_speed_ratio, swim_speed_ratio)
              and math.isclose(r.reorientation_ratio, reorientation_ratio)]
    if not chosen:
        return None
    pooled: dict[str, list[np.ndarray]] = {"smart": [], "naive": []}
    for r in chosen:
        for name, values in window_travel_times(r).items():
            pooled[name].append(values)
    return {"swim_speed_ratio": swim_speed_ratio, "reorientation_ratio": reorientation_ratio,
            "seeds": [r.seed for r in chosen],
            **{name: np.concatenate(parts) if parts else np.zeros(0) for name, parts in pooled.items()}}


# ---------------------------------------------------------------------------- files
def _cell(value: Any) -> Any:
    if isinstance(value, float):
        return "" if not math.isfinite(value) else repr(value)
    if isinstance(value, list):
        return " ".join(_cell(v) for v in value)
    return value


def write_csv(path: Path, rows: Sequence[Any]) -> Path:
    """Dataclass rows as CSV, floats at full precision (``repr``), NaN as empty cells."""
    return write_table(path, (asdict(r) for r in rows), cell=_cell)


def _f(value: float, digits: int = 2) -> str:
    return "–" if value is None or not math.isfinite(value) else f"{value:.{digits}f}"


def _pm(mean: float, se: float, within: float) -> str:
    text = _f(mean)
    if math.isfinite(se):
        text += f" ± {_f(se)}"
    if math.isfinite(within):
        text += f" (±{_f(within)})"
    return text


def table_markdown(groups: Sequence[GroupRow], rows: Sequence[PointRow], missing: Sequence[str] = (),
                   title: str = "Sweep") -> str:
    """The grouped table (seed statistics) and the per-point table, as Markdown."""
    lines = [f"# {title}: ⟨T⟩/τ_Ω of smart and naive swimmers", "",
             "⟨T⟩ is measured over each run's measurement window; values are means over seeds "
             "± the standard error of the seed means, with the within-run 95 % half-width combined "
             "over seeds in parentheses. The ratio is the mean per-seed ⟨T⟩_smart/⟨T⟩_naive with its "
             "Student-t 95 % interval over seeds; the verdict needs that interval to exclude 1.", "",
             "| variant | B̃ | Ṽ_s | seeds | ⟨T⟩_smart/τ_Ω | ⟨T⟩_naive/τ_Ω | ratio | ratio 95 % (seeds) "
             "| arrivals smart / naive | training / window τ_Ω | wall s/point | verdict |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for g in groups:
        lines.append(
            f"| {g.variant} | {g.reorientation_ratio:g} | {g.swim_speed_ratio:g} | {g.seeds} | "
            f"{_pm(g.smart_T, g.smart_T_se, g.smart_T_within)} | {_pm(g.naive_T, g.naive_T_se, g.naive_T_within)} | "
            f"{_f(g.ratio, 3)} | [{_f(g.ratio_ci_low, 3)}, {_f(g.ratio_ci_high, 3)}] | "
            f"{g.smart_arrivals} / {g.naive_arrivals} | {g.training_tau:g} / {g.measurement_tau:g} | "
            f"{g.wall_s:.0f} | {g.verdict} |")
    lines += ["", "## Every point", "",
              "Control map: the greedy action of each state (0 T̂, 1 −T̂, 2 T̂⊥, 3 −T̂⊥ in 2D) in the "
              "order of the state labels of summary.md; 'settled' is when it last changed.", "",
              "| point | seed | ⟨T⟩_smart/τ_Ω [95 %] | ⟨T⟩_naive/τ_Ω [95 %] | ratio | arrivals smart / naive "
              "| simulated τ_Ω | control map (settled τ_Ω) | wall s |", "|---|---|---|---|---|---|---|---|---|"]
    for r in sorted(rows, key=lambda r: (r.variant, r.reorientation_ratio, r.swim_speed_ratio, r.seed)):
        lines.append(
            f"| {r.name} | {r.seed} | {_f(r.smart_T)} [{_f(r.smart_ci_low)}, {_f(r.smart_ci_high)}] | "
            f"{_f(r.naive_T)} [{_f(r.naive_ci_low)}, {_f(r.naive_ci_high)}] | {_f(r.ratio, 3)} | "
            f"{r.smart_arrivals} / {r.naive_arrivals} | {_f(r.simulated_tau, 1)} | "
            f"`{r.control_map or '–'}` ({_f(max(r.control_map_settled_tau, 0.0), 0)}) | {r.wall_s:.0f} |")
    if missing:
        lines += ["", f"Not completed ({len(missing)}): " + ", ".join(missing)]
    return "\n".join(lines) + "\n"


@dataclass
class Aggregate:
    """What :func:`aggregate` read and wrote."""

    rows: list[PointRow]
    groups: list[GroupRow]
    missing: list[str]
    files: dict[str, Path]


def resolve_target(target: str | Path) -> tuple[Path, Sweep | None]:
    """(sweep folder, sweep or None) from a sweep file or a sweep folder."""
    target = Path(target)
    if target.is_dir():
        stored = target / "sweep.yaml"
        sweep = None
        if stored.is_file():
            sweep = read_sweep_file(stored)
            sweep.settings["output"], sweep.settings["name"] = str(target.parent), target.name
        return target, sweep
    sweep = read_sweep_file(target)
    return sweep.folder, sweep


def aggregate(target: str | Path, out: str | Path | None = None, *, figures: bool = True,
              inset: tuple[float, float] | None = None) -> Aggregate:
    """Read a sweep's completed points; write the tables and figures into ``out`` (default: the sweep folder).

    ``target`` is a sweep file (only its grid's points are read; the others
    are listed as missing) or a sweep folder (every completed point).
    """
    folder, sweep = resolve_target(target)
    names = [p.name for p in sweep.points] if sweep is not None and not Path(target).is_dir() else None
    rows, missing = collect_points(folder, names)
    groups = group_points(rows)
    out = Path(out) if out is not None else folder
    out.mkdir(parents=True, exist_ok=True)
    title = f"Sweep {sweep.settings['name']}" if sweep is not None else f"Sweep {folder.name}"
    files = {"points_csv": write_csv(out / "points.csv", rows),
             "table_csv": write_csv(out / "table.csv", groups)}
    md = out / "table.md"
    md.write_text(table_markdown(groups, rows, missing, title), encoding="utf-8")
    files["table_md"] = md
    if inset is None:
        inset = sweep.inset_choice() if sweep is not None else None
    if figures and rows:
        from .figure import sweep_figure

        variants = sorted({r.variant for r in rows})
        for variant in variants:
            chosen = inset
            if chosen is None or not any(math.isclose(r.swim_speed_ratio, chosen[0])
                                         and math.isclose(r.reorientation_ratio, chosen[1]) for r in rows):
                first = min(rows, key=lambda r: (abs(r.swim_speed_ratio - 1.0), r.reorientation_ratio))
                chosen = (first.swim_speed_ratio, first.reorientation_ratio)
            data = inset_data(rows, variant, *chosen)
            suffix = "" if len(variants) == 1 else f"_{variant}"
            path = out / f"figure{suffix}.png"
            sweep_figure([g for g in groups if g.variant == variant], data, path,
                         title=f"{title}" + ("" if variant == DEFAULT_VARIANT else f" — {variant}"))
            files[f"figure{suffix}"] = path
            curves = learning_data(rows, variant, *chosen)
            if curves:
                from .figure import learning_figure

                lpath = out / f"learning{suffix}.png"
                learning_figure(curves, lpath, title=f"{title}" + ("" if variant == DEFAULT_VARIANT else
                                                                    f" — {variant}")
                                + f": Ṽ_s = {chosen[0]:g}, B̃ = {chosen[1]:g}")
                files[f"learning{suffix}"] = lpath
    summary = {"folder": str(folder), "points": len(rows), "missing": missing,
               "groups": [asdict(g) for g in groups], "rows": [asdict(r) for r in rows],
               "files": {k: str(v) for k, v in files.items()}}
    js = out / "aggregate.json"
    js.write_text(json.dumps(finite_json(summary), indent=2, ensure_ascii=False) + "\n", encoding="utf-8")
    files["aggregate_json"] = js
    return Aggregate(rows, groups, missing, files)


__all__ = ["Aggregate", "GroupRow", "PointRow", "aggregate", "collect_points", "group_points", "inset_data", "learning_data",
           "read_point", "resolve_target", "seed_statistics", "t_interval", "table_markdown", "verdict",
           "window_travel_times", "write_csv"]
