"""``sweep``: run a grid of training runs (Ṽ_s × B̃ × seeds) and aggregate them into the paper's figure.

    python -m turbswim_ros.cli.sweep run config/sweep_quick.yaml [--processes 2] [--no-aggregate]
    python -m turbswim_ros.cli.sweep run FILE --scheduler tcp://10.0.0.1:8786      # an existing Dask cluster
    python -m turbswim_ros.cli.sweep run FILE --cluster slurm --queue short --walltime 02:00:00 --cores 16
    python -m turbswim_ros.cli.sweep aggregate config/sweep_quick.yaml | runs/sweeps/quick [--out DIR]
    python -m turbswim_ros.cli.sweep aggregate runs/sweeps/paper /other/host/runs/sweeps/paper old/points.csv --out DIR
    python -m turbswim_ros.cli.sweep list config/sweep_quick.yaml
    python -m turbswim_ros.cli.sweep summarize config/sweep_quick.yaml     # summaries again from the logs
    python -m turbswim_ros.cli.sweep evaluate config/sweep_quick.yaml --seeds 101 102 103 [--duration 150]
    python -m turbswim_ros.cli.sweep compare runs/sweeps/quick /other/machine/runs/sweeps/quick [--out DIR]

``run`` submits every point not yet completed as a Dask task: by default to
an embedded LocalCluster of one-thread worker processes on this machine,
with ``--scheduler`` to a running Dask scheduler, with ``--cluster slurm`` to
Slurm jobs through dask-jobqueue (an optional extra). It is resumable (Ctrl-C
or SIGTERM stops the running points, which are redone next time; completed
ones are kept), shows points done, running, failed and the estimated time
left, prints the Dask dashboard's address, and aggregates at the end.
``aggregate`` writes ``table.md``, ``table.csv``, ``points.csv``,
``aggregate.json`` and ``figure*.png`` into the sweep folder (or ``--out``); given
several sweep folders, sweep files or ``points.csv`` files it combines their points
(:mod:`turbswim_ros.sweep.sources`: a point found twice counts once if its numbers
agree, else the sources are refused) into ``--out``.
``list`` prints the points and whether each is done; ``summarize`` makes every
completed point's summary again from its log with the current estimators (after
a fix of the report code; nothing is rerun) and aggregates. ``evaluate`` runs each
trained point's policy frozen on fresh seeds (:mod:`turbswim_ros.sweep.evaluation`;
resumable) and writes ``evaluation_table.md``. ``compare`` checks two
sweep folders point by point and per (Ṽ_s, B̃) with their intervals
(:mod:`turbswim_ros.sweep.compare`) and exits 1 when something differs. (``point FOLDER...`` is the
process a sweep task starts: one point, or several on one DNS.)

Exit status: 0 done, 1 a point failed (``compare``: something differs), 2 invalid sweep file or
cluster options, 130 interrupted.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Sequence

from ..core.params import ParameterError


def _inset(text: str | None) -> tuple[float, float] | None:
    if text is None:
        return None
    vs, _, b = text.partition(",")
    try:
        return float(vs), float(b)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--inset expects VS,B (e.g. 1.0,0.5), got {text!r}") from None


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="sweep", description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    commands = parser.add_subparsers(dest="command", required=True)
    run = commands.add_parser("run", help="run the points of a sweep file (resumable)")
    run.add_argument("file", help="sweep YAML file")
    run.add_argument("--processes", type=int, default=None,
                     help="local cluster: worker processes, i.e. points at once (default: sweep.processes, "
                          "0 there: one per core)")
    run.add_argument("--cluster", default=None, help="local (default), scheduler or slurm")
    run.add_argument("--scheduler", default=None, metavar="ADDRESS",
                     help="run on an existing Dask scheduler, e.g. tcp://10.0.0.1:8786")
    run.add_argument("--queue", default=None, help="slurm: partition of the worker jobs")
    run.add_argument("--walltime", default=None, help="slurm: wall time of each job (default 01:00:00)")
    run.add_argument("--cores", type=int, default=None, help="slurm: cores (one-thread workers) per job")
    run.add_argument("--memory", default=None, help="slurm: memory per job (default 4GB)")
    run.add_argument("--jobs", type=int, default=None, help="slurm: jobs to submit (default 1)")
    run.add_argument("--retries", type=int, default=None,
                     help="reruns of a point whose process failed (default 1)")
    run.add_argument("--no-aggregate", action="store_true", help="do not aggregate when all points are done")
    run.add_argument("--report-every", type=float, default=10.0, help="seconds between progress lines")
    agg = commands.add_parser("aggregate", help="tables and figure from a sweep file or sweep folder "
                              "(or several, and points.csv files, combined)")
    agg.add_argument("target", nargs="+", help="sweep YAML file, sweep folder or points.csv; several are "
                     "combined (seeds run in other folders or on other hosts; --out required)")
    agg.add_argument("--out", default=None, help="output folder (default: the sweep folder)")
    agg.add_argument("--inset", type=_inset, default=None, metavar="VS,B",
                     help="point whose P^>(T) is the inset (default: from the sweep file)")
    agg.add_argument("--no-figures", action="store_true")
    ev = commands.add_parser("evaluate", help="each trained point's policy, frozen, on fresh seeds (resumable)")
    ev.add_argument("file", help="sweep YAML file")
    ev.add_argument("--seeds", type=int, nargs="+", required=True, help="evaluation run seeds (distinct)")
    ev.add_argument("--duration", type=float, default=None,
                    help="τ_Ω per evaluation run (default: the sweep's measurement_tau)")
    ev.add_argument("--processes", type=int, default=None, help="local cluster: worker processes")
    ev.add_argument("--scheduler", default=None, metavar="ADDRESS", help="an existing Dask scheduler")
    cmp = commands.add_parser("compare", help="do two sweeps agree, point by point and per (Ṽ_s, B̃)?")
    cmp.add_argument("a", help="sweep folder, sweep file or points.csv A")
    cmp.add_argument("b", help="sweep folder, sweep file or points.csv B")
    cmp.add_argument("--out", default=None, help="write compare.md and compare.json here")
    summ = commands.add_parser("summarize", help="every completed point's summary again from its log "
                                                 "(current estimators), then the aggregate")
    summ.add_argument("file", help="sweep YAML file")
    lst = commands.add_parser("list", help="the points of a sweep file and whether each is done")
    lst.add_argument("file")
    point = commands.add_parser("point", help="internal: run prepared point folders, several on one DNS "
                                "(started by run)")
    point.add_argument("folder", nargs="+")
    args = parser.parse_args(argv)

    if args.command == "point":
        try:   # a SIGINT may come while the engine is still being imported
            from ..sweep.point import run_points

            return run_points(args.folder)
        except KeyboardInterrupt:
            print(f"point {' '.join(args.folder)}: interrupted before it started; no completed marker written",
                  file=sys.stderr)
            return 130
    from ..sweep.grid import read_sweep_file

    try:
        if args.command == "compare":
            return _compare(args)
        if args.command == "aggregate":
            from ..sweep.aggregate import aggregate

            targets = args.target[0] if len(args.target) == 1 else args.target
            result = aggregate(targets, args.out, figures=not args.no_figures, inset=args.inset)
            print(Path(result.files["table_md"]).read_text(encoding="utf-8"))
            if result.duplicates:
                print(f"sweep: {len(result.duplicates)} point(s) found in several sources with the same "
                      f"numbers, counted once: {', '.join(result.duplicates)}", file=sys.stderr)
            for name, path in result.files.items():
                print(f"{name}: {path}")
            return 0
        sweep = read_sweep_file(args.file)
        if args.command == "evaluate":
            return _evaluate(args, sweep)
        if args.command == "summarize":
            return _summarize(sweep, args.file)
        if args.command == "run":
            from ..sweep.cluster import ClusterSpec

            spec = ClusterSpec.resolve({key: getattr(args, key) for key in (
                "cluster", "processes", "scheduler", "queue", "walltime", "cores", "memory", "jobs", "retries")})
    except (ParameterError, FileNotFoundError, ValueError) as exc:
        print(f"sweep: {exc}", file=sys.stderr)
        return 2
    from ..sweep.runner import SweepRunner, is_complete

    if args.command == "list":
        for p in sweep.points:
            done = is_complete(sweep.point_folder(p), sweep.point_meta(p)["config_hash"])
            print(f"{'done   ' if done else 'pending'} {p.name}")
        return 0
    runner = SweepRunner(sweep, cluster=spec, report_every_s=args.report_every,
                         source_text=Path(args.file).read_text(encoding="utf-8"))
    try:
        result = runner.run()
    except RuntimeError as exc:
        print(f"sweep: {exc}", file=sys.stderr)
        return 2
    if result.status == 0 and not args.no_aggregate:
        from ..sweep.aggregate import aggregate

        made = aggregate(args.file)
        print(f"sweep: aggregated into {made.files['table_md']}", file=sys.stderr)
    return result.status


def _evaluate(args: argparse.Namespace, sweep) -> int:
    """``evaluate``: the frozen-policy phase over every trained point, then the aggregate's table."""
    from ..sweep.aggregate import aggregate
    from ..sweep.cluster import ClusterSpec
    from ..sweep.evaluation import evaluate_sweep

    spec = ClusterSpec.resolve({"processes": args.processes, "scheduler": args.scheduler})
    try:
        evaluate_sweep(sweep, args.seeds, duration=args.duration, cluster=spec,
                       say=lambda text: print(text, file=sys.stderr, flush=True))
    except RuntimeError as exc:
        print(f"sweep: {exc}", file=sys.stderr)
        return 1
    made = aggregate(args.file)
    if "evaluation_md" in made.files:
        print(Path(made.files["evaluation_md"]).read_text(encoding="utf-8"))
    return 0


def _summarize(sweep, file: str) -> int:
    """``summarize``: re-make the completed points' summaries from their logs, then aggregate."""
    from ..sweep.aggregate import aggregate
    from ..sweep.point import resummarize_point
    from ..sweep.runner import is_complete

    done = [p for p in sweep.points if is_complete(sweep.point_folder(p), sweep.point_meta(p)["config_hash"])]
    for k, point in enumerate(done, 1):
        resummarize_point(sweep.point_folder(point))
        print(f"summarize: {k}/{len(done)} {point.name}", file=sys.stderr, flush=True)
    made = aggregate(file)
    print(f"sweep: {len(done)} of {len(sweep.points)} point(s) summarized again; aggregated into "
          f"{made.files['table_md']}", file=sys.stderr)
    return 0


def _compare(args: argparse.Namespace) -> int:
    """``compare``: print the comparison; exit 0 when everything agrees, 1 when something differs."""
    import json

    from ..report.summary import finite_json
    from ..sweep.compare import compare_sweeps

    comparison = compare_sweeps(args.a, args.b)
    text = comparison.markdown()
    print(text)
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "compare.md").write_text(text, encoding="utf-8")
        (out / "compare.json").write_text(json.dumps(finite_json(comparison.to_dict()), indent=2) + "\n",
                                          encoding="utf-8")
    return 0 if comparison.all_agree else 1


if __name__ == "__main__":
    sys.exit(main())
