"""The paper's figures that the one-run report (:mod:`.figures`) does not draw, from logs alone.

One function per figure, named after the paper's (Alageshan, Verma, Bec, Pandit):

* :func:`naive_trajectories` — fig. 3(b) ("Trap"): a vorticity snapshot with
  every naive swimmer at that time and the paths of a few of them up to it,
  each within its current trip (same target), unwrapped across the periodic
  box and drawn with their periodic images, the targets and capture circles
  marked;
* :func:`naive_tails` — fig. 4 ("Tail"): the naive P^>(T) at several
  (Ṽ_s, B̃), log-linear, each the Kaplan–Meier curve of every trip of the
  run (swimmers in flight at the end censored) with its censored exponential
  tail fit, and beside it the collapse P^>(T/⟨T⟩) on exp(−x), ⟨T⟩ the
  Kaplan–Meier mean with its exponential tail
  (:func:`~turbswim_ros.core.survival.km_mean`).

Fig. 5 ("Performance") and fig. 7 ("3D") are :func:`.figures.learning_curve`
and :func:`.figures.control_map` of a 2D and a 3D log; fig. 6 ("T_VS_Vs") is
:func:`turbswim_ros.sweep.figure.sweep_figure` of an aggregated sweep; the
``figures`` command (:mod:`turbswim_ros.cli.figures`) assembles them all.

Style as in :mod:`.figures`: a bare :class:`matplotlib.figure.Figure` on the
Agg canvas (no pyplot), the Okabe–Ito palette, ``RdBu_r`` for the vorticity.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..core.statistics import NAIVE
from ..core.survival import Trips, kaplan_meier, km_mean
from .figures import (OKABE_ITO, NotEnoughData, _figure, _outline, _save, _tau,
                      _vorticity_panel)
from .rundata import RunData, SwimmerSnapshot, VorticityField

#: One colour per (Ṽ_s, B̃) point of fig. 4 (Okabe–Ito, yellow left out: too light on white).
POINT_COLOURS = (OKABE_ITO["blue"], OKABE_ITO["vermillion"], OKABE_ITO["green"], OKABE_ITO["purple"],
                 OKABE_ITO["orange"], OKABE_ITO["sky"], OKABE_ITO["black"])
POINT_STYLES = ("-", "--", "-.", ":")
#: Path colours of fig. 3(b): none yellow (the naive swimmers' dots are).
PATH_COLOURS = (OKABE_ITO["green"], OKABE_ITO["orange"], OKABE_ITO["purple"], OKABE_ITO["sky"],
                OKABE_ITO["vermillion"], OKABE_ITO["blue"])
MIN_TAIL_POINTS = 4          # the paper's fig. 4 shows four (Ṽ_s, B̃)
PAPER_SNAPSHOT_TAU = 30.0    # fig. 3(b) is at t = 30 τ_Ω
SNAPSHOT_DPI = 90            # fig. 3(b): a smooth field and 1,000s of dots make large PNGs at 150 dpi


# ---------------------------------------------------------------------------- fig. 3(b)
def naive_track(records: Sequence[SwimmerSnapshot]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(times (m,), ids (k,), positions (m, k, dim), targets (m, k, dim)) of the naive swimmers.

    Rows of each record are matched by swimmer id; records that do not hold
    every naive swimmer of the first one are left out.
    """
    first = records[0]
    ids = np.sort(first.swimmer_id[first.population == NAIVE])
    times, positions, targets = [], [], []
    for record in records:
        rows = np.flatnonzero(record.population == NAIVE)
        order = rows[np.argsort(record.swimmer_id[rows], kind="stable")]
        if order.size != ids.size or not np.array_equal(record.swimmer_id[order], ids):
            continue
        times.append(record.time)
        positions.append(record.position[order])
        targets.append(record.target[order])
    return np.asarray(times), ids, np.asarray(positions), np.asarray(targets)


def unwrap_periodic(path: np.ndarray, length: float) -> np.ndarray:
    """A path (m, dim) of wrapped positions made continuous: each step taken as its minimum image."""
    if len(path) < 2:
        return path.copy()
    steps = np.diff(path, axis=0)
    steps -= length * np.round(steps / length)
    return np.concatenate([path[:1], path[0] + np.cumsum(steps, axis=0)])


def _snapshot_for_trajectories(run: RunData, at_tau: float, tau: float) -> tuple[VorticityField, int]:
    """The vorticity snapshot nearest ``at_tau`` that a swimmer record shares, and that record's index."""
    steps = {s.step: k for k, s in enumerate(run.swimmer_states)}
    shared = [v for v in run.vorticity if v.step in steps and steps[v.step] >= 2]
    if not shared:
        raise NotEnoughData("no vorticity snapshot at the step of a swimmer record (with two records "
                            "before it): set graph.snapshot_interval to a multiple of "
                            "graph.swimmer_states_interval")
    chosen = min(shared, key=lambda v: abs((v.time - run.start_time) / tau - at_tau))
    return chosen, steps[chosen.step]


def naive_trajectories(run: RunData, path: Path, *, count: int = 5, at_tau: float = PAPER_SNAPSHOT_TAU,
                       span_tau: float = 15.0) -> dict[str, Any]:
    """Fig. 3(b): the vorticity at the snapshot nearest ``at_tau`` with every naive swimmer, and the
    paths of ``count`` naive swimmers over the ``span_tau`` before it (their current trips)."""
    tau = _tau(run)
    if run.dimension != 2:
        raise NotEnoughData(f"fig. 3(b) is a 2D figure; the log is {run.dimension}D")
    field_, last = _snapshot_for_trajectories(run, at_tau, tau)
    t_end = run.swimmer_states[last].time
    records = [s for s in run.swimmer_states[:last + 1] if s.time >= t_end - span_tau * tau - 1e-12]
    times, ids, positions, targets = naive_track(records)
    if times.size < 3 or not ids.size:
        raise NotEnoughData("fewer than 3 swimmer records with naive swimmers before the snapshot")
    # the current trip of each swimmer: the records back from the snapshot with its present target
    same = np.all(targets == targets[-1], axis=2)                        # (m, k)
    trip_records = np.argmin(np.flip(same, axis=0), axis=0)
    trip_records[np.all(same, axis=0)] = times.size
    chosen = np.lexsort((ids, -trip_records))[:count]
    chosen = chosen[trip_records[chosen] >= 3]
    if not chosen.size:
        raise NotEnoughData("no naive swimmer keeps its target over 3 records before the snapshot")
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle

    L = run.length
    target_radius = float(run.parameters.get("swimmers", {}).get("target_radius", 0.02)) * L
    fig = _figure(7.2, 6.4)
    ax = fig.add_subplot()
    image = _vorticity_panel(ax, field_, tau, alpha=0.85)
    everyone = positions[-1]
    ax.scatter(everyone[:, 0], everyone[:, 1], s=5, c=OKABE_ITO["yellow"], edgecolors="black",
               linewidths=0.3, zorder=3)
    drawn = []
    for k, j in enumerate(chosen):
        m = int(trip_records[j])
        colour = PATH_COLOURS[k % len(PATH_COLOURS)]
        track = unwrap_periodic(positions[-m:, j, :2], L)
        track -= L * np.floor(track[-1] / L)                 # the end point inside the box
        target = targets[-1, j, :2]
        for shift in np.array([(a, b) for a in (-L, 0.0, L) for b in (-L, 0.0, L)]):
            image_track = track + shift
            if np.all((image_track < 0) | (image_track > L), axis=1).all():
                continue                                       # this periodic image misses the box
            ax.plot(image_track[:, 0], image_track[:, 1], color=colour, lw=2.0, path_effects=_outline(),
                    zorder=4)
        ax.plot(*track[0], marker="o", ms=6, mfc=colour, mec="black", zorder=5)
        ax.plot(*track[-1], marker="s", ms=6, mfc=colour, mec="black", zorder=5)
        ax.plot(*target, marker="*", ms=13, mfc=colour, mec="black", zorder=5)
        ax.add_patch(Circle(tuple(target), target_radius, fill=False, ec="black", lw=0.8, zorder=5))
        drawn.append({"id": int(ids[j]), "records": m,
                      "duration_tau_omega": float((times[-1] - times[-m]) / tau)})
    t_field = (field_.time - run.start_time) / tau
    swimmers = run.parameters.get("swimmers", {})
    ax.set_title(rf"Naive swimmers at t = {t_field:.3g} $\tau_\Omega$ over the vorticity"
                 + (rf" ($\tilde V_s$ = {swimmers['swim_speed_ratio']:g}, $\tilde B$ = "
                    rf"{swimmers['reorientation_ratio']:g})" if "swim_speed_ratio" in swimmers else ""))
    ax.legend(handles=[
        Line2D([], [], ls="", marker="o", ms=4, mfc=OKABE_ITO["yellow"], mec="black",
               label=f"naive swimmers ({everyone.shape[0]})"),
        Line2D([], [], color="0.3", lw=2.0, label=f"{len(drawn)} paths of the current trip "
               rf"(up to {span_tau:g} $\tau_\Omega$)"),
        Line2D([], [], ls="", marker="o", mfc="0.6", mec="black", label="first position shown"),
        Line2D([], [], ls="", marker="s", mfc="0.6", mec="black", label="position at the snapshot"),
        Line2D([], [], ls="", marker="*", ms=11, mfc="0.6", mec="black", label="target (circle: capture radius)")],
        loc="upper center", bbox_to_anchor=(0.5, -0.08), ncol=2, fontsize=8)
    fig.colorbar(image, ax=ax, shrink=0.8, label=r"$\omega_z\,\tau_\Omega$")
    fig.savefig(Path(path), format="png", dpi=SNAPSHOT_DPI)
    return {"snapshot_time_tau_omega": t_field, "trajectories": len(drawn), "swimmers": drawn,
            "naive_swimmers": int(everyone.shape[0])}


# ---------------------------------------------------------------------------- fig. 4
@dataclass(frozen=True)
class TailPoint:
    """The naive trips of one run at (Ṽ_s, B̃): what fig. 4 needs of a log."""

    swim_speed_ratio: float
    reorientation_ratio: float
    tau_omega: float
    trips: Trips
    source: str = ""

    @property
    def key(self) -> tuple[float, float]:
        return (self.swim_speed_ratio, self.reorientation_ratio)


def tail_point(run: RunData, *, steady_from: float = 0.0) -> TailPoint:
    """The naive population's trips of ``run`` released after ``steady_from`` of the run (naive
    swimmers do not learn: by default every trip; in-flight trips censored at the end)."""
    swimmers = run.parameters.get("swimmers", {})
    try:
        vs, b = float(swimmers["swim_speed_ratio"]), float(swimmers["reorientation_ratio"])
    except (KeyError, TypeError, ValueError):
        raise NotEnoughData(f"{run.path}: the parameters do not give swimmers.swim_speed_ratio and "
                            "reorientation_ratio") from None
    if run.num_swimmers is None:
        raise NotEnoughData(f"{run.path}: no swimmers.num_swimmers in the parameters")
    trips = run.trips(NAIVE).started_in(run.steady_state_start(steady_from))
    return TailPoint(vs, b, _tau(run), trips, run.path)


def distinct_points(points: Sequence[TailPoint]) -> list[TailPoint]:
    """One point per (Ṽ_s, B̃), the first given, sorted by (B̃, Ṽ_s)."""
    seen: dict[tuple[float, float], TailPoint] = {}
    for p in points:
        seen.setdefault(p.key, p)
    return sorted(seen.values(), key=lambda p: (p.reorientation_ratio, p.swim_speed_ratio))


def naive_tails(points: Sequence[TailPoint], path: Path, *,
                min_points: int = MIN_TAIL_POINTS) -> dict[str, Any]:
    """Fig. 4: naive P^>(T/τ_Ω) per (Ṽ_s, B̃) with exponential tails, and the collapse on exp(−x)."""
    points = distinct_points(points)
    usable = [p for p in points if int(p.trips.observed.sum()) >= 25]
    if len(usable) < min_points:
        raise NotEnoughData(f"fig. 4 needs ≥ {min_points} (Ṽ_s, B̃) points with ≥ 25 naive arrivals; "
                            f"got {len(usable)}" + (f" (of {len(points)} given)" if len(points) != len(usable)
                                                    else ""))
    fig = _figure(11.0, 4.6)
    left, right = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    rows = []
    lowest, top = 1.0, 4.0
    for k, p in enumerate(usable):
        colour, style = POINT_COLOURS[k % len(POINT_COLOURS)], POINT_STYLES[k % len(POINT_STYLES)]
        curve = kaplan_meier(p.trips)
        mean, fit = km_mean(p.trips)
        label = rf"$\tilde V_s$ = {p.swim_speed_ratio:g}, $\tilde B$ = {p.reorientation_ratio:g}"
        T = np.concatenate([[0.0], curve.time])
        S = np.concatenate([[1.0], curve.survival])
        left.step(T / p.tau_omega, S, where="post", color=colour, ls=style,
                  label=label + rf": $\langle T\rangle$ = {mean.value / p.tau_omega:.1f} $\tau_\Omega$")
        grid = np.linspace(fit["fit_start"], max(curve.last_time, fit["fit_start"] + 2 * fit["tau"]), 50)
        left.plot(grid / p.tau_omega, fit["amplitude"] * np.exp(-(grid - fit["fit_start"]) / fit["tau"]),
                  color=colour, ls=":", lw=1.2)
        right.step(T / mean.value, S, where="post", color=colour, ls=style, label=label)
        positive = curve.survival[curve.survival > 0]
        lowest = min(lowest, float(positive[-1]) if positive.size else lowest)
        top = max(top, curve.last_time / mean.value)
        rows.append({"swim_speed_ratio": p.swim_speed_ratio, "reorientation_ratio": p.reorientation_ratio,
                     "km_mean": mean.value, "km_mean_tau_omega": mean.value / p.tau_omega,
                     "km_mean_interval_tau_omega": [mean.low / p.tau_omega, mean.high / p.tau_omega],
                     "tail_tau_tau_omega": fit["tau"] / p.tau_omega, "trips": len(p.trips),
                     "arrivals": int(p.trips.observed.sum()),
                     "censored_fraction": p.trips.censored_fraction, "source": p.source})
    guide = np.linspace(0.0, top, 100)
    right.plot(guide, np.exp(-guide), color="black", ls=":", lw=1.4, label=r"$e^{-x}$")
    for ax in (left, right):
        ax.set_yscale("log")
        ax.set_ylim(0.5 * lowest, 1.3)
    left.plot([], [], color="0.4", ls=":", lw=1.2, label=r"censored exponential tail fit $\propto e^{-T/\tau}$")
    left.set_xlabel(r"arrival time $T/\tau_\Omega$")
    left.set_ylabel(r"$P^>(T)$ (Kaplan–Meier)")
    left.set_title("Naive swimmers: exponential tails of $P^>(T)$")
    left.legend(loc="lower left", fontsize=8)
    right.set_xlabel(r"$T/\langle T\rangle$ ($\langle T\rangle$: Kaplan–Meier mean + exponential tail)")
    right.set_ylabel(r"$P^>(T/\langle T\rangle)$")
    right.set_title(r"Collapse: $P^>(T) \sim \exp(-T/\langle T\rangle)$")
    right.legend(loc="lower left", fontsize=8)
    fig.suptitle("Every naive trip of each run; trips in flight at the end censored", fontsize=10)
    _save(fig, path)
    return {"points": rows}


__all__ = ["MIN_TAIL_POINTS", "TailPoint", "distinct_points", "naive_tails", "naive_track",
           "naive_trajectories", "tail_point", "unwrap_periodic"]
