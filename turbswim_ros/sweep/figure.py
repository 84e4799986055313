"""The paper's figure of ⟨T⟩ against Ṽ_s (fig. "T_VS_Vs"), drawn from an aggregated sweep.

Panel (a), as in the paper: ⟨T⟩/τ_Ω against Ṽ_s, one colour per B̃,
the smart swimmers (adversarial Q-learning, or the variant's controller) as solid lines with filled markers, the
naive strategy as dotted lines with open markers. ⟨T⟩ is the Kaplan–Meier
mean (trips in flight at the end censored) when every group has it, with
the window mean (censored trips excluded) as thin faint lines beside it;
otherwise (older summaries) the window mean alone, with its within-run 95 %
half-width combined over seeds (thin, lighter) beside the standard error of
the seed means (thick, capped). The title of the panel names the estimator.
The inset is P^>(T) of one point (all its seeds' measurement-window
arrivals pooled, censored trips excluded), log-linear, smart solid and naive dotted, as the paper's
inset showing the exponential tail.

Panel (b), which the paper does not have, makes the comparison explicit:
the per-seed ratio ⟨T⟩_smart/⟨T⟩_naive of the same estimator (small dots)
and its mean with the Student-t 95 % interval over seeds, against 1.

matplotlib is imported lazily, with a bare :class:`~matplotlib.figure.Figure`
on the Agg canvas (no pyplot, no global state), the report's style and the
Okabe–Ito palette.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping, Sequence

import numpy as np

if TYPE_CHECKING:   # pragma: no cover
    from .aggregate import GroupRow

B_COLOURS = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000")


def _finite(values: Sequence[float]) -> np.ndarray:
    return np.array([v if v is not None and math.isfinite(v) else np.nan for v in values], dtype=np.float64)


def smart_label(controller: str) -> str:
    """The legend's name of the smart swimmers steered by ``controller``."""
    return "adversarial Q (smart)" if controller == "adversarial_q" else f"{controller} (smart)"


def _finish(fig: Any, path: Path, title: str, fontsize: float = 11) -> None:
    """Title, layout, and the PNG at ``path`` (its folder made)."""
    if title:
        fig.suptitle(title, fontsize=fontsize)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png")


def sweep_figure(groups: Sequence["GroupRow"], inset: Mapping[str, Any] | None, path: str | Path, *,
                 title: str = "", controller: str = "adversarial_q") -> Path:
    """Draw the figure (module docstring) into ``path`` (PNG) and return it; ``controller`` names
    the smart swimmers' controller in the legend (a variant may steer them otherwise)."""
    import matplotlib
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from ..core.statistics import ccdf
    from ..report.figures import STYLE

    path = Path(path)
    b_values = sorted({g.reorientation_ratio for g in groups})
    key = "_km" if groups and all(math.isfinite(g.smart_km_T) and math.isfinite(g.naive_km_T) for g in groups) else ""
    what = ("⟨T⟩ Kaplan–Meier (thin: window mean)" if key else "⟨T⟩ window mean, censored trips excluded")
    with matplotlib.rc_context(STYLE):
        fig = Figure(figsize=(11.0, 4.6))
        FigureCanvasAgg(fig)
        ax, ax_ratio = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1.6, 1.0]})
        offsets = np.linspace(-0.012, 0.012, max(1, len(b_values)))
        for k, b in enumerate(b_values):
            colour = B_COLOURS[k % len(B_COLOURS)]
            rows = sorted((g for g in groups if g.reorientation_ratio == b), key=lambda g: g.swim_speed_ratio)
            vs = np.array([g.swim_speed_ratio for g in rows])
            span = (vs.max() - vs.min()) if vs.size > 1 else 1.0
            for name, style, marker, face, shift in (("smart", "-", "o", colour, -1), ("naive", ":", "s", "white", 1)):
                mean = _finite([getattr(g, f"{name}{key}_T") for g in rows])
                se = _finite([getattr(g, f"{name}{key}_T_se") for g in rows])
                within = _finite([getattr(g, f"{name}_T_within") if not key else math.nan for g in rows])
                x = vs + shift * 0.006 * span + offsets[k] * span
                if key:   # the window mean beside it, thin: how far censoring moved it
                    ax.plot(x, _finite([getattr(g, f"{name}_T") for g in rows]), style, color=colour,
                            marker=marker, markersize=3, markerfacecolor=face, lw=0.8, alpha=0.4, zorder=1)
                label = f"B̃ = {b:g}, {smart_label(controller) if name == 'smart' else 'naive'}"
                ax.plot(x, mean, style, color=colour, marker=marker, markerfacecolor=face,
                        markeredgecolor=colour, label=label, zorder=3)
                if np.any(np.isfinite(se)):
                    ax.errorbar(x, mean, yerr=se, fmt="none", ecolor=colour, elinewidth=1.8, capsize=4,
                                zorder=2)
                if np.any(np.isfinite(within)):
                    ax.errorbar(x + 0.004 * span, mean, yerr=within, fmt="none", ecolor=colour, alpha=0.45,
                                elinewidth=0.9, capsize=2, zorder=1)
            ratio = _finite([getattr(g, f"ratio{key}") for g in rows])
            low = _finite([getattr(g, f"ratio{key}_ci_low") for g in rows])
            high = _finite([getattr(g, f"ratio{key}_ci_high") for g in rows])
            x = vs + offsets[k] * span
            ax_ratio.plot(x, ratio, "-", color=colour, marker="o", label=f"B̃ = {b:g}", zorder=3)
            ok = np.isfinite(low) & np.isfinite(high)
            if ok.any():
                ax_ratio.errorbar(x[ok], ratio[ok], yerr=[ratio[ok] - low[ok], high[ok] - ratio[ok]],
                                  fmt="none", ecolor=colour, capsize=4, zorder=2)
            for xi, g in zip(x, rows):
                seeds = _finite(g.seed_km_ratios if key else g.seed_ratios)
                ax_ratio.plot(np.full(seeds.size, xi), seeds, ".", color=colour, alpha=0.4, markersize=4)
        ax.set_xlabel(r"$\tilde V_s = V_s/u_{rms}$")
        ax.set_ylabel(r"$\langle T\rangle/\tau_\Omega$")
        ax.set_title(f"(a) {what}: smart (solid) vs naive (dotted)", fontsize=9)
        # colour is B̃, line style the population: five entries, in the corner the curves leave free
        # (above the slow swimmers' ⟨T⟩ at small Ṽ_s, left of the inset)
        from matplotlib.lines import Line2D

        handles = [Line2D([], [], color=B_COLOURS[k % len(B_COLOURS)], marker="o", label=f"B̃ = {b:g}")
                   for k, b in enumerate(b_values)]
        handles += [Line2D([], [], color="0.35", ls="-", marker="o", label=smart_label(controller)),
                    Line2D([], [], color="0.35", ls=":", marker="s", markerfacecolor="white", label="naive")]
        ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(0.2, 0.99), fontsize=7.5, ncol=1,
                  framealpha=0.9)
        ax_ratio.axhline(1.0, color="black", linewidth=1.0, linestyle="--")
        ax_ratio.set_xlabel(r"$\tilde V_s$")
        ax_ratio.set_ylabel(r"$\langle T\rangle_{smart}/\langle T\rangle_{naive}$")
        ax_ratio.set_title("(b) ratio: seeds (dots), mean ± 95 % over seeds")
        ax_ratio.legend(loc="best", fontsize=8)
        if inset is not None and (inset["smart"].size or inset["naive"].size):
            box = ax.inset_axes([0.60, 0.56, 0.38, 0.40])
            for name, style, colour in (("smart", "-", "#0072B2"), ("naive", ":", "#D55E00")):
                T = inset[name]
                if T.size:
                    t_sorted, p = ccdf(T)
                    box.semilogy(t_sorted, p, style, color=colour, linewidth=1.4, label=name)
            box.set_xlabel(r"$T/\tau_\Omega$", fontsize=7)
            box.set_ylabel(r"$P^>(T)$", fontsize=7)
            box.tick_params(labelsize=6)
            box.set_title(f"Ṽ_s = {inset['swim_speed_ratio']:g}, B̃ = {inset['reorientation_ratio']:g} "
                          f"(seeds {' '.join(map(str, inset['seeds']))})", fontsize=7)
            box.legend(fontsize=6, loc="upper right")
        _finish(fig, path, title)
    return path


def learning_figure(curves: Sequence[Mapping[str, Any]], path: str | Path, *, title: str = "",
                    controller: str = "adversarial_q") -> Path:
    """⟨T|t,Δ⟩/τ_Ω over training time, one panel per seed: smart solid, naive dotted.

    The paper's fig. "Learning statistics" (a) for every seed of one point,
    with the start of the measurement window (grey band) and the time the
    control map last changed (dashed line), so that seed-to-seed differences
    in when learning happened are visible.
    """
    import matplotlib
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from ..report.figures import NAIVE_COLOUR, SMART_COLOUR, STYLE

    path = Path(path)
    with matplotlib.rc_context(STYLE):
        fig = Figure(figsize=(3.6 * len(curves) + 0.6, 3.4))
        FigureCanvasAgg(fig)
        axes = np.atleast_1d(fig.subplots(1, len(curves), sharey=True))
        for ax, c in zip(axes, curves):
            ax.plot(c["t"], c["smart"], "-", color=SMART_COLOUR, label=smart_label(controller))
            ax.plot(c["t"], c["naive"], ":", color=NAIVE_COLOUR, label="naive")
            ax.axvspan(c["window_from"], c["t"][-1] if len(c["t"]) else c["window_from"], color="0.9", zorder=0)
            settled = c.get("settled")
            if settled is not None and math.isfinite(settled):
                ax.axvline(max(settled, 0.0), color="black", linestyle="--", linewidth=0.9,
                           label="control map last changed")
            ax.set_title(f"seed {c['seed']}: map {c.get('control_map', '')}", fontsize=9)
            ax.set_xlabel(r"$t/\tau_\Omega$")
        axes[0].set_ylabel(r"$\langle T|t,\Delta=10\tau_\Omega\rangle/\tau_\Omega$")
        axes[0].legend(fontsize=7, loc="lower right")
        _finish(fig, path, title + " (grey: measurement window)" if title else "", fontsize=10)
    return path


def evaluation_figure(rows: Sequence[Any], path: str | Path, *, title: str = "") -> Path | None:
    """The frozen-policy phase of a sweep, one marker per variant at each (Ṽ_s, B̃): PNG at ``path``.

    Panel (a): ⟨T⟩/τ_Ω of each variant's frozen controller (filled) and of the
    naive swimmers of the same runs (open, grey), mean over the evaluation
    seeds with its t interval (one training seed) or over the training seeds'
    policies (several). Panel (b): ⟨T⟩_smart/⟨T⟩_naive with the same
    intervals, against 1. ``rows``: the aggregate's point rows; None (and no
    file) where no point has been evaluated.
    """
    import matplotlib
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from ..core.statistics import t_interval
    from ..report.figures import STYLE
    from .evaluation import read_evaluation

    found: dict[tuple[float, float], dict[str, list[dict[str, Any]]]] = {}
    for row in rows:
        record = read_evaluation(row.folder) if getattr(row, "folder", None) else None
        if record is not None:
            key = (row.swim_speed_ratio, row.reorientation_ratio)
            found.setdefault(key, {}).setdefault(row.variant, []).append(record)
    if not found:
        return None

    def summary(records: list[dict[str, Any]], field: str) -> tuple[float, float, float]:
        if len(records) == 1:                        # one policy: the interval over its evaluation seeds
            value = records[0][field]
            return value["mean"], value["low"], value["high"]
        return t_interval([r[field]["mean"] for r in records])

    points = sorted(found, key=lambda k: (k[1], k[0]))
    variants = sorted({v for per in found.values() for v in per})
    path = Path(path)
    with matplotlib.rc_context(STYLE):
        fig = Figure(figsize=(4.2 + 1.3 * len(points), 4.4))
        FigureCanvasAgg(fig)
        ax_t, ax_ratio = fig.subplots(1, 2)
        width = 0.8 / (len(variants) + 1)
        x = np.arange(len(points), dtype=float)
        for j, variant in enumerate(variants + ["naive"]):
            colour = "0.45" if variant == "naive" else B_COLOURS[j % len(B_COLOURS)]
            offset = (j - len(variants) / 2) * width
            for axis, field in ((ax_t, "smart_tau_omega"), (ax_ratio, "ratio_smart_over_naive")):
                if variant == "naive" and axis is ax_ratio:
                    continue
                values = []
                for key in points:
                    per = found[key]
                    records = per.get(variant) or (next(iter(per.values())) if variant == "naive" else None)
                    name = "naive_tau_omega" if variant == "naive" else field
                    values.append(summary(records, name) if records else (math.nan,) * 3)
                mean, low, high = (_finite(list(v)) for v in zip(*values))
                err = np.vstack([mean - low, high - mean])
                err = np.where(np.isfinite(err), err, 0.0)
                axis.errorbar(x + offset, mean, yerr=err, fmt="o", color=colour, capsize=3,
                              markerfacecolor="white" if variant == "naive" else colour, label=variant)
        labels = [f"$\\tilde V_s$ = {vs:g}\n$\\tilde B$ = {b:g}" for vs, b in points]
        for axis in (ax_t, ax_ratio):
            axis.set_xticks(x)
            axis.set_xticklabels(labels, fontsize=8)
        ax_t.set_ylabel(r"$\langle T\rangle/\tau_\Omega$ (frozen)")
        ax_t.set_title("(a) mean travel time, frozen controllers", fontsize=9)
        ax_t.legend(fontsize=7, loc="best")
        ax_ratio.axhline(1.0, color="black", linewidth=0.8)
        ax_ratio.set_ylabel(r"$\langle T\rangle_{smart}/\langle T\rangle_{naive}$")
        ax_ratio.set_title("(b) against naive in the same flows (95 % t)", fontsize=9)
        _finish(fig, path, title)
    return path


__all__ = ["evaluation_figure", "learning_figure", "sweep_figure"]
