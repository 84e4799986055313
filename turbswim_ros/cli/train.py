"""``train``: run the in-process engine from a YAML run file and write a run folder.

    python -m turbswim_ros.cli.train --config config/graph2d.yaml [--set swimmers.num_swimmers=500]

The run folder (``<run.output>/<run.name>``) receives the MCAP log
``run.mcap`` (the same topics as the node graph's learner log),
``params.yaml``, ``arrivals.csv``, ``q_history.npz``, ``flow_diagnostics.csv``,
and, made from the MCAP log alone, ``summary.md``/``summary.json`` and the
figures (PNG). Progress (simulated time in τ_Ω, arrivals, current
⟨T⟩ of smart and naive swimmers) is printed while it runs.
"""

from __future__ import annotations

import argparse
import sys
import time as wallclock
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..core.engine import Engine, load_config
from ..core.params import ParameterError
from ..core.shard import MASTER, NAIVE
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


def write_outputs(engine: Engine, folder: Path) -> None:
    """The plain-array outputs of a run, beside its MCAP log."""
    from ..io.engine_log import REFERENCE_NODE, resolved_parameters

    resolved = {section: values for section, values in resolved_parameters(engine).items()
                if section != REFERENCE_NODE}
    run_folder.write_params(folder, resolved)
    engine.arrivals.save(folder / "arrivals.csv")
    np.savez_compressed(folder / "q_history.npz", q=engine.learner.q,
                        **engine.learner.history.to_arrays())
    run_folder.write_table(folder / "flow_diagnostics.csv", engine.flow_diagnostics)


def write_report(log_path: Path, folder: Path, *, figures: bool = True) -> str:
    """Summary (Markdown, JSON) and figures made from the MCAP log alone; returns the Markdown."""
    from ..report.figures import make_figures
    from ..report.rundata import load_run
    from ..report.summary import summarize, summary_markdown, write_summary

    run = load_run(log_path)
    made = make_figures(run, folder) if figures else None
    summary = summarize(run, figures=made)
    write_summary(summary, folder)
    return summary_markdown(summary)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="train", description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--config", required=True, help="YAML run file (sections run, flow, swimmers, "
                        "states, learning)")
    parser.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                        help="override one parameter (repeatable)")
    parser.add_argument("--steps", type=int, default=None, help="run this many steps instead of run.duration")
    parser.add_argument("--progress-every", type=int, default=500, help="steps between progress lines")
    parser.add_argument("--no-figures", action="store_true", help="write the summary but no figures")
    args = parser.parse_args(argv)
    try:
        config = merged_config(args.config, args.set)
        engine = Engine(config, progress=ProgressPrinter(),
                        messages=lambda text: print(text, file=sys.stderr, flush=True))
    except (ParameterError, FileNotFoundError) as exc:
        print(f"train: {exc}", file=sys.stderr)
        return 2
    folder = run_folder.make_run_folder(engine.run_params.output, engine.run_params.name)
    print(f"train: run folder {folder}", file=sys.stderr)
    from ..io.engine_log import EngineRecorder

    log_path = folder / "run.mcap"
    with EngineRecorder(log_path, engine) as recorder:
        try:
            recorder.run(steps=args.steps, progress_every=args.progress_every)
        except KeyboardInterrupt:
            print("train: interrupted; writing what was computed", file=sys.stderr)
    write_outputs(engine, folder)
    print(f"train: MCAP log {log_path}; summary and figures in {folder}", file=sys.stderr)
    print(write_report(log_path, folder, figures=not args.no_figures))
    return 0


if __name__ == "__main__":
    sys.exit(main())
