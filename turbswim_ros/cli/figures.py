"""``figures``: every results figure of the paper that the given logs allow, named after it.

    python -m turbswim_ros.cli.figures --out DIR [--run LOG ...] [--sweep FOLDER] [--run3d LOG]

Reads only MCAP logs (and, for ``--sweep``, the sweep folder's point files and
their logs). What each figure is drawn from:

* ``fig3b_trajectories.png`` (fig. 3(b)): a 2D ``--run`` log with vorticity
  snapshots and swimmer states (the one nearest Ṽ_s = 1, B̃ = 0.5);
* ``fig4_naive_tails.png`` (fig. 4): the naive trips of the ``--run`` logs and
  of the sweep's points, one per (Ṽ_s, B̃); needs at least 4 of them;
* ``fig5_learning_curve.png``, ``fig5_control_map.png`` (fig. 5): the first 2D
  ``--run`` log whose masters learn (controller ``adversarial_q``);
* ``fig6_T_vs_Vs.png`` (fig. 6): the sweep folder, aggregated
  (:func:`turbswim_ros.sweep.aggregate.aggregate`);
* ``fig7_3d_learning_curve.png``, ``fig7_3d_control_map.png`` (fig. 7): the
  ``--run3d`` log.

It prints which figures it made and, for the others, why not, and writes
``figures.json`` (files, reasons, and what each figure plotted). Exit status:
0 at least one figure made; 1 none; 2 a log refused or bad arguments.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Callable, Sequence

from .. import topics
from ..report.rundata import RefusedFile, RunData, load_run

FILES = {
    "fig3b": ("fig3b_trajectories.png",),
    "fig4": ("fig4_naive_tails.png",),
    "fig5": ("fig5_learning_curve.png", "fig5_control_map.png"),
    "fig6": ("fig6_T_vs_Vs.png",),
    "fig7": ("fig7_3d_learning_curve.png", "fig7_3d_control_map.png"),
}
LABELS = {"fig3b": "fig. 3(b)", "fig4": "fig. 4", "fig5": "fig. 5", "fig6": "fig. 6", "fig7": "fig. 7 (3D)"}
PAPER_POINT = (1.0, 0.5)      # fig. 3(b) of the paper: Ṽ_s = 1 (B̃ not said; the paper's usual 0.5)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="figures", description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter,
                                     epilog=__doc__.split("\n\n", 2)[2])
    parser.add_argument("--out", required=True, help="folder for the figures and figures.json")
    parser.add_argument("--run", action="append", default=[], metavar="LOG",
                        help="a 2D run's MCAP log (repeatable): figs. 3(b), 4, 5")
    parser.add_argument("--sweep", default=None, metavar="FOLDER",
                        help="a sweep folder (runs/sweeps/NAME): figs. 4 and 6")
    parser.add_argument("--run3d", default=None, metavar="LOG", help="a 3D run's MCAP log: fig. 7")
    parser.add_argument("--quiet", action="store_true", help="no progress lines")
    return parser


def _swimmer_point(run: RunData) -> tuple[float, float]:
    s = run.parameters.get("swimmers", {})
    try:
        return float(s["swim_speed_ratio"]), float(s["reorientation_ratio"])
    except (KeyError, TypeError, ValueError):
        return math.nan, math.nan


def _learns(run: RunData) -> bool:
    return (run.parameters.get("swimmers", {}).get("controller") == "adversarial_q"
            and run.parameters.get("learning", {}).get("update_rule", "one_random") != "none"
            and bool(run.q_values.size))


def _has_trajectories(run: RunData) -> bool:
    return run.dimension == 2 and bool(run.vorticity) and len(run.swimmer_states) >= 3


class _Progress:
    """Progress lines on stderr (reading long logs takes a while)."""

    def __init__(self, quiet: bool) -> None:
        self.quiet, self.t0 = quiet, time.monotonic()

    def __call__(self, text: str) -> None:
        if not self.quiet:
            print(f"figures: [{time.monotonic() - self.t0:6.1f} s] {text}", file=sys.stderr, flush=True)


def _read(path: str, progress: _Progress, wanted: Sequence[str] | None = None) -> RunData:
    size = Path(path).stat().st_size / 1e6 if Path(path).is_file() else 0.0
    progress(f"reading {path} ({size:.1f} MB)")
    run = load_run(path, wanted)
    if not run.complete:
        progress(f"  damaged log, using the readable part: {run.recovery_message}")
    progress(f"  {len(run.arrivals)} arrivals, {len(run.swimmer_states)} swimmer records, "
             f"{len(run.vorticity)} vorticity snapshots, {run.q_values.shape[0]} Q matrices")
    return run


def _sweep_tail_points(folder: Path, progress: _Progress) -> tuple[list[Any], list[str]]:
    """One naive :class:`TailPoint` per (Ṽ_s, B̃) of the sweep (its first variant and seed)."""
    from ..report.figures import NotEnoughData
    from ..report.paper_figures import tail_point
    from ..sweep.aggregate import collect_points

    rows, _ = collect_points(folder)
    first: dict[tuple[float, float], Any] = {}
    for row in sorted(rows, key=lambda r: (r.variant, r.seed)):
        first.setdefault((row.swim_speed_ratio, row.reorientation_ratio), row)
    points, notes = [], []
    for k, row in enumerate(first.values()):
        progress(f"sweep point {k + 1}/{len(first)}: {row.name}")
        try:
            log = Path(row.folder) / (row.log or "run.mcap")        # the marker's log is folder-relative
            points.append(tail_point(_read(str(log), progress, (topics.ARRIVALS,))))
        except (RefusedFile, NotEnoughData, OSError) as exc:
            notes.append(f"{row.name}: {exc}")
    return points, notes


def _sweep_figure(folder: Path, out: Path) -> dict[str, Any]:
    import shutil

    from ..report.figures import NotEnoughData
    from ..sweep.aggregate import aggregate

    with tempfile.TemporaryDirectory() as tmp:
        result = aggregate(folder, tmp)
        if "figure" not in result.files:
            variants = sorted(k for k in result.files if k.startswith("figure"))
            if not variants:
                raise NotEnoughData(f"{folder}: no completed point")
            result.files["figure"] = result.files[variants[0]]
        shutil.copyfile(result.files["figure"], out / FILES["fig6"][0])
    return {"points": len(result.rows), "groups": len(result.groups), "missing": result.missing}


def make_paper_figures(out: Path, runs: Sequence[str], sweep: str | None, run3d: str | None,
                       progress: Callable[[str], None]) -> tuple[dict[str, list[Path]], dict[str, str],
                                                                 dict[str, Any]]:
    """(made: figure → files, skipped: figure → reason, notes: figure → what it plotted)."""
    import matplotlib

    from ..report.figures import STYLE, NotEnoughData, control_map, learning_curve
    from ..report.paper_figures import MIN_TAIL_POINTS, distinct_points, naive_tails, naive_trajectories, tail_point

    out.mkdir(parents=True, exist_ok=True)
    made: dict[str, list[Path]] = {}
    skipped: dict[str, str] = {}
    notes: dict[str, Any] = {}
    tails, tail_notes = [], []
    trajectory_run: RunData | None = None
    learning_run: RunData | None = None
    for path in runs:                           # keep at most two logs in memory
        run = _read(path, progress)
        try:
            tails.append(tail_point(run))
        except NotEnoughData as exc:
            tail_notes.append(str(exc))
        if _has_trajectories(run):
            score = sum(abs(a - b) for a, b in zip(_swimmer_point(run), PAPER_POINT))
            if trajectory_run is None or score < sum(abs(a - b) for a, b in
                                                     zip(_swimmer_point(trajectory_run), PAPER_POINT)):
                trajectory_run = run
        if learning_run is None and run.dimension == 2 and _learns(run):
            learning_run = run
    if sweep is not None:
        sweep_tails, sweep_notes = _sweep_tail_points(Path(sweep), progress)
        tails += sweep_tails
        tail_notes += sweep_notes
    three_d = _read(run3d, progress) if run3d is not None else None

    def draw(name: str, *jobs: tuple[Callable[..., dict[str, Any]], Any, dict[str, Any]]) -> None:
        progress(f"drawing {LABELS[name]}")
        try:
            results = []
            for (function, data, options), file in zip(jobs, FILES[name]):
                results.append(function(data, out / file, **options))
        except NotEnoughData as exc:
            skipped[name] = str(exc)
            return
        made[name] = [out / f for f in FILES[name]]
        notes[name] = results[0] if len(results) == 1 else dict(zip(FILES[name], results))

    with matplotlib.rc_context(STYLE):
        if trajectory_run is not None:
            draw("fig3b", (naive_trajectories, trajectory_run, {}))
        else:
            skipped["fig3b"] = ("needs a 2D --run log with vorticity snapshots and ≥ 3 swimmer records"
                                + ("" if runs else "; no --run given"))
        distinct = distinct_points(tails)
        if len(distinct) >= MIN_TAIL_POINTS:
            draw("fig4", (naive_tails, tails, {}))
        else:
            skipped["fig4"] = (f"fig. 4 needs ≥ {MIN_TAIL_POINTS} (Ṽ_s, B̃) points; got {len(distinct)}"
                               + (" (" + "; ".join(tail_notes) + ")" if tail_notes else ""))
        if learning_run is not None:
            draw("fig5", (learning_curve, learning_run, {}), (control_map, learning_run, {}))
        else:
            skipped["fig5"] = "needs a 2D --run log of learning swimmers (controller adversarial_q)"
        if sweep is not None:
            progress("drawing fig. 6 (aggregating the sweep)")
            try:
                notes["fig6"] = _sweep_figure(Path(sweep), out)
                made["fig6"] = [out / FILES["fig6"][0]]
            except (NotEnoughData, OSError, ValueError, KeyError) as exc:
                skipped["fig6"] = f"{sweep}: {exc}"
        else:
            skipped["fig6"] = "needs --sweep FOLDER (an aggregated ⟨T⟩ against Ṽ_s)"
        if three_d is not None and three_d.dimension == 3:
            draw("fig7", (learning_curve, three_d, {}), (control_map, three_d, {}))
        else:
            skipped["fig7"] = ("needs --run3d LOG" if three_d is None
                               else f"{run3d} is a {three_d.dimension}D log, not 3D")
    return made, skipped, notes


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    out = Path(args.out)
    progress = _Progress(args.quiet)
    try:
        made, skipped, notes = make_paper_figures(out, args.run, args.sweep, args.run3d, progress)
    except RefusedFile as exc:
        print(f"figures: refused: {exc}", file=sys.stderr)
        return 2
    for name in FILES:
        if name in made:
            print(f"figures: made {LABELS[name]}: " + ", ".join(str(p) for p in made[name]))
        else:
            print(f"figures: could not make {LABELS[name]}: {skipped[name]}")
    record = {"made": {k: [str(p) for p in v] for k, v in made.items()}, "skipped": skipped, "notes": notes}
    (out / "figures.json").write_text(json.dumps(record, indent=2, ensure_ascii=False, default=_plain) + "\n",
                                      encoding="utf-8")
    return 0 if made else 1


def _plain(value: Any) -> Any:
    """numpy scalars and arrays in ``figures.json``."""
    return value.tolist() if hasattr(value, "tolist") else str(value)


if __name__ == "__main__":
    sys.exit(main())
