"""``report``: turn a run's MCAP log into a folder of PNG figures and a summary (Markdown and JSON).

    python -m turbswim_ros.cli.report RUN.mcap --out DIR [--delta 10] [--steady-from 0.5]

Reads only the file (no rclpy, no run folder). ``--delta`` is the window Δ of
⟨T|t,Δ⟩ in units of τ_Ω (paper: 10); ``--steady-from`` the fraction of the
logged time after which arrivals count for ⟨T⟩. A damaged log (truncated,
corrupted chunk) is reported from its readable part, with a message saying what
was recovered. Exit status: 0 report made; 1 the log holds nothing to draw
(the summary is still written); 2 refused (not an MCAP file, not a turbswim_ros
log, unreadable) or bad arguments.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Sequence

from ..report.rundata import RefusedFile, load_run


def _positive(text: str) -> float:
    value = float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be positive, got {text}")
    return value


def _fraction(text: str) -> float:
    value = float(text)
    if not 0.0 <= value < 1.0:
        raise argparse.ArgumentTypeError(f"must lie in [0, 1), got {text}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="report", description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter,
                                     epilog=__doc__.split("\n\n", 2)[2])
    parser.add_argument("mcap", help="the run's MCAP log (run.mcap of a run folder, or a learner's log)")
    parser.add_argument("--out", default=None,
                        help="folder for the figures and summary (default: report/ beside the file)")
    parser.add_argument("--delta", type=_positive, default=10.0, metavar="TAU",
                        help="window Δ of ⟨T|t,Δ⟩ in units of τ_Ω (default 10, as in the paper)")
    parser.add_argument("--steady-from", type=_fraction, default=0.5, metavar="FRACTION",
                        help="arrivals after this fraction of the logged time give ⟨T⟩ (default 0.5)")
    parser.add_argument("--quiet", action="store_true", help="print only warnings and errors")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from ..report.figures import make_figures
    from ..report.summary import summarize, write_summary

    path = Path(args.mcap)
    out = Path(args.out) if args.out else path.resolve().parent / "report"
    try:
        run = load_run(path)
    except RefusedFile as exc:
        print(f"report: refused: {exc}", file=sys.stderr)
        return 2
    if not run.complete:
        print(f"report: damaged log, reporting on the readable part: {run.recovery_message}",
              file=sys.stderr)
    figures = make_figures(run, out, delta_tau=args.delta, steady_from=args.steady_from)
    summary = summarize(run, steady_from=args.steady_from, figures=figures)
    json_path, md_path = write_summary(summary, out)
    for name, reason in figures.skipped.items():
        print(f"report: {name} not drawn: {reason}", file=sys.stderr)
    if not args.quiet:
        for name, figure in figures.made.items():
            print(f"report: {figure}")
        print(f"report: {md_path}\nreport: {json_path}")
    if not figures.made:
        print(f"report: {path}: nothing to draw ({run.recovery_message})", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
