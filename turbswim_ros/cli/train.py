"""``train``: run the in-process engine from a YAML run file and write a run folder.

    python -m turbswim_ros.cli.train --config config/quick2d.yaml [--set swimmers.num_swimmers=500]

The run folder (``<run.output>/<run.name>``) receives ``params.yaml``,
``arrivals.csv``, ``q_history.npz``, ``flow_diagnostics.csv`` and
``summary.json``/``summary.md``. Progress (simulated time in τ_Ω, arrivals,
current ⟨T⟩ of smart and naive swimmers) is printed while it runs.
"""

from __future__ import annotations

import argparse
import sys
import time as wallclock
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..core import engine as engine_module
from ..core.engine import Engine, load_config
from ..core.params import ParameterError
from ..core.shard import MASTER, NAIVE
from ..core.statistics import mean_with_confidence
from ..io import run_folder


def parse_overrides(items: Sequence[str]) -> dict[str, dict[str, Any]]:
    """``section.key=value`` strings (value parsed as YAML) to nested dicts."""
    import yaml

    out: dict[str, dict[str, Any]] = {}
    for item in items:
        key, sep, value = item.partition("=")
        section, dot, name = key.partition(".")
        if not sep or not dot:
            raise ParameterError(f"--set expects section.key=value, got {item!r}")
        out.setdefault(section, {})[name] = yaml.safe_load(value)
    return out


def merged_config(path: str | Path, overrides: Sequence[str] = ()) -> dict[str, Any]:
    """The run file with ``--set`` overrides applied."""
    config = load_config(path)
    for section, values in parse_overrides(overrides).items():
        config.setdefault(section, {}) or config.__setitem__(section, {})
        config[section].update(values)
    return config


def recent_mean(engine: Engine, population: int, window: float) -> tuple[float, int]:
    """Mean travel time of the arrivals of the last ``window`` time units."""
    log = engine.arrivals
    if not len(log):
        return float("nan"), 0
    mask = (log.population == population) & (log.arrival_time >= engine.flow.time - window)
    return (float(log.travel_time[mask].mean()) if mask.any() else float("nan")), int(mask.sum())


class ProgressPrinter:
    """One line per call: simulated time, arrivals and the recent ⟨T⟩ of both populations."""

    def __init__(self, stream=sys.stderr) -> None:
        self.stream, self.started = stream, wallclock.perf_counter()

    def __call__(self, engine: Engine) -> None:
        tau = engine.tau_omega
        elapsed = (engine.flow.time - engine.start_time) / tau
        total = engine.run_params.duration
        smart, n_smart = recent_mean(engine, MASTER, 10 * tau)
        naive, n_naive = recent_mean(engine, NAIVE, 10 * tau)
        rate = engine.step_index / max(wallclock.perf_counter() - self.started, 1e-9)
        print(f"t = {elapsed:7.1f}/{total:g} τ_Ω  step {engine.step_index:7d} ({rate:5.0f}/s)  "
              f"arrivals {len(engine.arrivals):6d}  ⟨T⟩/τ_Ω last 10 τ_Ω: smart {smart / tau:6.2f} "
              f"({n_smart}), naive {naive / tau:6.2f} ({n_naive})", file=self.stream, flush=True)


def summarise(engine: Engine, steady_fraction: float = 0.5) -> dict[str, Any]:
    """⟨T⟩ of smart and naive swimmers after the transient, with 95 % intervals."""
    tau = engine.tau_omega
    t_start = engine.start_time + steady_fraction * (engine.flow.time - engine.start_time)
    log = engine.arrivals
    out: dict[str, Any] = {"tau_omega": tau, "u_rms": engine.u_rms, "omega_rms": engine.omega_rms,
                           "steps": engine.step_index, "simulated_time": engine.flow.time - engine.start_time,
                           "steady_state_from": t_start, "arrivals_total": len(log)}
    for name, code in (("smart", MASTER), ("naive", NAIVE)):
        mask = (log.population == code) & (log.arrival_time >= t_start)
        T = log.travel_time[mask]
        if T.size >= 2:
            mean, low, high = mean_with_confidence(T)
        else:
            mean = low = high = float("nan")
        out[name] = {"arrivals": int(T.size), "mean_T": mean, "ci95": [low, high],
                     "mean_T_over_tau": mean / tau}
    out["ratio_smart_over_naive"] = out["smart"]["mean_T"] / out["naive"]["mean_T"]
    out["control_map"] = engine.learner.control_map().tolist()
    out["state_labels"] = list(engine.state_space.state_labels)
    out["action_labels"] = list(engine.state_space.action_labels)
    out["flow"] = engine.flow_diagnostics[-1] if engine.flow_diagnostics else engine.flow.diagnostics()
    return out


def summary_markdown(summary: dict[str, Any]) -> str:
    """A short human-readable summary."""
    s, n = summary["smart"], summary["naive"]
    lines = [
        "# Run summary", "",
        f"- simulated time: {summary['simulated_time'] / summary['tau_omega']:.1f} τ_Ω "
        f"({summary['steps']} steps), τ_Ω = {summary['tau_omega']:.4g}",
        f"- steady-state window from t = {summary['steady_state_from']:.4g}",
        "", "| population | arrivals | ⟨T⟩/τ_Ω | 95 % interval |", "|---|---|---|---|",
    ]
    tau = summary["tau_omega"]
    for name, row in (("smart", s), ("naive", n)):
        lo, hi = row["ci95"]
        lines.append(f"| {name} | {row['arrivals']} | {row['mean_T'] / tau:.3f} | "
                     f"[{lo / tau:.3f}, {hi / tau:.3f}] |")
    lines += ["", f"⟨T⟩ smart / ⟨T⟩ naive = {summary['ratio_smart_over_naive']:.3f}", "",
              "## Final control map", "", "| state | greedy action |", "|---|---|"]
    for label, action in zip(summary["state_labels"], summary["control_map"]):
        lines.append(f"| {label} | {summary['action_labels'][action]} |")
    return "\n".join(lines) + "\n"


def write_outputs(engine: Engine, config: dict[str, Any], folder: Path) -> dict[str, Any]:
    """Everything a run leaves in its folder."""
    from ..core import learner as learner_module, shard as shard_module
    from ..core.params import resolve
    from ..core.states import parameters as state_parameters

    sections = engine_module.validate_config(config)
    resolved = {
        "run": engine.run_params.as_dict(),
        "flow": dict(engine.flow.params),
        "swimmers": resolve(shard_module.PARAMETERS, sections["swimmers"]).as_dict(),
        "states": resolve(state_parameters(engine.flow.dim), sections["states"]).as_dict(),
        "learning": resolve(learner_module.PARAMETERS, sections["learning"]).as_dict(),
    }
    run_folder.write_params(folder, resolved)
    engine.arrivals.save(folder / "arrivals.csv")
    np.savez_compressed(folder / "q_history.npz", q=engine.learner.q,
                        **engine.learner.history.to_arrays())
    run_folder.write_table(folder / "flow_diagnostics.csv", engine.flow_diagnostics)
    summary = summarise(engine)
    run_folder.write_json(folder / "summary.json", summary)
    (folder / "summary.md").write_text(summary_markdown(summary), encoding="utf-8")
    return summary


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="train", description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--config", required=True, help="YAML run file (sections run, flow, swimmers, "
                        "states, learning)")
    parser.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                        help="override one parameter (repeatable)")
    parser.add_argument("--steps", type=int, default=None, help="run this many steps instead of run.duration")
    parser.add_argument("--progress-every", type=int, default=500, help="steps between progress lines")
    args = parser.parse_args(argv)
    try:
        config = merged_config(args.config, args.set)
        engine = Engine(config, progress=ProgressPrinter())
    except (ParameterError, FileNotFoundError) as exc:
        print(f"train: {exc}", file=sys.stderr)
        return 2
    folder = run_folder.make_run_folder(engine.run_params.output, engine.run_params.name)
    print(f"train: run folder {folder}", file=sys.stderr)
    try:
        engine.run(steps=args.steps, progress_every=args.progress_every)
    except KeyboardInterrupt:
        print("train: interrupted; writing what was computed", file=sys.stderr)
    summary = write_outputs(engine, config, folder)
    print(summary_markdown(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
