"""Aggregation of a sweep: every point's summary, the seed statistics per (Ṽ_s, B̃), table and figure.

Each completed point folder holds ``summary.json`` (⟨T⟩ of smart and naive
swimmers over the measurement window by several estimators, from its MCAP log:
:mod:`turbswim_ros.report.summary`) and ``point.json`` (its grid values).
:func:`collect_points` reads them as :class:`PointRow` s, copying unchanged the
window mean (``smart_T``, ``naive_T``, ``ratio``: the window's arrivals,
censored trips excluded, Student-t interval), the Kaplan–Meier mean (``*_km_*``:
trips in flight at the end censored; ``ratio_km`` with the run's block-bootstrap
interval where the window holds enough blocks, named in ``ratio_km_interval``)
and the rate-based ⟨T⟩ (``*_rate_T``, ``ratio_rate``); older summaries leave
the last two NaN. :func:`group_points` combines the seeds of one (variant, B̃, Ṽ_s):

- each estimate is the mean over seeds of the per-seed ⟨T⟩/τ_Ω, with the
  standard error of the seed means, ``std(ddof=1)/sqrt(n_seeds)``: the spread
  a new seed (new flow, releases *and* learning history) would show, which a
  within-run interval ignores; the window mean's within-run 95 % half-widths
  are also combined over seeds as ``sqrt(Σ h_i²)/n``;
- the ratios ⟨T⟩_smart/⟨T⟩_naive are means of the per-seed ratios (a paired
  comparison: both populations share the flow), with Student-t 95 %
  intervals over seeds. The verdict (:func:`verdict`, its ``verdict_basis``)
  rests on the Kaplan–Meier ratio (the window mean's for old summaries):
  ``smart faster`` / ``naive faster`` only when its interval over ≥ 2 seeds
  excludes 1; one seed speaks only through its block bootstrap, else
  ``1 seed: no verdict``.

:func:`aggregate` writes ``points.csv``, ``table.csv``, ``table.md``,
``aggregate.json`` and the figure(s) of :mod:`.figure`.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from ..io.run_folder import write_table
from ..core.statistics import t_interval
from ..report.summary import estimator_columns, finite_json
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
    # censoring-aware estimators of the summary (NaN in summaries made without them)
    smart_km_T: float = math.nan
    smart_km_ci_low: float = math.nan
    smart_km_ci_high: float = math.nan
    naive_km_T: float = math.nan
    naive_km_ci_low: float = math.nan
    naive_km_ci_high: float = math.nan
    smart_rate_T: float = math.nan
    naive_rate_T: float = math.nan
    ratio_km: float = math.nan
    ratio_km_low: float = math.nan
    ratio_km_high: float = math.nan
    ratio_km_interval: str = ""
    ratio_rate: float = math.nan
    # where the row was read: its sweep folder, or the points.csv (and the folder it recorded)
    source: str = ""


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
    smart_km_T: float = math.nan
    smart_km_T_se: float = math.nan
    naive_km_T: float = math.nan
    naive_km_T_se: float = math.nan
    ratio_km: float = math.nan
    ratio_km_ci_low: float = math.nan
    ratio_km_ci_high: float = math.nan
    ratio_rate: float = math.nan
    verdict_basis: str = ""
    seed_km_ratios: list[float] = field(default_factory=list)


def _num(value: Any) -> float:
    return math.nan if value is None else float(value)


def _controller_of(rows: Sequence[PointRow]) -> str:
    """The smart swimmers' controller of a variant's points (their ``summary.json``)."""
    for row in rows:
        if not row.folder:                       # a row of a points.csv: its folder is elsewhere
            continue
        try:
            summary = json.loads((Path(row.folder) / "summary.json").read_text(encoding="utf-8"))
            return str(summary["controller"]["name"])
        except (OSError, ValueError, KeyError, TypeError):
            continue
    return "adversarial_q"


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
        folder=str(folder), log=str(marker.get("log", "")), **estimator_columns(summary))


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


def verdict(rows: Sequence[PointRow], ratio_low: float, ratio_high: float,
            basis: str = "Kaplan–Meier") -> str:
    """``smart faster`` / ``naive faster`` when the ratio's interval excludes 1, else ``not resolved``.

    With ≥ 2 seeds the interval is the Student-t interval over seeds. With one
    seed only a block-bootstrap interval of that run speaks (one run's i.i.d.
    interval ignores the flow's correlations): without it, ``1 seed: no verdict``.
    """
    if len(rows) == 1:
        r = rows[0]
        if basis != "Kaplan–Meier" or not r.ratio_km_interval.startswith("block bootstrap"):
            return "1 seed: no verdict"
        ratio_low, ratio_high = r.ratio_km_low, r.ratio_km_high
    if not (math.isfinite(ratio_low) and math.isfinite(ratio_high)):
        return "not resolved"
    suffix = " (1 seed, block bootstrap)" if len(rows) == 1 else ""
    if ratio_high < 1.0:
        return "smart faster" + suffix
    if ratio_low > 1.0:
        return "naive faster" + suffix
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
        _, low, high = t_interval(ratios)
        km_ratios = [r.ratio_km for r in members]
        _, km_low, km_high = t_interval(km_ratios)
        has_km = all(math.isfinite(v) for v in km_ratios)
        basis = "Kaplan–Meier" if has_km else "window mean"
        judged = (km_low, km_high) if has_km else (low, high)
        smart_km = seed_statistics([r.smart_km_T for r in members])
        naive_km = seed_statistics([r.naive_km_T for r in members])
        out.append(GroupRow(
            variant=variant, reorientation_ratio=b, swim_speed_ratio=vs, n_seeds=len(members),
            seeds=" ".join(str(r.seed) for r in members),
            smart_T=smart["mean"], smart_T_se=smart["se"], smart_T_within=smart["within"],
            naive_T=naive["mean"], naive_T_se=naive["se"], naive_T_within=naive["within"],
            ratio=ratio["mean"], ratio_se=ratio["se"], ratio_ci_low=low, ratio_ci_high=high,
            smart_arrivals=sum(r.smart_arrivals for r in members),
            naive_arrivals=sum(r.naive_arrivals for r in members),
            training_tau=members[0].training_tau, measurement_tau=members[0].measurement_tau,
            wall_s=float(np.mean([r.wall_s for r in members])), verdict=verdict(members, *judged, basis),
            seed_ratios=ratios, smart_km_T=smart_km["mean"], smart_km_T_se=smart_km["se"],
            naive_km_T=naive_km["mean"], naive_km_T_se=naive_km["se"],
            ratio_km=seed_statistics(km_ratios)["mean"], ratio_km_ci_low=km_low, ratio_km_ci_high=km_high,
            ratio_rate=seed_statistics([r.ratio_rate for r in members])["mean"], seed_km_ratios=km_ratios,
            verdict_basis=(f"{basis} ratio, t over {len(members)} seeds" if len(members) > 1
                           else f"{basis} ratio, " + (members[0].ratio_km_interval or "no interval"))))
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
        if not r.folder or not csv_path.is_file():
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
              and math.isclose(r.reorientation_ratio, reorientation_ratio)
              and r.folder]                        # a points.csv's rows: numbers, no arrivals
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
             "Two estimators of ⟨T⟩ over each run's measurement window: **KM**, the Kaplan–Meier mean of "
             "the trips released in the window with the trips still in flight at the end censored "
             "(exponential tail beyond the fit start), and **window mean**, the mean over the window's "
             "arrivals with censored trips excluded (biased low where trips are long). **rate** is Little's "
             "law N·Δ/arrivals. Values are means over seeds ± the standard error of the seed means (window "
             "mean: the within-run 95 % half-width combined over seeds in parentheses). Ratios are means "
             "of per-seed ⟨T⟩_smart/⟨T⟩_naive, with the Student-t 95 % interval over seeds. The verdict "
             "needs the KM ratio's interval to exclude 1: over seeds, or for one seed the run's block "
             "bootstrap (time blocks ≥ 10 τ_Ω); a single run's i.i.d. interval gives no verdict.", "",
             "| variant | B̃ | Ṽ_s | seeds | KM ⟨T⟩_smart/τ_Ω | KM ⟨T⟩_naive/τ_Ω | KM ratio | KM ratio 95 % "
             "| window mean smart | window mean naive | window-mean ratio [95 % seeds] | rate ratio "
             "| arrivals smart / naive | training / window τ_Ω | wall s/point | verdict (basis) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for g in groups:
        lines.append(
            f"| {g.variant} | {g.reorientation_ratio:g} | {g.swim_speed_ratio:g} | {g.seeds} | "
            f"{_pm(g.smart_km_T, g.smart_km_T_se, math.nan)} | {_pm(g.naive_km_T, g.naive_km_T_se, math.nan)} | "
            f"{_f(g.ratio_km, 3)} | [{_f(g.ratio_km_ci_low, 3)}, {_f(g.ratio_km_ci_high, 3)}] | "
            f"{_pm(g.smart_T, g.smart_T_se, g.smart_T_within)} | {_pm(g.naive_T, g.naive_T_se, g.naive_T_within)} | "
            f"{_f(g.ratio, 3)} [{_f(g.ratio_ci_low, 3)}, {_f(g.ratio_ci_high, 3)}] | {_f(g.ratio_rate, 3)} | "
            f"{g.smart_arrivals} / {g.naive_arrivals} | {g.training_tau:g} / {g.measurement_tau:g} | "
            f"{g.wall_s:.0f} | {g.verdict} ({g.verdict_basis}) |")
    lines += ["", "## Every point", "",
              "KM and window mean as above, each with its within-run 95 % interval (Greenwood + tail; "
              "Student t over arrivals). The KM ratio's interval is the run's block bootstrap where the "
              "window holds ≥ 5 blocks. Control map: the greedy action of each state (0 T̂, 1 −T̂, 2 T̂⊥, "
              "3 −T̂⊥ in 2D) in the order of the state labels of summary.md; 'settled' is when it last "
              "changed.", "",
              "| point | seed | KM smart [95 %] | KM naive [95 %] | KM ratio [95 %] | window mean smart [95 %] "
              "| window mean naive [95 %] | window-mean ratio | rate smart / naive | arrivals smart / naive "
              "| simulated τ_Ω | control map (settled τ_Ω) | wall s |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in sorted(rows, key=lambda r: (r.variant, r.reorientation_ratio, r.swim_speed_ratio, r.seed)):
        lines.append(
            f"| {r.name} | {r.seed} | {_f(r.smart_km_T)} [{_f(r.smart_km_ci_low)}, {_f(r.smart_km_ci_high)}] | "
            f"{_f(r.naive_km_T)} [{_f(r.naive_km_ci_low)}, {_f(r.naive_km_ci_high)}] | "
            f"{_f(r.ratio_km, 3)} [{_f(r.ratio_km_low, 3)}, {_f(r.ratio_km_high, 3)}] | "
            f"{_f(r.smart_T)} [{_f(r.smart_ci_low)}, {_f(r.smart_ci_high)}] | "
            f"{_f(r.naive_T)} [{_f(r.naive_ci_low)}, {_f(r.naive_ci_high)}] | {_f(r.ratio, 3)} | "
            f"{_f(r.smart_rate_T)} / {_f(r.naive_rate_T)} | {r.smart_arrivals} / {r.naive_arrivals} | "
            f"{_f(r.simulated_tau, 1)} | `{r.control_map or '–'}` ({_f(max(r.control_map_settled_tau, 0.0), 0)}) "
            f"| {r.wall_s:.0f} |")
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
    duplicates: list[str] = field(default_factory=list)   # points read from several sources, counted once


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


def aggregate(target: str | Path | Sequence[str | Path], out: str | Path | None = None, *,
              figures: bool = True, inset: tuple[float, float] | None = None) -> Aggregate:
    """Read a sweep's completed points; write the tables and figures into ``out`` (default: the sweep folder).

    ``target`` is a sweep file (only its grid's points are read; the others
    are listed as missing), a sweep folder (every completed point), a
    ``points.csv`` of an earlier aggregate, or several of them combined
    (:func:`.sources.read_sources`: seeds run in other folders or on other
    machines); several need ``out``. ``ValueError`` when ``out`` is missing
    there, :class:`.sources.SourceConflict` when the sources disagree.
    """
    from .sources import read_sources

    targets = [target] if isinstance(target, (str, Path)) else list(target)
    read = read_sources(targets)
    rows, missing = read.rows, read.missing
    sweep = read.sweeps[0] if read.sweeps else None
    if out is None:
        if len(targets) > 1 or not read.folders:
            raise ValueError("several sources, or a points.csv, need an output folder (--out): the "
                             "combined tables would overwrite one sweep's own")
        out = read.folders[0]
    groups = group_points(rows)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    title = (f"Sweep {sweep.settings['name']}" if sweep is not None
             else f"Sweep {read.folders[0].name if read.folders else out.name}")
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
            controller = _controller_of([r for r in rows if r.variant == variant])
            sweep_figure([g for g in groups if g.variant == variant], data, path,
                         title=f"{title}" + ("" if variant == DEFAULT_VARIANT else f" — {variant}"),
                         controller=controller)
            files[f"figure{suffix}"] = path
            curves = learning_data(rows, variant, *chosen)
            if curves:
                from .figure import learning_figure

                lpath = out / f"learning{suffix}.png"
                learning_figure(curves, lpath, title=f"{title}" + ("" if variant == DEFAULT_VARIANT else
                                                                    f" — {variant}")
                                + f": Ṽ_s = {chosen[0]:g}, B̃ = {chosen[1]:g}", controller=controller)
                files[f"learning{suffix}"] = lpath
    from .evaluation import evaluation_groups, evaluation_markdown

    evaluated = evaluation_groups(rows)          # the frozen-policy phase, where it has run
    if evaluated:
        files["evaluation_md"] = out / "evaluation_table.md"
        files["evaluation_md"].write_text(evaluation_markdown(evaluated), encoding="utf-8")
        files["evaluation_csv"] = write_table(out / "evaluation_table.csv", evaluated, cell=_cell)
        if figures:
            from .figure import evaluation_figure

            drawn = evaluation_figure(rows, out / "evaluation.png", title=f"{title}: frozen evaluation")
            if drawn is not None:
                files["evaluation_figure"] = drawn
    summary = {"folder": str(read.folders[0]) if len(read.folders) == 1 else "",
               "sources": [str(t) for t in targets],
               "duplicates": read.duplicates, "points": len(rows), "missing": missing, "evaluation": evaluated,
               "groups": [asdict(g) for g in groups], "rows": [asdict(r) for r in rows],
               "files": {k: str(v) for k, v in files.items()}}
    js = out / "aggregate.json"
    js.write_text(json.dumps(finite_json(summary), indent=2, ensure_ascii=False) + "\n", encoding="utf-8")
    files["aggregate_json"] = js
    return Aggregate(rows, groups, missing, files, read.duplicates)


__all__ = ["Aggregate", "GroupRow", "PointRow", "aggregate", "collect_points", "group_points", "inset_data", "learning_data",
           "read_point", "resolve_target", "seed_statistics", "table_markdown", "verdict",
           "window_travel_times", "write_csv"]
