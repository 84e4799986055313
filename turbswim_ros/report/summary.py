"""The numbers of a run from its log: ⟨T⟩ smart and naive, their ratio, the control map, the flow.

⟨T⟩ of a strategy is the paper's ⟨T|t→∞,Δ⟩ over the steady window, from
``start + steady_from·(end − start)`` to the end of the log (``steady_from`` =
0.5 by default: the second half of the run), given by four estimators
(``estimators`` of each population, :data:`ESTIMATORS`; :mod:`turbswim_ros.core.survival`):

- ``window_mean``: the mean T of the window's arrivals, censored trips
  excluded (biased low for slow strategies), Student-t interval; it is also
  the legacy ``mean_T``/``ci95`` fields and ``ratio_smart_over_naive``;
- ``kaplan_meier``: the Kaplan–Meier mean of the trips *released* in the
  window, the trips in flight at the end as censored, completed by an
  exponential tail (Greenwood + tail interval);
- ``restricted_mean``: ∫_0^h Ŝ, the mean of min(T, h), h = half the window or
  the longest trip observed if shorter (``restricted_horizon_tau_omega``);
- ``rate_based``: Little's law N Δ / A − δ over the window (interval from the
  per-swimmer counts).

Those intervals treat trips (or swimmers) as independent. Where the window
holds at least :data:`MIN_BLOCKS` blocks (≥ 10 τ_Ω and ≥ 5 arrival
correlation times each), a block bootstrap over time blocks, drawn the same
for both populations, gives ``block_interval`` of each estimator and of each
ratio smart/naive (``ratios``); otherwise the ratio's interval is the delta
method from the two within-run intervals, labelled so. The ratio < 1 means the
learnt strategy beats the naive one. The control map is the greedy action of each
state in the last logged Q matrix; the flow statistics are time means (and
standard deviations) of the logged diagnostics. ``controller`` names who
steered the masters (``swimmers.controller``; for ``external`` the nodes the
shards last saw publishing ControlAction) and the iterations that fell back to
ô = T̂ for want of its answer (the shards' last ``ShardStatus``).

:func:`summarize` returns a JSON-ready dict (NaN written as ``null``);
:func:`summary_markdown` renders it; :func:`write_summary` writes both.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..core import survival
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


ESTIMATORS = {
    "window_mean": "window mean, censored trips excluded",
    "kaplan_meier": "Kaplan–Meier mean (in-flight trips censored) + exponential tail",
    "restricted_mean": "restricted mean ∫_0^h P^>(T) dT (h: half the window, at most the longest trip)",
    "rate_based": "rate-based, Little's law N·Δ/arrivals",
}
"""The estimators of ⟨T⟩ in a summary: key → what it is (the label the tables print)."""
MIN_BLOCKS = 5
BOOTSTRAP_REPLICATES = 1000
BOOTSTRAP_SEED = 20200316   # fixed: a summary is a function of its log


def _entry(estimate: survival.Estimate, tau: float) -> dict[str, Any]:
    """An estimate in units of τ_Ω, as the summary writes it."""
    e = estimate.scaled(tau)
    return {"value_over_tau": e.value, "interval_over_tau": [e.low, e.high], "interval_method": e.method,
            "count": e.count}


def _population_estimators(run: RunData, code: int, t_start: float, confidence: float) -> dict[str, Any]:
    """The four estimators of one population and what the block bootstrap needs (private keys ``_``)."""
    tau, end = run.tau_omega, run.end_time
    arrival, T = run.population(code)
    late = arrival >= t_start
    out: dict[str, Any] = {}
    if late.sum() >= 2:
        out["window_mean"] = survival.Estimate(*mean_with_confidence(T[late], confidence), int(late.sum()),
                                               "Student t over arrivals")
    mask = run.arrivals.population == code
    ids, arrived = run.arrivals.swimmer_id[mask], run.arrivals.arrival_time[mask]
    delay = survival.restart_delay(ids, run.arrivals.release_time[mask], arrived)
    trips = run.trips(code).started_in(t_start)
    censoring = {"trips": len(trips), "censored": int(np.sum(~trips.observed)),
                 "censored_fraction": trips.censored_fraction, "restart_delay": delay}
    try:
        km, fit = survival.km_mean(trips, confidence)
        out["kaplan_meier"] = km
        censoring["tail"] = {"tau_over_tau_omega": fit["tau"] / tau, "fit_start_over_tau": fit["fit_start"] / tau,
                             "survival_at_fit_start": fit["amplitude"], "n_tail": fit["n_tail"]}
    except ValueError as exc:
        censoring["kaplan_meier_skipped"] = str(exc)
    horizon = min(0.5 * (end - t_start), survival.kaplan_meier(trips).last_time) if len(trips) else 0.0
    if horizon > 0:
        out["restricted_mean"] = survival.restricted_mean(trips, horizon, confidence)
    if end > t_start:                          # a run stopped at its start has no window
        out["rate_based"] = survival.rate_based_mean(arrived, ids, run.num_swimmers, t_start, end, delay,
                                                     confidence)
    return {"estimates": out, "censoring": censoring, "horizon": horizon, "_trips": trips, "_delay": delay,
            "_arrivals": (arrival[late], T[late]), "_fit_start": fit["fit_start"] if "kaplan_meier" in out else None}


def _replicates(p: dict[str, Any], name: str, counts: np.ndarray, t0: float, t1: float,
                num_swimmers: int) -> np.ndarray | None:
    """Block-bootstrap replicates of estimator ``name`` of one population (None if it has no value)."""
    if name not in p["estimates"]:
        return None
    K = counts.shape[1]
    arrival, T = p["_arrivals"]
    if name == "window_mean":
        return survival.window_mean_replicates(counts, survival.block_index(arrival, t0, t1, K), T)
    if name == "rate_based":
        return survival.rate_replicates(counts, survival.block_index(arrival, t0, t1, K), num_swimmers,
                                        t1 - t0, p["_delay"])
    trips = p["_trips"]
    blocks = survival.block_index(trips.start, t0, t1, K)
    if name == "kaplan_meier":
        return survival.km_replicates(counts, blocks, trips, p["_fit_start"])
    return survival.km_replicates(counts, blocks, trips, p["horizon"], tail=False)


def estimator_summary(run: RunData, t_start: float, confidence: float = 0.95,
                      n_bootstrap: int = BOOTSTRAP_REPLICATES) -> dict[str, Any]:
    """Every estimator of ⟨T⟩ for smart and naive swimmers, their ratios and the block bootstrap."""
    if run.num_swimmers is None:
        return {"skipped": "the log's parameters do not give swimmers.num_swimmers"}
    tau, end = run.tau_omega, run.end_time
    pops = {"smart": _population_estimators(run, MASTER, t_start, confidence),
            "naive": _population_estimators(run, NAIVE, t_start, confidence)}
    length = survival.block_length([p["_arrivals"][0] for p in pops.values()], t_start, end, tau)
    n_blocks = int((end - t_start) // length) if length > 0 else 0
    boot: dict[str, Any] = {"blocks": n_blocks, "block_length_tau_omega": length / tau,
                            "replicates": n_bootstrap, "seed": BOOTSTRAP_SEED}
    counts = None
    if n_blocks >= MIN_BLOCKS:
        counts = survival.block_counts(n_blocks, n_bootstrap, np.random.default_rng(BOOTSTRAP_SEED))
    else:
        boot["skipped"] = f"the window holds {n_blocks} blocks of {length / tau:.3g} τ_Ω (< {MIN_BLOCKS})"
    out: dict[str, Any] = {"labels": dict(ESTIMATORS), "block_bootstrap": boot, "ratios": {},
                           "restricted_horizon_tau_omega": {k: p["horizon"] / tau for k, p in pops.items()}}
    for name, p in pops.items():
        out[name] = {"censoring": p["censoring"]}
    for key in ESTIMATORS:
        reps = {}
        for name, p in pops.items():
            estimate = p["estimates"].get(key)
            if estimate is None:
                out[name][key] = None
                continue
            entry = _entry(estimate, tau)
            if counts is not None:
                reps[name] = _replicates(p, key, counts, t_start, end, run.num_swimmers)
                b = survival.percentile_interval(reps[name], estimate.value, confidence, n_blocks).scaled(tau)
                entry["block_interval_over_tau"] = [b.low, b.high]
            out[name][key] = entry
        out["ratios"][key] = _ratio(pops["smart"]["estimates"].get(key), pops["naive"]["estimates"].get(key),
                                    reps, confidence, n_blocks)
    return out


def ratio_interval(smart: np.ndarray, naive: np.ndarray, value: float, confidence: float,
                   n_blocks: int) -> dict[str, Any]:
    """The block-bootstrap interval of smart/naive from paired replicates: a replicate counts only
    where both estimates are finite (an empty or tail-less draw gives ∞ or NaN; smart/∞ = 0 would
    otherwise drag the interval down to 0), and more than 10 % undefined gives no interval."""
    both = np.isfinite(smart) & np.isfinite(naive)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratios = np.where(both, smart / np.where(both, naive, 1.0), np.nan)
    r = survival.percentile_interval(ratios, value, confidence, n_blocks)
    return {"interval": [r.low, r.high], "interval_method": r.method}


def _ratio(smart: survival.Estimate | None, naive: survival.Estimate | None, reps: dict[str, np.ndarray],
           confidence: float, n_blocks: int) -> dict[str, Any] | None:
    """smart/naive with the block-bootstrap interval, or the delta method on independent log estimates."""
    if smart is None or naive is None or not naive.value > 0:
        return None
    value = smart.value / naive.value
    if len(reps) == 2:
        return {"value": value, **ratio_interval(reps["smart"], reps["naive"], value, confidence, n_blocks)}
    z = survival.normal_quantile(confidence)
    rel = [(e.high - e.low) / (2 * z * e.value) if e.value > 0 else math.nan for e in (smart, naive)]
    half = z * math.hypot(*rel)
    return {"value": value, "interval": [value * math.exp(-half), value * math.exp(half)],
            "interval_method": "delta method, populations independent (within-run intervals)"}


def _float(value: Any) -> float:
    return math.nan if value is None else float(value)


def estimator_columns(summary: Mapping[str, Any]) -> dict[str, Any]:
    """The Kaplan–Meier and rate-based numbers of a summary's ``estimators`` as flat columns
    (``smart_km_T``, ``ratio_km_low``, ...; what a sweep's table copies), empty if it has none."""
    est = summary.get("estimators") or {}
    if "ratios" not in est:
        return {}
    out: dict[str, Any] = {}
    for name in ("smart", "naive"):
        km = est[name].get("kaplan_meier") or {}
        low, high = km.get("interval_over_tau") or (None, None)
        out.update({f"{name}_km_T": _float(km.get("value_over_tau")), f"{name}_km_ci_low": _float(low),
                    f"{name}_km_ci_high": _float(high),
                    f"{name}_rate_T": _float((est[name].get("rate_based") or {}).get("value_over_tau"))})
    ratio = est["ratios"].get("kaplan_meier") or {}
    low, high = ratio.get("interval") or (None, None)
    out.update(ratio_km=_float(ratio.get("value")), ratio_km_low=_float(low), ratio_km_high=_float(high),
               ratio_km_interval=str(ratio.get("interval_method", "")),
               ratio_rate=_float((est["ratios"].get("rate_based") or {}).get("value")))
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


def controller_summary(run: RunData) -> dict[str, Any]:
    """Who steered the masters: ``name`` (``swimmers.controller``), ``nodes`` (for ``external``:
    the nodes the shards last saw publishing ControlAction), ``naive_fallbacks`` (iterations summed
    over shards whose masters swam ô = T̂ for want of the controller's answer) from each shard's
    last ShardStatus (``shards_reporting`` of them; logs older than these fields count 0)."""
    statuses = run.shard_status
    return {"name": run.parameters.get("swimmers", {}).get("controller", "adversarial_q"),
            "nodes": sorted({str(n) for st in statuses.values() for n in getattr(st, "controller_nodes", [])}),
            "naive_fallbacks": int(sum(int(getattr(st, "control_fallbacks", 0)) for st in statuses.values())),
            "shards_reporting": len(statuses)}


def summarize(run: RunData, *, steady_from: float = 0.5, figures: Any = None) -> dict[str, Any]:
    """The run's summary as a JSON-ready dict (see the module docstring)."""
    tau = run.tau_omega
    t_start = run.steady_state_start(steady_from)
    smart = population_summary(run, MASTER, t_start)
    naive = population_summary(run, NAIVE, t_start)
    ratio = smart["mean_T"] / naive["mean_T"] if naive["mean_T"] and naive["mean_T"] > 0 else math.nan
    smart["mean_T_estimator"] = naive["mean_T_estimator"] = ESTIMATORS["window_mean"]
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
        "estimators": estimator_summary(run, t_start),
        "control_map": control_map_summary(run),
        "flow": flow_summary(run),
        "counts": {"arrivals": len(run.arrivals), "state_changes": run.state_changes,
                   "q_matrices": int(run.q_times.size), "q_updates": run.q_updates,
                   "flow_diagnostics": int(run.diagnostics["time"].size) if run.diagnostics else 0,
                   "vorticity_snapshots": len(run.vorticity),
                   "swimmer_state_records": len(run.swimmer_states)},
        "topics": dict(run.topic_counts),
        # messages the graph refused: {"total": n, "<node> <topic> <reason>": n} (logged when n > 0)
        "rejected_messages": run.parameters.get("rejected_messages", {"total": 0}),
        "controller": controller_summary(run),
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
        _controller_line(summary.get("controller") or {}),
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
              "(window mean; below 1: the learnt strategy is faster)", ""]
    lines += estimator_markdown(summary.get("estimators") or {})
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


def _controller_line(controller: Mapping[str, Any]) -> str:
    """``- controller: external (/naive_controller); 3 iteration(s) fell back to ô = T̂``."""
    nodes = f" ({', '.join(controller['nodes'])})" if controller.get("nodes") else ""
    fallbacks = controller.get("naive_fallbacks", 0)
    return (f"- controller: {controller.get('name', '?')}{nodes}"
            + (f"; {fallbacks} iteration(s) fell back to ô = T̂ (no answer in time)" if fallbacks else ""))


def _interval(values: Any) -> str:
    return "–" if not values else f"[{_number(values[0])}, {_number(values[1])}]"


def estimator_markdown(estimators: Mapping[str, Any]) -> list[str]:
    """The table of the four estimators of ⟨T⟩/τ_Ω with both intervals, and the ratios."""
    if not estimators or "skipped" in estimators:
        return [f"Censoring-aware estimators not computed: {estimators.get('skipped', 'no data')}.", ""]
    boot = estimators["block_bootstrap"]
    lines = ["## ⟨T⟩ by estimator (censoring)", "",
             f"Trips in flight at the end are censored (smart {estimators['smart']['censoring']['censored']} "
             f"of {estimators['smart']['censoring']['trips']} trips released in the window, naive "
             f"{estimators['naive']['censoring']['censored']} of {estimators['naive']['censoring']['trips']}); "
             "restricted mean to h = " + " / ".join(f"{_number(h, 1)}" for h in
                                                 estimators["restricted_horizon_tau_omega"].values())
             + " τ_Ω (smart / naive). "
             + (f"Block bootstrap: {boot['blocks']} blocks of {_number(boot['block_length_tau_omega'], 1)} τ_Ω, "
                f"{boot['replicates']} replicates." if "skipped" not in boot
                else f"No block bootstrap: {boot['skipped']}."), "",
             "| estimator | smart ⟨T⟩/τ_Ω | within-run 95 % | block 95 % | naive ⟨T⟩/τ_Ω | within-run 95 % "
             "| block 95 % | smart / naive | 95 % (how) |", "|---|---|---|---|---|---|---|---|---|"]
    for key, label in estimators["labels"].items():
        cells = []
        for name in ("smart", "naive"):
            e = estimators[name].get(key) or {}
            cells += [_number(e.get("value_over_tau")), _interval(e.get("interval_over_tau")),
                      _interval(e.get("block_interval_over_tau"))]
        r = estimators["ratios"].get(key) or {}
        lines.append(f"| {label} | " + " | ".join(cells) + f" | {_number(r.get('value'))} | "
                     f"{_interval(r.get('interval'))} ({r.get('interval_method', '–')}) |")
    return lines + [""]


def write_summary(summary: Mapping[str, Any], out: str | Path) -> tuple[Path, Path]:
    """Write ``summary.json`` and ``summary.md`` into ``out``; return both paths."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    json_path, md_path = out / "summary.json", out / "summary.md"
    json_path.write_text(json.dumps(summary, indent=2, allow_nan=False, ensure_ascii=False) + "\n",
                         encoding="utf-8")
    md_path.write_text(summary_markdown(summary), encoding="utf-8")
    return json_path, md_path


__all__ = ["ESTIMATORS", "FLOW_KEYS", "control_map_summary", "estimator_columns", "estimator_markdown",
           "estimator_summary", "flow_summary", "population_summary", "ratio_interval", "summarize",
           "summary_markdown", "write_summary"]
