"""The numbers of a run from its log: ⟨T⟩ smart and naive, their ratio, the control map, the flow.

⟨T⟩ of a strategy is the paper's ⟨T|t→∞,Δ⟩: the mean travel time of the
arrivals in the steady window, from ``start + steady_from·(end − start)`` to the
end of the log (``steady_from`` = 0.5 by default: the second half of the run),
with a Student-t 95 % confidence interval
(:func:`~turbswim_ros.core.statistics.mean_with_confidence`) and the number of
arrivals it rests on. The ratio ⟨T⟩_smart/⟨T⟩_naive < 1 means the learnt
strategy beats the naive one. The control map is the greedy action of each
state in the last logged Q matrix; the flow statistics are time means (and
standard deviations) of the logged diagnostics.

:func:`summarize` returns a JSON-ready dict (NaN written as ``null``);
:func:`summary_markdown` renders it; :func:`write_summary` writes both.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..core.statistics import (MASTER, NAIVE, fit_exponential_tail, last_control_map_change,
                               mean_with_confidence)
from ..io.records import plain
from .rundata import RunData

FLOW_KEYS = ("u_rms", "omega_rms", "tau_omega", "reynolds_lambda", "taylor_microscale", "kmax_eta",
             "energy", "enstrophy", "injection_rate", "dt")


def finite_json(value: Any) -> Any:
    """NaN/inf as ``None`` (strict JSON), recursively."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: finite_json(v) for k, v in value.items()}
    if isinstance(value, list):
        return [finite_json(v) for v in value]
    return value


def population_summary(run: RunData, code: int, t_start: float, confidence: float = 0.95) -> dict[str, Any]:
    """⟨T⟩ of one population over the arrivals at or after ``t_start``, with its interval and tail."""
    tau = run.tau_omega
    arrival, T = run.population(code)
    late = T[arrival >= t_start]
    if late.size >= 2:
        mean, low, high = mean_with_confidence(late, confidence)
    else:
        mean = float(np.mean(late)) if late.size else math.nan
        low = high = math.nan
    out: dict[str, Any] = {
        "arrivals": int(late.size), "arrivals_total": int(T.size),
        "mean_T": mean, "ci95": [low, high],
        "mean_T_over_tau": mean / tau, "ci95_over_tau": [low / tau, high / tau],
    }
    try:
        fit = fit_exponential_tail(late)
        out["tail"] = {"tau": fit["tau"], "tau_over_tau_omega": fit["tau"] / tau,
                       "rate_interval": [fit["rate_low"], fit["rate_high"]],
                       "fit_start": fit["fit_start"], "n_tail": fit["n_tail"]}
    except ValueError:
        out["tail"] = None
    return out


def flow_summary(run: RunData) -> dict[str, Any]:
    """Time mean, standard deviation and last value of each logged flow diagnostic."""
    d = run.diagnostics
    if not d or not d["time"].size:
        return {"samples": 0}
    out: dict[str, Any] = {"samples": int(d["time"].size), "mean": {}, "std": {}, "last": {}}
    for key in FLOW_KEYS:
        values = d[key]
        out["mean"][key] = float(np.mean(values))
        out["std"][key] = float(np.std(values))
        out["last"][key] = float(values[-1])
    return out


def control_map_summary(run: RunData) -> dict[str, Any] | None:
    """The greedy action per state of the last logged Q matrix, with labels and Q values."""
    times, maps = run.control_maps()
    if not times.size:
        return None
    q = run.q_values[-1]
    actions = maps[-1]
    labels = run.action_labels or [str(a) for a in range(q.shape[1])]
    states = run.state_labels or [str(s) for s in range(q.shape[0])]
    tau = run.tau_omega
    settled = last_control_map_change(times, maps) if times.size > 1 else float(times[0])
    return {
        "version": int(run.q_versions[-1]), "step": int(run.q_steps[-1]), "time": float(times[-1]),
        "actions": actions.tolist(), "state_labels": states, "action_labels": labels,
        "table": [{"state": states[s], "action": labels[a], "q": q[s].tolist()}
                  for s, a in enumerate(actions.tolist())],
        "unchanged_since_time": float(settled),
        "unchanged_since_tau_omega": (float(settled) - run.start_time) / tau,
    }


def summarize(run: RunData, *, steady_from: float = 0.5, figures: Any = None) -> dict[str, Any]:
    """The run's summary as a JSON-ready dict (see the module docstring)."""
    tau = run.tau_omega
    t_start = run.steady_state_start(steady_from)
    smart = population_summary(run, MASTER, t_start)
    naive = population_summary(run, NAIVE, t_start)
    ratio = smart["mean_T"] / naive["mean_T"] if naive["mean_T"] and naive["mean_T"] > 0 else math.nan
    summary: dict[str, Any] = {
        "file": str(run.path),
        "complete": bool(run.complete),
        "recovery": run.recovery_message,
        "messages_recovered": int(run.recovery.messages_recovered),
        "last_good_time": (run.recovery.last_good_log_time_ns / 1e9
                           if run.recovery.last_good_log_time_ns is not None else None),
        "dimension": run.dimension,
        "tau_omega": tau, "tau_omega_source": run.tau_omega_source,
        "start_time": run.start_time, "end_time": run.end_time,
        "simulated_time_tau_omega": (run.end_time - run.start_time) / tau,
        "steady_state_fraction": float(steady_from),
        "steady_state_from": t_start,
        "steady_state_from_tau_omega": (t_start - run.start_time) / tau,
        "smart": smart, "naive": naive,
        "ratio_smart_over_naive": ratio,
        "control_map": control_map_summary(run),
        "flow": flow_summary(run),
        "counts": {"arrivals": len(run.arrivals), "state_changes": run.state_changes,
                   "q_matrices": int(run.q_times.size), "q_updates": run.q_updates,
                   "flow_diagnostics": int(run.diagnostics["time"].size) if run.diagnostics else 0,
                   "vorticity_snapshots": len(run.vorticity),
                   "swimmer_state_records": len(run.swimmer_states)},
        "topics": dict(run.topic_counts),
    }
    if figures is not None:
        summary["figures"] = {name: Path(p).name for name, p in figures.made.items()}
        summary["figures_skipped"] = dict(figures.skipped)
        summary["figure_notes"] = plain({k: v for k, v in figures.notes.items() if k != "arrival_time_distribution"})
    return finite_json(plain(summary))


def _cell(text: Any) -> str:
    """Text safe inside a Markdown table cell (state labels hold ``|ω|``)."""
    return str(text).replace("|", "\\|")


def _number(value: Any, digits: int = 3) -> str:
    return "–" if value is None else f"{value:.{digits}f}"


def summary_markdown(summary: Mapping[str, Any]) -> str:
    """The summary as Markdown: health of the file, ⟨T⟩ table, ratio, control map, flow, figures."""
    lines = [f"# Run report: {Path(summary['file']).name}", ""]
    if not summary["complete"]:
        lines += [f"> **Damaged log — report made from the readable part.** {summary['recovery']}", ""]
    else:
        lines += [f"File: {summary['recovery']}", ""]
    lines += [
        f"- dimension: {summary['dimension']}D; τ_Ω = {_number(summary['tau_omega'], 5)} "
        f"({summary['tau_omega_source']})",
        f"- logged time: {_number(summary['simulated_time_tau_omega'], 1)} τ_Ω "
        f"(t = {_number(summary['start_time'], 4)} … {_number(summary['end_time'], 4)})",
        f"- steady window: arrivals from t = {_number(summary['steady_state_from'], 4)} "
        f"({_number(summary['steady_state_from_tau_omega'], 1)} τ_Ω, fraction "
        f"{summary['steady_state_fraction']:g} of the run)",
        "", "## Mean arrival time ⟨T⟩ (steady window)", "",
        "| swimmers | arrivals (window / all) | ⟨T⟩/τ_Ω | 95 % interval | exponential tail τ/τ_Ω |",
        "|---|---|---|---|---|",
    ]
    for name in ("smart", "naive"):
        row = summary[name]
        low, high = row["ci95_over_tau"]
        tail = row["tail"]["tau_over_tau_omega"] if row.get("tail") else None
        lines.append(f"| {name} | {row['arrivals']} / {row['arrivals_total']} | "
                     f"{_number(row['mean_T_over_tau'])} | [{_number(low)}, {_number(high)}] | "
                     f"{_number(tail)} |")
    lines += ["", f"**⟨T⟩ smart / ⟨T⟩ naive = {_number(summary['ratio_smart_over_naive'])}** "
              "(below 1: the learnt strategy is faster)", ""]
    cmap = summary["control_map"]
    if cmap:
        lines += ["## Final control map", "",
                  f"Greedy action of each state in the last Q matrix (version {cmap['version']}, "
                  f"step {cmap['step']}); unchanged since "
                  f"{_number(cmap['unchanged_since_tau_omega'], 1)} τ_Ω.", "",
                  "| state | action | " + " | ".join(f"Q(·, {_cell(a)})" for a in cmap["action_labels"])
                  + " |",
                  "|---|---|" + "---|" * len(cmap["action_labels"])]
        for row in cmap["table"]:
            lines.append(f"| {_cell(row['state'])} | **{_cell(row['action'])}** | "
                         + " | ".join(f"{v:.4g}" for v in row["q"]) + " |")
        lines.append("")
    flow = summary["flow"]
    if flow.get("samples"):
        lines += ["## Flow statistics", "", f"Time means over {flow['samples']} logged diagnostics.", "",
                  "| quantity | mean | std | last |", "|---|---|---|---|"]
        for key in FLOW_KEYS:
            lines.append(f"| {key} | {flow['mean'][key]:.5g} | {flow['std'][key]:.3g} | "
                         f"{flow['last'][key]:.5g} |")
        lines.append("")
    counts = summary["counts"]
    lines += ["## Contents", "", ", ".join(f"{k.replace('_', ' ')}: {v}" for k, v in counts.items()), ""]
    if "figures" in summary:
        lines += ["## Figures", ""]
        lines += [f"- ![{name}]({file}) `{file}`" for name, file in summary["figures"].items()]
        lines += [f"- {name}: not drawn ({why})" for name, why in summary.get("figures_skipped", {}).items()]
        lines.append("")
    return "\n".join(lines)


def write_summary(summary: Mapping[str, Any], out: str | Path) -> tuple[Path, Path]:
    """Write ``summary.json`` and ``summary.md`` into ``out``; return both paths."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    json_path, md_path = out / "summary.json", out / "summary.md"
    json_path.write_text(json.dumps(summary, indent=2, allow_nan=False, ensure_ascii=False) + "\n",
                         encoding="utf-8")
    md_path.write_text(summary_markdown(summary), encoding="utf-8")
    return json_path, md_path


__all__ = ["FLOW_KEYS", "control_map_summary", "flow_summary", "population_summary", "summarize",
           "summary_markdown", "write_summary"]
