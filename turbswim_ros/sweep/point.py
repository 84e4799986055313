"""One sweep point on disk and its process: folder, run file, the run itself, summary, completed marker.

Layout of a sweep folder (``<sweep.output>/<sweep.name>``)::

    sweep.yaml                 the sweep file as run (aggregate DIR reads it)
    points/.<point name>.lock  held by whoever works on the point (its task, then its process)
    points/<point name>/       one run folder per point, e.g. Vs1.00_B0.50_seed2
        point.yaml             the point's run file (engine sections; the graph takes it too)
        point.json             grid values, runner, measurement window, config hash
        run.mcap, params.yaml, arrivals.csv, q_history.npz, flow_diagnostics.csv
        summary.json, summary.md   made from the MCAP log (the measurement window's ⟨T⟩)
        worker.log             the point process's output
        progress.json          how far the run is (fraction of its τ_Ω, step), rewritten as it goes
        completed.json         the completed marker, written last (atomically)

A point is done when its ``completed.json`` exists and names the same
config hash as the sweep file now gives; a folder without the marker is a
half-done point (interrupted, failed, its worker lost) and is removed and run
again, so a point is always safe to redo. The folder is only ever touched by
the holder of the point's lock file: a new attempt waits there until an
earlier attempt's process (still saving its log after a SIGINT) has exited.

Everything a worker needs is in a :class:`PointJob`, built by the driver
(absolute paths, the run file as text), so a worker on another host needs
only the same shared file system and the package.
"""

from __future__ import annotations

import fcntl
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time as wallclock
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import IO, Any, Callable, Iterator, Mapping, TextIO

from ..lifetime import die_with_parent
from .grid import Point, Sweep

MARKER = "completed.json"
POINT_FILE = "point.yaml"
META_FILE = "point.json"
LOG_FILE = "worker.log"
PROGRESS_FILE = "progress.json"
STOP_GRACE_S = 30.0
BASE_PYTHONPATH = "TURBSWIM_SWEEP_BASE_PYTHONPATH"
"""The PYTHONPATH a worker had (point processes get the source tree in front; the graph undoes it)."""
INTERRUPTED = 130


# ---------------------------------------------------------------------------- shared flow cache
@contextmanager
def cache_lock(flow_file: Path) -> Iterator[None]:
    """Exclusive lock beside a cached flow, held while it is checked for and spun up."""
    flow_file.parent.mkdir(parents=True, exist_ok=True)
    lock_path = flow_file.with_name(f".{flow_file.name}.lock")
    with open(lock_path, "a+") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def ensure_flow(config: Mapping[str, Any], progress: Callable[[str], None] | None = None) -> Path | None:
    """Spin up (once, under :func:`cache_lock`) the cached flow a run file needs.

    That is the flow of ``flow_state: auto``, or of a ``flow_state`` naming
    exactly the cache file ``auto`` stands for (what the graph runner's point
    file holds); any other named flow is the user's and is left alone.
    """
    from ..core.engine import cached_flow_path, spin_up
    from ..core.params import resolve
    from ..core.run_file import RUN_PARAMETERS

    run = resolve(RUN_PARAMETERS, config.get("run") or {}, section="run").as_dict()
    flow_section = dict(config.get("flow") or {})
    path = cached_flow_path(flow_section, run)
    if run["flow_state"] != "auto" and Path(run["flow_state"]).resolve() != path.resolve():
        return None
    with cache_lock(path):
        if not path.exists():
            spin_up(flow_section, run, path, progress)
    return path


# ---------------------------------------------------------------------------- point state on disk
def is_complete(folder: Path, config_hash: str | None = None) -> bool:
    """A completed marker exists (and, if given, names ``config_hash``)."""
    marker = folder / MARKER
    if not marker.is_file():
        return False
    if config_hash is None:
        return True
    try:
        return json.loads(marker.read_text(encoding="utf-8")).get("config_hash") == config_hash
    except (OSError, ValueError):
        return False


def marker_wall(folder: Path) -> float:
    """Wall seconds a completed point took (0 when unknown)."""
    try:
        return float(json.loads((folder / MARKER).read_text(encoding="utf-8")).get("wall_s", 0.0))
    except (OSError, ValueError, TypeError):
        return 0.0


def _write_json_atomic(path: Path, data: Mapping[str, Any]) -> None:
    partial = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    partial.write_text(json.dumps(data, indent=2, ensure_ascii=False) + "\n", encoding="utf-8")
    os.replace(partial, path)


def read_progress(folder: Path) -> dict[str, Any] | None:
    """The point's last :data:`PROGRESS_FILE` (``fraction``, ``simulated_tau``, ``duration_tau``,
    ``step``), or None where there is none yet (or it cannot be read: it is replaced atomically)."""
    try:
        data = json.loads((Path(folder) / PROGRESS_FILE).read_text(encoding="utf-8"))
        return data if isinstance(data, dict) and isinstance(data.get("fraction"), (int, float)) else None
    except (OSError, ValueError):
        return None


class ProgressFile:
    """A run's progress callback (:class:`~turbswim_ros.core.progress.RunProgress`) that keeps the
    point's :data:`PROGRESS_FILE` up to date, so the task can tell the driver how far the point is."""

    def __init__(self, folder: Path) -> None:
        self.path = Path(folder) / PROGRESS_FILE

    def __call__(self, progress: Any) -> None:
        """``progress``: a :class:`~turbswim_ros.core.progress.RunProgress`."""
        tau = progress.tau_omega
        simulated = (progress.time - progress.start_time) / tau if tau > 0.0 else math.nan
        if not (simulated >= 0.0 and progress.duration > 0.0):   # τ_Ω unknown yet (NaN): nothing to say
            return
        try:   # progress is for the driver's report only: a full disk must not end the run
            _write_json_atomic(self.path, {"fraction": min(1.0, simulated / progress.duration),
                                           "simulated_tau": simulated, "duration_tau": progress.duration,
                                           "step": int(progress.step)})
        except OSError:
            pass


@dataclass(frozen=True)
class PointJob:
    """What a worker needs to run one point: absolute paths and the files' contents."""

    name: str
    folder: str
    run_file: str
    meta: dict[str, Any]

    @property
    def lock_path(self) -> Path:
        folder = Path(self.folder)
        return folder.with_name(f".{folder.name}.lock")

    def prepare(self) -> Path:
        """A fresh folder with the run file and meta data (a half-done one is removed first)."""
        folder = Path(self.folder)
        if folder.exists():
            shutil.rmtree(folder)
        folder.mkdir(parents=True)
        (folder / POINT_FILE).write_text(self.run_file, encoding="utf-8")
        _write_json_atomic(folder / META_FILE, self.meta)
        return folder


def point_job(sweep: Sweep, point: Point) -> PointJob:
    """The :class:`PointJob` of ``point`` (paths resolved here, where the sweep is read)."""
    import yaml

    return PointJob(point.name, str(sweep.point_folder(point).resolve()),
                    yaml.safe_dump(sweep.runner_config(point), sort_keys=False), sweep.point_meta(point))


@contextmanager
def point_lock(job: PointJob) -> Iterator[IO[str]]:
    """Hold the point's lock file (waiting for an earlier attempt to let go); yields the open file.

    A process started with the file's descriptor (``pass_fds``) holds the lock
    too, until it exits, even if the one that took it dies first.
    """
    job.lock_path.parent.mkdir(parents=True, exist_ok=True)
    with open(job.lock_path, "a+") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield handle
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def prepare_point(sweep: Sweep, point: Point) -> Path:
    """A fresh folder for ``point`` with its run file and meta data (a half-done one is removed)."""
    job = point_job(sweep, point)
    with point_lock(job):
        return job.prepare()


# ---------------------------------------------------------------------------- the point process
def measurement_fraction(run: Any, meta: Mapping[str, Any]) -> float:
    """The summary's ``steady_from`` that starts the window exactly ``training_tau`` τ_Ω after the start.

    A run ends on the first step past its duration, so the logged time is a
    little longer than training + measurement; the nominal fraction would
    start the window up to one step late.
    """
    logged = run.end_time - run.start_time
    tau = run.tau_omega
    if not (logged > 0 and tau > 0):
        return float(meta["steady_from"])
    return min(max(float(meta["training_tau"]) * tau / logged, 0.0), 0.999)


def finish_point(folder: Path, log_path: Path, meta: Mapping[str, Any], wall_s: float,
                 ran_on: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Summary (and optionally figures) of the measurement window from the MCAP log; then the marker."""
    from ..report.rundata import load_run
    from ..report.summary import summarize, write_summary

    run = load_run(log_path)
    steady_from = measurement_fraction(run, meta)
    made = None
    if meta.get("point_figures"):
        from ..report.figures import make_figures

        made = make_figures(run, folder, steady_from=steady_from)
    summary = summarize(run, steady_from=steady_from, figures=made)
    write_summary(summary, folder)
    marker = {"name": meta["name"], "point": meta["point"], "config_hash": meta["config_hash"],
              "runner": meta["runner"], "log": str(log_path.relative_to(folder)),
              "wall_s": round(wall_s, 3), "finished_at": datetime.now(timezone.utc).isoformat(),
              "complete_log": bool(summary["complete"]), **dict(ran_on or {})}
    _write_json_atomic(folder / MARKER, marker)
    return marker


def resummarize_point(folder: Path) -> dict[str, Any]:
    """Make a completed point's ``summary.json``/``summary.md`` again from its MCAP log with the
    current estimators (after a fix of the report code; the run is not redone, the marker is kept)."""
    from ..report.rundata import load_run
    from ..report.summary import summarize, write_summary

    folder = Path(folder)
    marker = json.loads((folder / MARKER).read_text(encoding="utf-8"))
    meta = json.loads((folder / META_FILE).read_text(encoding="utf-8"))
    run = load_run(folder / marker["log"])
    summary = summarize(run, steady_from=measurement_fraction(run, meta))
    write_summary(summary, folder)
    return summary


WORKER_ENV = "TURBSWIM_SWEEP_WORKER"
"""Set by the sweep task: the Dask worker's address (recorded in the marker as ``worker``)."""


def _interrupt() -> None:
    raise KeyboardInterrupt


def run_point(folder: str | Path, *, python: str = sys.executable, out: TextIO = sys.stderr) -> int:
    """Run the point in ``folder`` (its ``point.yaml``/``point.json``) to completion; 0 when done.

    Engine runner: the in-process engine with :class:`~turbswim_ros.io.engine_log.EngineRecorder`
    (the same MCAP as ``train``). Graph runner: ``python -m turbswim_ros.cli.launch_graph
    --config point.yaml``, whose run folder is ``<point>/graph``. Either way the summary and the
    completed marker are written here, from the MCAP log. A SIGINT stops the run without a marker.
    """
    return run_points([folder], python=python, out=out)


def run_points(folders: list[str | Path], *, python: str = sys.executable, out: TextIO = sys.stderr) -> int:
    """Run the prepared points in ``folders`` to completion in this process; 0 when all are done.

    One folder: :func:`run_point`. Several: engine points that share their
    flow (:func:`~turbswim_ros.core.flow_sharing.flow_key`; the sweep groups
    them so, ``sweep.points_per_process``), run on one DNS by
    :class:`~turbswim_ros.core.flow_sharing.SharedFlowEngines` — each logged,
    summarised and marked as if it had run alone, and bitwise the same run.
    A SIGINT stops them all without markers.
    """
    signal.signal(signal.SIGINT, signal.default_int_handler)   # even if the worker ignores SIGINT
    die_with_parent(_interrupt)      # a worker that dies stops its point like a Ctrl-C
    folders = [Path(folder) for folder in folders]
    metas = [json.loads((folder / META_FILE).read_text(encoding="utf-8")) for folder in folders]
    started = wallclock.perf_counter()
    from ..core.run_file import load_run_file

    configs = [load_run_file(folder / POINT_FILE).engine_config() for folder in folders]
    say = lambda text: print(text, file=out, flush=True)  # noqa: E731
    names = ", ".join(meta["name"] for meta in metas)
    if len(folders) > 1 and any(meta["runner"] != "engine" for meta in metas):
        say(f"points {names}: only engine points share one process; run graph points one by one")
        return 2
    try:
        ensure_flow(configs[0], say)
        if metas[0]["runner"] == "engine":
            log_paths = _run_engines(folders, configs, metas, out)
        else:
            log_path = _run_graph(folders[0], metas[0], python, out)
            if log_path is None:
                return 1
            log_paths = [log_path]
    except KeyboardInterrupt:
        say(f"point{'s' if len(folders) > 1 else ''} {names}: interrupted; no completed marker written")
        return INTERRUPTED
    ran_on = {"host": os.uname().nodename, "worker": os.environ.get(WORKER_ENV, "")}
    if len(folders) > 1:
        ran_on["shared_flow"] = [meta["name"] for meta in metas]   # one DNS for these points
    for folder, log_path, meta in zip(folders, log_paths, metas):
        marker = finish_point(folder, log_path, meta, wallclock.perf_counter() - started, ran_on)
        say(f"point {meta['name']}: completed in {marker['wall_s']:.1f} s")
    return 0


def _run_engines(folders: list[Path], configs: list[Mapping[str, Any]], metas: list[Mapping[str, Any]],
                 out: TextIO) -> list[Path]:
    """The engine points of ``folders``, on one DNS (one point: a group of one)."""
    from dataclasses import replace

    from ..core.flow_sharing import SharedFlowEngines
    from ..core.progress import ProgressPrinter
    from ..io.log_policy import LoggingPolicy
    from ..io.run_folder import record_shared_flow_runs

    printer, files = ProgressPrinter(stream=out), [ProgressFile(folder) for folder in folders]

    def progress(index: int, state) -> None:
        if index == 0:              # one line for the group: the runs share their clock
            printer(state)
        files[index](state)

    group = SharedFlowEngines(configs, progress=progress, messages=lambda text: print(text, file=out, flush=True))
    policies = [replace(LoggingPolicy.for_engine(engine), swimmer_states_interval=meta["swimmer_state_interval"])
                for engine, meta in zip(group.engines, metas)]
    return record_shared_flow_runs(folders, group, policies=policies, progress_every=5000)


def _run_graph(folder: Path, meta: Mapping[str, Any], python: str, out: TextIO) -> Path | None:
    command = [python, "-m", "turbswim_ros.cli.launch_graph", "--config", str((folder / POINT_FILE).resolve()),
               "--shards", str(meta["graph_shards"])]
    # The graph's nodes import the built package (its generated turbswim_ros.msg): undo the
    # source-tree PYTHONPATH the task gave this process, and start outside the source tree.
    env = dict(os.environ)
    if BASE_PYTHONPATH in env:
        base = env.pop(BASE_PYTHONPATH)
        if base:
            env["PYTHONPATH"] = base
        else:
            env.pop("PYTHONPATH", None)
    process = subprocess.Popen(command, stdout=out, stderr=subprocess.STDOUT, env=env, cwd=folder.resolve())
    try:
        status = process.wait()
    except KeyboardInterrupt:   # the SIGINT for this process did not reach launch_graph
        process.send_signal(signal.SIGINT)
        try:
            process.wait(timeout=STOP_GRACE_S)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
        raise
    log_path = folder / "graph" / "graph.mcap"
    if status != 0 or not log_path.is_file():
        print(f"point {meta['name']}: launch_graph exited with status {status}"
              + ("" if log_path.is_file() else f"; no log {log_path}"), file=out, flush=True)
        return None
    return log_path


__all__ = ["INTERRUPTED", "LOG_FILE", "MARKER", "META_FILE", "POINT_FILE", "PointJob", "cache_lock",
           "ensure_flow", "finish_point", "is_complete", "marker_wall", "measurement_fraction", "point_job",
           "point_lock", "prepare_point", "run_point", "run_points"]
