"""The Dask task of one sweep point: run its process on this worker, watch it, report.

:func:`run_point_task` is what the driver submits, once per point. On the
worker it takes the point's lock (:func:`~.point.point_lock`; an earlier
attempt's process may still be saving its log), cleans the folder, starts
``python -m turbswim_ros.cli.sweep point FOLDER`` in its own session and
waits for it, polling twice a second whether the point is still wanted:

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
from pathlib import Path
from typing import Any

from ..lifetime import PARENT_ENV
from .point import BASE_PYTHONPATH, INTERRUPTED, LOG_FILE, PROGRESS_FILE, STOP_GRACE_S, WORKER_ENV, PointJob, \
    is_complete, point_lock, read_progress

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


def run_point_task(job: PointJob, topic: str, stop_event: str, threads: int = 1) -> dict[str, Any]:
    """Run one point on this Dask worker; ``{"name", "status": completed|interrupted, ...}``.

    Raises :class:`PointFailed` when the point process ends without a marker
    (for Dask's retries). See the module docstring.
    """
    wanted = _Wanted(stop_event)
    worker, host = wanted.worker.address, os.uname().nodename
    outcome = {"name": job.name, "worker": worker, "host": host}
    if not wanted():
        return {**outcome, "status": "interrupted"}
    with point_lock(job) as lock:
        if not wanted():
            return {**outcome, "status": "interrupted"}
        folder = job.prepare()
        with open(folder / LOG_FILE, "w", encoding="utf-8") as log:
            process = subprocess.Popen([sys.executable, "-m", "turbswim_ros.cli.sweep", "point", str(folder)],
                                       stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                       env=point_env(threads, worker), start_new_session=True,
                                       pass_fds=(lock.fileno(),))
            started = wallclock.perf_counter()
            wanted.worker.log_event(topic, {"event": "started", "name": job.name, "worker": worker,
                                            "host": host, "pid": process.pid})
            reported = None
            while process.poll() is None:
                if not wanted():
                    _stop(process)
                    return {**outcome, "status": "interrupted"}
                reported = _relay_progress(folder, reported, wanted.worker, topic, job.name)
                wallclock.sleep(POLL_S)
    status = process.returncode
    if status == 0 and is_complete(folder):
        return {**outcome, "status": "completed", "wall_s": wallclock.perf_counter() - started}
    reason = "interrupted" if status in (INTERRUPTED, -signal.SIGINT) else f"exit status {status}"
    wanted.worker.log_event(topic, {"event": "failed", "name": job.name, "worker": worker, "reason": reason})
    raise PointFailed(f"point {job.name} failed on {worker} ({reason}); see {folder / LOG_FILE}")


__all__ = ["PointFailed", "point_env", "run_point_task"]
