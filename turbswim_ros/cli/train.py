"""``train``: run the in-process engine from a YAML run file and write a run folder.

    python -m turbswim_ros.cli.train --config config/graph2d.yaml [--set swimmers.num_swimmers=500]

The run folder (``<run.output>/<run.name>``) receives the MCAP log
``run.mcap`` (the same topics as the node graph's learner log),
``params.yaml``, ``arrivals.csv``, ``q_history.npz``, ``flow_diagnostics.csv``,
and, made from the MCAP log alone, ``summary.md``/``summary.json`` and the
figures (PNG). Progress (simulated time in τ_Ω, arrivals, current
⟨T⟩ of smart and naive swimmers) is printed while it runs.

Before the engine allocates anything, :func:`preflight` checks that
``run.output`` is writable with room and that the grid and the swimmers fit in
the available memory (exit 2, one line naming the parameter). A disk that
fills or a folder that turns read-only during the run ends it with one line,
the file and the OS error (exit 1).
"""

from __future__ import annotations

import argparse
import sys
from typing import Sequence

from ..core.engine import Engine
from ..core.params import ParameterError
from ..core.preflight import check_memory, check_output_folder
from ..core.run_file import flow_dimension, load_run_file, resolve_section
from ..core.progress import ProgressPrinter
from ..io import run_folder


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="train", description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--config", required=True, help="YAML run file, bare or a ROS parameter file "
                        "(sections run, flow, swimmers, states, learning, graph; num_shards)")
    parser.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                        help="override one parameter, e.g. swimmers.num_swimmers=500 or num_shards=2 "
                        "(repeatable)")
    parser.add_argument("--steps", type=int, default=None, help="run this many steps instead of run.duration")
    parser.add_argument("--progress-every", type=int, default=500, help="steps between progress lines")
    parser.add_argument("--no-figures", action="store_true", help="write the summary but no figures")
    args = parser.parse_args(argv)
    try:
        config = load_run_file(args.config, args.set).engine_config()
        preflight(config)
        engine = Engine(config, progress=ProgressPrinter(),
                        messages=lambda text: print(text, file=sys.stderr, flush=True))
    except (ParameterError, FileNotFoundError) as exc:
        print(f"train: {exc}", file=sys.stderr)
        return 2
    try:
        return record(engine, args)
    except OSError as exc:          # disk full, read-only folder: one line, the path and the OS error
        print(f"train: cannot write {exc.filename or engine.run_params.output}: "
              f"{exc.strerror or exc}", file=sys.stderr)
        return 1


def preflight(config: dict) -> None:
    """Before the engine allocates anything: a writable run.output with room, and memory for the
    grid and the swimmers (:mod:`turbswim_ros.core.preflight`)."""
    check_output_folder(resolve_section("run", config.get("run") or {})["output"])
    dim = flow_dimension(config)
    flow = resolve_section("flow", config.get("flow") or {}, dim)
    swimmers = resolve_section("swimmers", config.get("swimmers") or {}, dim)
    check_memory(dim, flow["n"], swimmers["num_swimmers"])


def record(engine: Engine, args: argparse.Namespace) -> int:
    """Run the engine with its MCAP log and write the run folder beside it."""
    folder = run_folder.make_run_folder(engine.run_params.output, engine.run_params.name)
    print(f"train: run folder {folder}", file=sys.stderr)
    log_path = run_folder.record_engine_run(
        folder, engine, steps=args.steps, progress_every=args.progress_every,
        on_interrupt=lambda: print("train: interrupted; writing what was computed", file=sys.stderr))
    print(f"train: MCAP log {log_path}; summary and figures in {folder}", file=sys.stderr)
    from ..report.run_report import write_report

    print(write_report(log_path, folder, figures=not args.no_figures))
    return 0


if __name__ == "__main__":
    sys.exit(main())
