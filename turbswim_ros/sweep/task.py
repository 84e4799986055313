"""The Dask task of one sweep point: run its process on this worker, watch it, report.

:func:`run_point_task` is what the driver submits, once per point (or per
group of points on one DNS, ``sweep.points_per_process``). On the worker it
takes the points' locks (:func:`~.point.point_lock`; an earlier attempt's
process may still be saving its log), cleans the folders, starts
``python -m turbswim_ros.cli.sweep point FOLDER...`` in its own session and
waits for it, polling twice a second whether the points are still wanted:

- the sweep's stop :class:`distributed.Event` is set (the driver got Ctrl-C or
  SIGTERM) — the point gets SIGINT, stops without a marker, and the task
  returns ``interrupted``;
- the task was cancelled or released (the driver's client went away: killed,
  or its connection lost) — the same, so no point outlives its sweep on a
  cluster the sweep does not own.

If the worker process itself dies (killed, lost host), the point process gets
the kernel's parent-death notice (:func:`~turbswim_ros.lifetime.die_with_parent`,
keyed on the worker's pid), which it takes as a Ctrl-C, and the scheduler reruns the task elsewhere. A point
process that fails raises :class:`PointFailed`, which Dask retries
(``retries=`` on submit) before the driver counts the point as failed.

Each start and failure, and each new :data:`~.point.PROGRESS_FILE` of the point
(how far its run is), is published on the sweep's event topic
(:meth:`distributed.Worker.log_event`), which the driver's progress reads.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time as wallclock
from contextlib import ExitStack
from pathlib import Path
from typing import Any

from ..lifetime import PARENT_ENV
from .point import BASE_PYTHONPATH, INTERRUPTED, LOG_FILE, PROGRESS_FILE, STOP_GRACE_S, WORKER_ENV, PointJob, \
    is_complete, marker_wall, point_lock, read_progress

POLL_S = 0.5
SOURCE_ROOT = Path(__file__).resolve().parents[2]


class PointFailed(RuntimeError):
    """A point's process ended without its completed marker (Dask retries the task)."""


def point_env(threads: int, worker: str) -> dict[str, str]:
    """The point process's environment: this worker's, one numba pool of ``threads``, BLAS single-threaded.

    Thread counts change speed only: the sampling loops are per swimmer and
    FFTW's threads are a flow parameter, so results do not depend on them.
    """
    env = dict(os.environ)
    env.setdefault("NUMBA_NUM_THREADS", str(max(1, int(threads))))
    for key in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        env.setdefault(key, "1")
    env[PARENT_ENV] = str(os.getpid())   # the point stops if this worker dies (turbswim_ros.lifetime)
    env[WORKER_ENV] = worker
    env[BASE_PYTHONPATH] = env.get("PYTHONPATH", "")
    env["PYTHONPATH"] = str(SOURCE_ROOT) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


class _Wanted:
    """Whether this task's point is still wanted (stop event unset, task not cancelled)."""

    def __init__(self, stop_event: str) -> None:
        from distributed import Event, get_worker

        self.worker = get_worker()
        self.key = self.worker.get_current_task()
        self.stop = Event(stop_event)

    def __call__(self) -> bool:
        task = self.worker.state.tasks.get(self.key)
        if task is None or task.state not in ("executing", "long-running"):
            return False
        try:
            return not self.stop.is_set()
        except Exception:   # scheduler unreachable: the sweep is gone
            return False


def _stop(process: subprocess.Popen) -> int:
    """SIGINT the point (it saves its log, writes no marker); SIGKILL its group after the grace."""
    if process.poll() is None:
        process.send_signal(signal.SIGINT)
    try:
        return process.wait(timeout=STOP_GRACE_S)
    except subprocess.TimeoutExpired:
        try:
            os.killpg(process.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        return process.wait()


def _relay_progress(folder: Path, reported: int | None, worker: Any, topic: str, name: str) -> int | None:
    """Publish the point's progress file when it is new (by its modification time); returns that time."""
    try:
        stamp = os.stat(folder / PROGRESS_FILE).st_mtime_ns
    except OSError:
        return reported
    if stamp != reported:
        progress = read_progress(folder)
        if progress is not None:
            worker.log_event(topic, {"event": "progress", "name": name, "fraction": float(progress["fraction"])})
    return stamp


def run_point_task(jobs: PointJob | list[PointJob], topic: str, stop_event: str,
                   threads: int = 1) -> dict[str, Any]:
    """Run one point, or a group that shares its flow (one process, one DNS), on this Dask worker.

    Returns ``{"name", "names", "status": completed|interrupted, ...}``. A group's points are
    locked in name order; those already completed (a retry after a late failure) are not redone.
    Raises :class:`PointFailed` when the process ends without every marker (for Dask's
    retries). See the module docstring.
    """
    jobs = [jobs] if isinstance(jobs, PointJob) else sorted(jobs, key=lambda job: job.name)
    wanted = _Wanted(stop_event)
    worker, host = wanted.worker.address, os.uname().nodename
    outcome = {"name": jobs[0].name, "names": [job.name for job in jobs], "worker": worker, "host": host}
    if not wanted():
        return {**outcome, "status": "interrupted"}
    with ExitStack() as locks:
        held = [locks.enter_context(point_lock(job)) for job in jobs]
        if not wanted():
            return {**outcome, "status": "interrupted"}
        todo = [(job, lock) for job, lock in zip(jobs, held)
                if len(jobs) == 1 or not is_complete(Path(job.folder), job.meta["config_hash"])]
        if not todo:           # a retry after every marker was written
            return {**outcome, "status": "completed", "wall_s": marker_wall(Path(jobs[0].folder))}
        folders = [job.prepare() for job, _ in todo]
        for folder in folders[1:]:
            (folder / LOG_FILE).write_text(f"runs in one process with {folders[0].name} (one DNS): "
                                           f"see {folders[0] / LOG_FILE}\n", encoding="utf-8")
        with open(folders[0] / LOG_FILE, "w", encoding="utf-8") as log:
            command = [sys.executable, "-m", "turbswim_ros.cli.sweep", "point", *map(str, folders)]
            process = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                       env=point_env(threads, worker), start_new_session=True,
                                       pass_fds=tuple(lock.fileno() for _, lock in todo))
            started = wallclock.perf_counter()
            for job, _ in todo:
                wanted.worker.log_event(topic, {"event": "started", "name": job.name, "worker": worker,
                                                "host": host, "pid": process.pid})
            reported: dict[str, int | None] = {job.name: None for job, _ in todo}
            while process.poll() is None:
                if not wanted():
                    _stop(process)
                    return {**outcome, "status": "interrupted"}
                for (job, _), folder in zip(todo, folders):
                    reported[job.name] = _relay_progress(folder, reported[job.name], wanted.worker, topic,
                                                         job.name)
                wallclock.sleep(POLL_S)
    status = process.returncode
    if status == 0 and all(is_complete(folder) for folder in folders):
        return {**outcome, "status": "completed", "wall_s": wallclock.perf_counter() - started}
    reason = "interrupted" if status in (INTERRUPTED, -signal.SIGINT) else f"exit status {status}"
    for job, _ in todo:
        wanted.worker.log_event(topic, {"event": "failed", "name": job.name, "worker": worker, "reason": reason})
    names = ", ".join(job.name for job, _ in todo)
    raise PointFailed(f"point {names} failed on {worker} ({reason}); see {folders[0] / LOG_FILE}")


__all__ = ["PointFailed", "point_env", "run_point_task"]
