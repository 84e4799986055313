"""The paper's figures from a :class:`~turbswim_ros.report.rundata.RunData`, as PNG files.

(Over 500 lines on purpose: one short function per figure of the paper plus
their shared style helpers; split by figure, the styles would drift apart.)

One function per figure, each modelled on a figure of the paper (Alageshan,
Verma, Bec, Pandit) and drawn from the log alone:

* :func:`learning_curve` - ⟨T|t,Δ⟩/τ_Ω over training time, smart (solid) and
  naive (dashed), Δ = 10 τ_Ω (Fig. "Learning statistics" (a), Fig. 3D (a));
* :func:`control_map` - the greedy action of every state over time as a
  coloured raster (Fig. "Learning statistics" (b)): 12 × 4 in 2D, 13 × 6 in 3D;
* :func:`arrival_time_distribution` - P^>(T) of both populations, log-linear:
  the Kaplan–Meier estimate of the trips released in the steady window (trips
  in flight at the end censored) with its 95 % Greenwood (log–log) band and
  the censored exponential tail fit, and the collapse P^>(T/⟨T⟩) on exp(−x)
  with ⟨T⟩ the Kaplan–Meier mean (Fig. "Tail" and its inset);
* :func:`vorticity_swimmers` - a vorticity snapshot with the swimmers and
  targets (Fig. "Trap" (b)) beside a few master/slave trajectory pairs;
* :func:`flow_diagnostics` - u_rms, ω_rms and R_λ over time, and E(k) with a
  k^−3 (2D enstrophy cascade) or k^−5/3 (3D) guide.

Times are in units of τ_Ω = 1/ω_rms and measured from the start of the log.
matplotlib is imported only when a figure is drawn, with the Agg canvas of a
bare :class:`matplotlib.figure.Figure` (no pyplot, no global state). Colours
come from the Okabe–Ito palette (distinguishable with the common forms of
colour blindness); the vorticity uses the diverging ``RdBu_r`` map symmetric
about 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ..core.statistics import MASTER, NAIVE, SLAVE, steady_state_mean, windowed_mean_arrival_time
from ..core.survival import kaplan_meier, km_mean
from .rundata import RunData, SwimmerSnapshot, VorticityField

#: Okabe & Ito (2008) colour-blind-safe palette.
OKABE_ITO = {"black": "#000000", "orange": "#E69F00", "sky": "#56B4E9", "green": "#009E73",
             "yellow": "#F0E442", "blue": "#0072B2", "vermillion": "#D55E00", "purple": "#CC79A7"}
SMART_COLOUR, NAIVE_COLOUR = OKABE_ITO["blue"], OKABE_ITO["vermillion"]
ACTION_COLOURS = (OKABE_ITO["sky"], OKABE_ITO["orange"], OKABE_ITO["green"], OKABE_ITO["purple"],
                  OKABE_ITO["blue"], OKABE_ITO["vermillion"])
PAIR_COLOURS = (OKABE_ITO["yellow"], OKABE_ITO["green"], OKABE_ITO["orange"], OKABE_ITO["sky"],
                OKABE_ITO["purple"])
POPULATIONS = ((MASTER, "smart", SMART_COLOUR, "-"), (NAIVE, "naive", NAIVE_COLOUR, "--"))

FIGURE_FILES = {
    "learning_curve": "learning_curve.png",
    "control_map": "control_map.png",
    "arrival_time_distribution": "arrival_time_distribution.png",
    "vorticity_swimmers": "vorticity_swimmers.png",
    "flow_diagnostics": "flow_diagnostics.png",
}

STYLE = {
    "figure.dpi": 100, "savefig.dpi": 150, "savefig.bbox": "tight", "savefig.facecolor": "white",
    "font.size": 10, "axes.titlesize": 11, "axes.labelsize": 10, "legend.fontsize": 9,
    "axes.spines.top": False, "axes.spines.right": False, "axes.grid": True, "grid.alpha": 0.25,
    "grid.linewidth": 0.6, "lines.linewidth": 1.8, "legend.frameon": False,
    "mathtext.fontset": "dejavusans",
}

ACTION_TEXT = {"T": r"$\hat{T}$", "-T": r"$-\hat{T}$", "T_perp": r"$\hat{T}_\perp$",
               "-T_perp": r"$-\hat{T}_\perp$", "Txw": r"$\hat{T}\times\hat{\omega}$",
               "-Txw": r"$-\hat{T}\times\hat{\omega}$"}

MAX_RASTER_COLUMNS = 1500
MAX_DOTS = 3000
TRAJECTORY_PAIRS = 4


class NotEnoughData(Exception):
    """The log does not hold what a figure needs (the message says what is missing)."""


@dataclass
class FigureSet:
    """The figures made (name → file) and those skipped (name → reason), with notes for the summary."""

    made: dict[str, Path] = field(default_factory=dict)
    skipped: dict[str, str] = field(default_factory=dict)
    notes: dict[str, Any] = field(default_factory=dict)


# ---------------------------------------------------------------------------- helpers
def _figure(width: float, height: float) -> Any:
    from matplotlib.figure import Figure

    return Figure(figsize=(width, height), layout="constrained")


def _save(fig: Any, path: Path) -> Path:
    path = Path(path)
    fig.savefig(path, format="png")
    return path


def _tau(run: RunData) -> float:
    tau = run.tau_omega
    if not (tau > 0 and math.isfinite(tau)):
        raise NotEnoughData("τ_Ω is unknown: no reference statistics in the parameters and no flow "
                            "diagnostics")
    return tau


def action_text(label: str) -> str:
    """An action label of the state space as mathtext (``T_perp`` → T̂⊥)."""
    return ACTION_TEXT.get(label, label)


def state_text(label: str) -> str:
    """A state label with subscripts and a true minus sign (``ω>ω0`` → ``ω>ω₀``)."""
    return (label.replace("ω0", "ω₀").replace("ω1", "ω₁").replace("-", "−")
            .replace("T_perp", "T⊥").replace("Txw", "T×ω"))


def _delta(run: RunData, delta_tau: float, tau: float) -> tuple[float, str]:
    """Δ in time units, shortened to a quarter of the run if the run is shorter than 2Δ."""
    span = run.end_time - run.start_time
    delta = delta_tau * tau
    if span >= 2 * delta:
        return delta, ""
    short = span / 4
    return short, (f"the run lasts {span / tau:.3g} τ_Ω, less than 2Δ: Δ shortened from "
                   f"{delta_tau:g} to {short / tau:.3g} τ_Ω")


def _broken(points: np.ndarray, length: float) -> np.ndarray:
    """Positions (m, 2) with NaN rows inserted where the path wraps around the periodic box."""
    if len(points) < 2:
        return points
    jumps = np.any(np.abs(np.diff(points, axis=0)) > 0.5 * length, axis=1)
    out = [points[0]]
    for k in range(1, len(points)):
        if jumps[k - 1]:
            out.append(np.full(points.shape[1], np.nan))
        out.append(points[k])
    return np.asarray(out)


def _thin(count: int, limit: int) -> np.ndarray:
    """At most ``limit`` evenly spread row indices out of ``count``."""
    return np.arange(count) if count <= limit else np.linspace(0, count - 1, limit).round().astype(int)


# ---------------------------------------------------------------------------- figures
def learning_curve(run: RunData, path: Path, *, delta_tau: float = 10.0,
                   steady_from: float = 0.5) -> dict[str, Any]:
    """⟨T|t,Δ⟩/τ_Ω against t/τ_Ω for smart (solid) and naive (dashed) swimmers."""
    tau = _tau(run)
    if not len(run.arrivals):
        raise NotEnoughData("no arrivals in the log")
    delta, note = _delta(run, delta_tau, tau)
    start, end = run.start_time, run.end_time
    times = np.linspace(start, end - delta, 400)
    t_steady = run.steady_state_start(steady_from)
    fig = _figure(7.0, 4.2)
    ax = fig.add_subplot()
    top = 0.0
    for code, name, colour, style in POPULATIONS:
        arrival, T = run.population(code)
        if not arrival.size:
            continue
        curve = windowed_mean_arrival_time(arrival, T, times, delta)
        ax.plot((times - start) / tau, curve / tau, color=colour, ls=style, label=f"{name}")
        mean = steady_state_mean(arrival, T, t_steady)
        if math.isfinite(mean):
            ax.axhline(mean / tau, color=colour, ls=":", lw=1.0,
                       label=rf"{name}: window mean {mean / tau:.2f} $\tau_\Omega$ (censored trips excluded)")
        top = max(top, float(np.nanmax(curve / tau)) if np.isfinite(curve).any() else 0.0)
    x = (times - start) / tau
    ax.plot(x, x + delta / tau, color="0.55", lw=1.0, ls="-.",
            label=r"bound $\langle T|t,\Delta\rangle \leq t+\Delta$")
    ax.axvspan((t_steady - start) / tau, x[-1], color="0.92", zorder=0, lw=0,
               label=r"steady window (gives $\langle T\rangle$)")
    ax.set_xlim(0.0, x[-1])
    ax.set_ylim(0.0, 1.15 * top if top > 0 else None)
    ax.set_xlabel(r"training time $t/\tau_\Omega$")
    ax.set_ylabel(r"$\langle T\,|\,t,\Delta\rangle/\tau_\Omega$")
    title = rf"Mean arrival time over a sliding window $\Delta$ = {delta / tau:.3g} $\tau_\Omega$"
    ax.set_title(title + ("\n(" + note + ")" if note else ""))
    ax.legend(loc="best")
    _save(fig, path)
    return {"delta_tau_omega": delta / tau, "delta_note": note}


def control_map(run: RunData, path: Path) -> dict[str, Any]:
    """The greedy action of each state over time, a raster coloured by action."""
    tau = _tau(run)
    times, maps = run.control_maps()
    if not times.size:
        raise NotEnoughData("no Q matrix in the log")
    num_states, num_actions = run.q_values.shape[1:]
    if num_actions > len(ACTION_COLOURS):
        raise NotEnoughData(f"{num_actions} actions: more than the {len(ACTION_COLOURS)} colours")
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    end = max(run.end_time, times[-1])
    if times.size > MAX_RASTER_COLUMNS:
        edges = np.linspace(times[0], end, MAX_RASTER_COLUMNS + 1)
        maps = maps[np.searchsorted(times, edges[:-1], side="right") - 1]
    else:
        last = end if end > times[-1] else times[-1] + max(tau * 1e-3, 1e-9)
        edges = np.append(times, last)
    x = (edges - run.start_time) / tau
    fig = _figure(8.0, 1.6 + 0.3 * num_states)
    ax = fig.add_subplot()
    ax.grid(False)
    ax.pcolormesh(x, np.arange(num_states + 1) - 0.5, maps.T,
                  cmap=ListedColormap(ACTION_COLOURS[:num_actions]),
                  vmin=-0.5, vmax=num_actions - 0.5, shading="flat", rasterized=True)
    groups = (4, 8) if num_states == 12 else ((1, 7) if num_states == 13 else ())
    for boundary in groups:
        ax.axhline(boundary - 0.5, color="white", lw=2.0)
    ax.set_yticks(range(num_states))
    ax.set_yticklabels([state_text(s) for s in run.state_labels] or range(num_states), fontsize=8)
    ax.set_ylim(num_states - 0.5, -0.5)
    ax.set_xlim(x[0], x[-1])
    ax.set_xlabel(r"training time $t/\tau_\Omega$")
    ax.set_ylabel("state")
    ax.set_title(f"Control map over time: greedy action of each of the {num_states} states")
    handles = [Patch(facecolor=ACTION_COLOURS[a], label=action_text(label))
               for a, label in enumerate(run.action_labels or [str(a) for a in range(num_actions)])]
    ax.legend(handles=handles, title="action ô", loc="upper left", bbox_to_anchor=(1.01, 1.0))
    _save(fig, path)
    return {"q_matrices": int(times.size), "shape": [int(num_states), int(num_actions)]}


def arrival_time_distribution(run: RunData, path: Path, *, steady_from: float = 0.5) -> dict[str, Any]:
    """P^>(T) of smart and naive swimmers: Kaplan–Meier of the trips released in the steady window
    (in-flight trips censored) with its Greenwood band and censored exponential tail; the collapse."""
    tau = _tau(run)
    t_steady = run.steady_state_start(steady_from)
    samples = []
    for code, name, colour, style in POPULATIONS:
        trips = run.trips(code).started_in(t_steady) if run.num_swimmers else None
        if trips is not None and int(trips.observed.sum()) >= 3:
            samples.append((name, colour, style, trips))
    if not samples:
        raise NotEnoughData("fewer than 3 arrivals of trips released in the steady window, or no "
                            "swimmers.num_swimmers in the log")
    fig = _figure(10.0, 4.2)
    left, right = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    fits: dict[str, Any] = {}
    lowest, top = 1.0, 5.0
    for name, colour, style, trips in samples:
        curve = kaplan_meier(trips)
        low, high = curve.band(0.95)
        x = np.concatenate([[0.0], curve.time]) / tau
        left.step(x, np.concatenate([[1.0], curve.survival]), where="post", color=colour, ls=style,
                  label=f"{name} ({curve.count_events} arrivals, {curve.count - curve.count_events} in flight)")
        left.fill_between(x, np.concatenate([[1.0], low]), np.concatenate([[1.0], high]), step="post",
                          color=colour, alpha=0.2, lw=0)
        positive = curve.survival[curve.survival > 0]
        lowest = min(lowest, float(positive[-1]) if positive.size else lowest)
        try:
            mean, fit = km_mean(trips)
        except ValueError:
            continue
        fits[name] = {**fit, "km_mean": mean.value}
        grid = np.linspace(fit["fit_start"], max(curve.last_time, fit["fit_start"] + 3 * fit["tau"]), 50)
        left.semilogy(grid / tau, fit["amplitude"] * np.exp(-(grid - fit["fit_start"]) / fit["tau"]),
                      color=colour, ls=":", lw=1.4, alpha=0.9,
                      label=rf"{name} tail $\propto e^{{-T/\tau}}$, $\tau$ = {fit['tau'] / tau:.2f} $\tau_\Omega$")
        right.step(np.concatenate([[0.0], curve.time]) / mean.value, np.concatenate([[1.0], curve.survival]),
                   where="post", color=colour, ls=style, label=name)
        top = max(top, curve.last_time / mean.value)
    guide = np.linspace(0.0, top, 100)
    right.semilogy(guide, np.exp(-guide), color="black", ls=":", lw=1.2, label=r"$e^{-x}$")
    left.set_yscale("log")
    left.set_xlabel(r"arrival time $T/\tau_\Omega$")
    left.set_ylabel(r"$P^>(T)$ (Kaplan–Meier, 95 % Greenwood band)")
    left.set_title(r"Complementary distribution of arrival times")
    left.legend(loc="lower left", fontsize=8)
    right.set_xlabel(r"$T/\langle T\rangle$ ($\langle T\rangle$: Kaplan–Meier mean)")
    right.set_ylabel(r"$P^>(T/\langle T\rangle)$")
    right.set_title(r"Collapse: $P^> \sim \exp(-T/\langle T\rangle)$")
    right.legend(loc="lower left")
    for ax in (left, right):
        ax.set_ylim(0.5 * lowest, 1.3)
    fig.suptitle(rf"Trips released after t = {(t_steady - run.start_time) / tau:.3g} $\tau_\Omega$ "
                 "(steady window); trips in flight at the end censored", fontsize=10)
    _save(fig, path)
    return {"tail_fits": fits}


def _pick_snapshot(run: RunData) -> tuple[VorticityField, SwimmerSnapshot | None]:
    if not run.vorticity:
        raise NotEnoughData("no vorticity snapshot in the log")
    states = {s.step: s for s in run.swimmer_states}
    common = [v for v in run.vorticity if v.step in states]
    if common:
        field_ = common[-1]
        return field_, states[field_.step]
    field_ = run.vorticity[-1]
    if not run.swimmer_states:
        return field_, None
    nearest = min(run.swimmer_states, key=lambda s: abs(s.time - field_.time))
    return field_, nearest


def _episodes(run: RunData, until: SwimmerSnapshot, pairs: int) -> list[dict[str, Any]]:
    """The current episodes (same target, up to ``until``) of the masters with the longest ones."""
    records = [s for s in run.swimmer_states if s.step <= until.step]
    if len(records) < 3:
        return []
    last = records[-1]
    masters = np.flatnonzero(last.population == MASTER)
    if not masters.size:
        return []
    ids = last.swimmer_id[masters]
    target = last.target[masters]
    length = np.zeros(ids.size, dtype=np.int64)
    alive = np.ones(ids.size, dtype=bool)
    rows_by_record = []
    for record in reversed(records):
        rows_master = np.flatnonzero(record.population == MASTER)
        lookup = dict(zip(record.swimmer_id[rows_master].tolist(), rows_master.tolist()))
        rows = np.array([lookup.get(i, -1) for i in ids.tolist()])
        same = (rows >= 0)
        same[same] &= np.all(record.target[rows[same]] == target[same], axis=1)
        alive &= same
        length += alive
        rows_by_record.append(rows)
        if not alive.any():
            break
    chosen = np.lexsort((ids, -length))[:pairs]
    chosen = chosen[length[chosen] >= 3]
    out = []
    reversed_records = list(reversed(records))
    for c in chosen:
        n = int(length[c])
        master_path, slave_path = [], []
        for record, rows in zip(reversed_records[:n], rows_by_record[:n]):
            row = rows[c]
            master_path.append(record.position[row])
            slave_rows = np.flatnonzero((record.population == SLAVE) & (record.swimmer_id == ids[c]))
            slave_path.append(record.position[slave_rows[0]] if slave_rows.size
                              else np.full(record.dimension, np.nan))
        out.append({"id": int(ids[c]), "target": target[c], "master": np.asarray(master_path[::-1]),
                    "slave": np.asarray(slave_path[::-1]),
                    "duration": records[-1].time - reversed_records[n - 1].time})
    return out


def _vorticity_panel(ax: Any, field_: VorticityField, tau: float, alpha: float = 1.0) -> Any:
    h_x, h_y = field_.spacing
    L_x, L_y = field_.box_size[:2]
    data = field_.data.astype(np.float64) * tau
    limit = float(np.percentile(np.abs(data), 99.5)) or 1.0
    # the periodic image of the first row and column closes the box up to x = L, y = L
    data = np.concatenate([data, data[:1]], axis=0)
    data = np.concatenate([data, data[:, :1]], axis=1)
    image = ax.imshow(data.T, origin="lower", cmap="RdBu_r", vmin=-limit, vmax=limit, alpha=alpha,
                      extent=(-h_x / 2, L_x + h_x / 2, -h_y / 2, L_y + h_y / 2),
                      interpolation="bilinear")
    ax.set_xlim(0, L_x)
    ax.set_ylim(0, L_y)
    ax.set_aspect("equal")
    ax.grid(False)
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    return image


def vorticity_swimmers(run: RunData, path: Path) -> dict[str, Any]:
    """A vorticity snapshot with swimmers (dots by population) and targets, and master/slave pairs."""
    tau = _tau(run)
    field_, states = _pick_snapshot(run)
    episodes = _episodes(run, states, TRAJECTORY_PAIRS) if states is not None else []
    from matplotlib.lines import Line2D

    panels = 2 if episodes else 1
    fig = _figure(6.0 * panels + 0.8, 5.6)
    axes = [fig.add_subplot(1, panels, k + 1) for k in range(panels)]
    image = _vorticity_panel(axes[0], field_, tau)
    where = "" if field_.dimension == 2 else " (plane z = 0; swimmers projected on it)"
    t_field = (field_.time - run.start_time) / tau
    title = rf"Vorticity at t = {t_field:.3g} $\tau_\Omega$" + where
    target_radius = float(run.parameters.get("swimmers", {}).get("target_radius", 0.02)) * run.length
    if states is not None:
        if states.step != field_.step:
            title += rf", swimmers at t = {(states.time - run.start_time) / tau:.3g} $\tau_\Omega$"
        smart = np.flatnonzero(states.population == MASTER)
        naive = np.flatnonzero(states.population == NAIVE)
        for rows, colour, edge in ((naive, OKABE_ITO["yellow"], "black"), (smart, "black", "white")):
            rows = rows[_thin(rows.size, MAX_DOTS)]
            axes[0].scatter(states.position[rows, 0], states.position[rows, 1], s=9, c=colour,
                            edgecolors=edge, linewidths=0.4, zorder=3)
        shown = smart[_thin(smart.size, 300)]
        axes[0].scatter(states.target[shown, 0], states.target[shown, 1], s=14, marker="+",
                        c=OKABE_ITO["green"], linewidths=0.9, zorder=2)
        axes[0].legend(handles=[
            Line2D([], [], ls="", marker="o", mfc="black", mec="white", label="smart (master)"),
            Line2D([], [], ls="", marker="o", mfc=OKABE_ITO["yellow"], mec="black", label="naive"),
            Line2D([], [], ls="", marker="+", mec=OKABE_ITO["green"], label="targets of smart swimmers")],
            loc="upper center", bbox_to_anchor=(0.5, -0.09), ncol=3, fontsize=8)
    axes[0].set_title(title)
    if episodes:
        from matplotlib.patches import Circle

        ax = axes[1]
        _vorticity_panel(ax, field_, tau, alpha=0.45)
        for k, episode in enumerate(episodes):
            colour = PAIR_COLOURS[k % len(PAIR_COLOURS)]
            master = _broken(episode["master"][:, :2], run.length)
            slave = _broken(episode["slave"][:, :2], run.length)
            ax.plot(master[:, 0], master[:, 1], color=colour, lw=2.2, path_effects=_outline())
            ax.plot(slave[:, 0], slave[:, 1], color=colour, lw=1.5, ls="--", path_effects=_outline())
            ax.plot(*episode["master"][0, :2], marker="o", ms=6, mfc=colour, mec="black")
            ax.plot(*episode["target"][:2], marker="*", ms=13, mfc=colour, mec="black")
            ax.add_patch(Circle(tuple(episode["target"][:2]), target_radius, fill=False, ec="black",
                                lw=0.8))
        ax.legend(handles=[Line2D([], [], color="0.2", lw=2.2, label="master (smart)"),
                           Line2D([], [], color="0.2", lw=1.5, ls="--", label="slave (naive; restarted at the "
                                  "master at each state change)"),
                           Line2D([], [], ls="", marker="o", mfc="0.6", mec="black",
                                  label="first record of the episode"),
                           Line2D([], [], ls="", marker="*", ms=11, mfc="0.6", mec="black",
                                  label="target (circle: capture radius)")],
                  loc="upper center", bbox_to_anchor=(0.5, -0.09), ncol=2, fontsize=8)
        ax.set_title(f"{len(episodes)} master/slave pairs up to the snapshot time")
    label = r"$\omega_z\,\tau_\Omega$"
    fig.colorbar(image, ax=axes, shrink=0.8, label=label)
    _save(fig, path)
    return {"snapshot_time_tau_omega": t_field, "trajectory_pairs": [e["id"] for e in episodes]}


def _outline() -> list[Any]:
    from matplotlib import patheffects

    return [patheffects.Stroke(linewidth=3.2, foreground="black", alpha=0.6), patheffects.Normal()]


def flow_diagnostics(run: RunData, path: Path) -> dict[str, Any]:
    """u_rms, ω_rms, R_λ over time and the time-averaged E(k) with its cascade guide."""
    tau = _tau(run)
    d = run.diagnostics
    if not d or not d["time"].size:
        raise NotEnoughData("no flow diagnostics in the log")
    x = (d["time"] - run.start_time) / tau
    reference = run.parameters.get("reference_statistics", {})
    fig = _figure(10.0, 6.4)
    grid = fig.add_gridspec(3, 2, width_ratios=(1.15, 1.0))
    rows = (("u_rms", r"$u_{rms}$", OKABE_ITO["blue"]),
            ("omega_rms", r"$\omega_{rms}$", OKABE_ITO["vermillion"]),
            ("reynolds_lambda", r"$R_\lambda$", OKABE_ITO["green"]))
    first = None
    for k, (key, label, colour) in enumerate(rows):
        ax = fig.add_subplot(grid[k, 0], sharex=first)
        first = first or ax
        ax.plot(x, d[key], color=colour, marker="o" if x.size < 30 else None, ms=3)
        if key in reference:
            ax.axhline(reference[key], color="0.4", ls="--", lw=1.0,
                       label=r"reference (sets $V_s$, $B$, $\omega_0$)")
            ax.legend(loc="best", fontsize=8)
        ax.set_ylabel(label)
        if k < len(rows) - 1:
            ax.tick_params(labelbottom=False)
    first.set_title("Flow statistics over time")
    ax.set_xlabel(r"time $t/\tau_\Omega$")
    spectrum_ax = fig.add_subplot(grid[:, 1])
    k_all = run.wavenumber
    with np.errstate(invalid="ignore"):
        mean = np.nanmean(run.spectra, axis=0)
    keep = (k_all > 0) & (mean > 0)
    if keep.sum() >= 2:
        k, E = k_all[keep], mean[keep]
        last = run.spectra[-1][keep]
        spectrum_ax.loglog(k, last, color="0.65", lw=1.0, label="last snapshot")
        spectrum_ax.loglog(k, E, color=OKABE_ITO["blue"], label=f"time average ({run.spectra.shape[0]})")
        dim = run.dimension or 2
        slope, text = (-3.0, r"$k^{-3}$") if dim == 2 else (-5.0 / 3.0, r"$k^{-5/3}$")
        k_peak = float(k[np.argmax(E)])
        k0 = min(max(2.0 * k_peak, float(k[0])), float(k[-1]) / 2)
        k1 = min(4.0 * k0, float(k[-1]))
        guide_k = np.geomspace(k0, k1, 20)
        anchor = float(np.interp(k0, k, E))
        spectrum_ax.loglog(guide_k, 3.0 * anchor * (guide_k / k0) ** slope, color="black", ls="--",
                           lw=1.2, label=text + (" (enstrophy cascade)" if dim == 2 else " (Kolmogorov)"))
        flow = run.parameters.get("flow", {})
        band = ((flow.get("forcing_k_min"), flow.get("forcing_k_max")) if dim == 2
                else (0.5, flow.get("injection_k_max")))
        if all(isinstance(b, (int, float)) for b in band):
            spectrum_ax.axvspan(band[0], band[1], color=OKABE_ITO["orange"], alpha=0.15, lw=0,
                                label="forced wavenumbers")
        if isinstance(flow.get("n"), int):
            spectrum_ax.axvline(flow["n"] / 3, color="0.4", ls=":", lw=1.0, label=r"dealiasing $k_{max}=n/3$")
        spectrum_ax.set_ylim(max(float(E.min()) * 0.3, float(E.max()) * 1e-12), float(E.max()) * 5)
        spectrum_ax.legend(loc="lower left", fontsize=8)
    spectrum_ax.set_xlabel(r"wavenumber $k$")
    spectrum_ax.set_ylabel(r"$E(k)$")
    spectrum_ax.set_title("Energy spectrum")
    _save(fig, path)
    return {"diagnostics": int(x.size)}


FIGURES: dict[str, Callable[..., dict[str, Any]]] = {
    "learning_curve": learning_curve,
    "control_map": control_map,
    "arrival_time_distribution": arrival_time_distribution,
    "vorticity_swimmers": vorticity_swimmers,
    "flow_diagnostics": flow_diagnostics,
}


def make_figures(run: RunData, out: str | Path, *, delta_tau: float = 10.0,
                 steady_from: float = 0.5) -> FigureSet:
    """Draw every figure the log allows into ``out``; the others are listed with the reason."""
    import matplotlib

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    result = FigureSet()
    options = {"learning_curve": {"delta_tau": delta_tau, "steady_from": steady_from},
               "arrival_time_distribution": {"steady_from": steady_from}}
    with matplotlib.rc_context(STYLE):
        for name, draw in FIGURES.items():
            path = out / FIGURE_FILES[name]
            try:
                result.notes[name] = draw(run, path, **options.get(name, {}))
            except NotEnoughData as exc:
                result.skipped[name] = str(exc)
                continue
            result.made[name] = path
    return result


__all__ = ["FIGURES", "FIGURE_FILES", "FigureSet", "NotEnoughData", "OKABE_ITO", "arrival_time_distribution",
           "control_map", "flow_diagnostics", "learning_curve", "make_figures", "vorticity_swimmers"]
