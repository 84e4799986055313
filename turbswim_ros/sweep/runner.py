"""Running a sweep on Dask distributed: every pending point one task, resumable, with progress.

The driver (:class:`SweepRunner`) plans from the sweep folder — a point is
done when its completed marker names the config hash the sweep file gives now
(:mod:`.point`); a done point with another hash is refused — then submits one
:func:`~.task.run_point_task` per pending point to the cluster of
:mod:`.cluster` (by default an embedded ``LocalCluster``; ``--scheduler`` an
existing one; ``--cluster slurm`` dask-jobqueue) and prints, every
``report_every_s``, the points done, running, waiting and failed with an
estimate of the time left, and the Dask dashboard's address (or why it is off).

Resuming is the folder's business, not Dask's: a driver killed and started
again plans anew and submits only the points without a marker. A point whose
worker dies is rerun by the scheduler on another worker; its half-done folder
is cleaned by the new attempt. A point process that fails is retried
``retries`` times (``retries=`` on submit) before it counts as failed.

Lifetime: Ctrl-C or SIGTERM of the driver sets the sweep's stop event; every
running task sends its point SIGINT (the point stops without a marker) and
returns; the driver then closes the cluster it started and waits for the point
processes it saw start on this host. A driver killed outright (SIGKILL)
leaves nothing either: the embedded cluster's workers exit when their parent
does (Dask's parent-alive pipe), their points get SIGINT from the kernel
(:mod:`turbswim_ros.lifetime`), and on a foreign cluster the scheduler
cancels the tasks of a vanished client, which stop their points. Exit status
130 when interrupted.

A point's results do not depend on the worker or the number of workers: each
runs in its own process from its own run file, with every random stream keyed
by the point's seed (``tests/test_sweep_dask.py`` checks it bitwise).
"""

from __future__ import annotations

import fcntl
import os
import queue
import signal
import sys
import time as wallclock
import uuid
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Sequence, TextIO

from ..core.row_threads import check_threads
from .cluster import ClusterSpec, Connection, check_available, connect
from .grid import Point, Sweep, share_groups
from .point import (INTERRUPTED, LOG_FILE, MARKER, META_FILE, STOP_GRACE_S, PointJob, cache_lock, ensure_flow,
                    finish_point, is_complete, marker_wall, point_job, prepare_point, run_point)
from .task import point_env, run_point_task


@dataclass
class SweepResult:
    """What a :meth:`SweepRunner.run` did."""

    completed: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    failed: list[str] = field(default_factory=list)
    interrupted: bool = False
    wall_s: float = 0.0

    @property
    def status(self) -> int:
        return INTERRUPTED if self.interrupted else (1 if self.failed else 0)


def format_duration(seconds: float) -> str:
    if seconds != seconds or seconds < 0:
        return "?"
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}h{m:02d}m{s:02d}s" if h else f"{m}m{s:02d}s" if m else f"{s}s"


def estimate_remaining(durations: Sequence[float], running: Sequence[tuple[float, float | None]], pending: int,
                       processes: int) -> float:
    """Seconds left: the pending points at the mean point duration, the running ones at their own rate.

    ``running``: ``(seconds since it started, fraction of its run done or None)`` per running
    point. A running point with a fraction ``f > 0`` has ``elapsed·(1 − f)/f`` left, and its
    projected duration ``elapsed/f`` stands in for the mean while no point has finished; one
    without a fraction has ``mean − elapsed`` left (at least 5 % of the mean). NaN while there is
    nothing to go by (no finished point and no fraction).
    """
    projected = [elapsed / f for elapsed, f in running if f is not None and f > 0.0]
    known = list(durations) or projected
    if not known:
        return float("nan")
    mean = sum(known) / len(known)
    left = [elapsed * (1.0 - f) / f if f is not None and f > 0.0 else max(mean - elapsed, 0.05 * mean)
            for elapsed, f in running]
    return (pending * mean + sum(left)) / max(1, min(processes, pending + len(running)))


@dataclass
class _Started:
    since: float
    worker: str
    host: str
    pid: int
    fraction: float | None = None   # of its run done, from the point's progress events


class SweepRunner:
    """Runs the pending points of a :class:`Sweep` on a Dask cluster (see the module docstring)."""

    def __init__(self, sweep: Sweep, *, cluster: ClusterSpec | None = None, processes: int | None = None,
                 out: TextIO = sys.stderr, poll_s: float = 0.2, report_every_s: float = 10.0,
                 source_text: str | None = None) -> None:
        self.sweep = sweep
        self.spec = cluster or ClusterSpec()
        if processes is not None:
            self.spec = ClusterSpec.resolve({**asdict(self.spec), "processes": processes})
        self.out, self.poll_s, self.report_every_s = out, poll_s, report_every_s
        self.source_text = source_text
        self._stop_signal: int | None = None

    def say(self, text: str) -> None:
        print(f"sweep {self.sweep.settings['name']}: {text}", file=self.out, flush=True)

    def plan(self) -> tuple[list[Point], list[Point]]:
        """(done, pending) points; raises if a done point was run with other parameters."""
        done, pending = [], []
        for point in self.sweep.points:
            folder = self.sweep.point_folder(point)
            expected = self.sweep.point_meta(point)["config_hash"]
            if is_complete(folder):
                if not is_complete(folder, expected):
                    raise RuntimeError(
                        f"point {point.name} in {folder} was completed with other parameters than the "
                        "sweep file now gives; give the sweep another name or delete that folder")
                done.append(point)
            else:
                pending.append(point)
        return done, pending

    def _write_sweep_file(self) -> None:
        import yaml

        folder = self.sweep.folder
        folder.mkdir(parents=True, exist_ok=True)
        if self.source_text is not None:
            text = self.source_text
        else:
            text = yaml.safe_dump({"sweep": self.sweep.settings, "base": self.sweep.base,
                                   "variants": self.sweep.variants}, sort_keys=False)
        (folder / "sweep.yaml").write_text(text, encoding="utf-8")

    def _on_signal(self, signum: int, frame: Any) -> None:
        self._stop_signal = signum

    def run(self) -> SweepResult:
        """Run every pending point; Ctrl-C/SIGTERM stops the running ones cleanly (status 130).

        Only one driver may work on a sweep folder at a time (an exclusive lock
        on ``<sweep folder>/.runner.lock``); a second one raises RuntimeError,
        as does a cluster that cannot be used (:class:`~.cluster.ClusterError`).
        """
        check_available(self.spec)
        self.sweep.folder.mkdir(parents=True, exist_ok=True)
        with open(self.sweep.folder / ".runner.lock", "a+") as lock:
            try:
                fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                raise RuntimeError(f"another sweep runner is working on {self.sweep.folder}") from None
            previous = {s: signal.signal(s, self._on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
            try:
                return self._run()
            finally:
                for signum, handler in previous.items():
                    signal.signal(signum, handler)
                fcntl.flock(lock, fcntl.LOCK_UN)

    def _run(self) -> SweepResult:
        result = SweepResult()
        started = wallclock.perf_counter()
        done, pending = self.plan()
        result.skipped = [p.name for p in done]
        self._write_sweep_file()
        self.say(f"{len(self.sweep.points)} points in {self.sweep.folder}: {len(done)} already done, "
                 f"{len(pending)} to run, runner {self.sweep.settings['runner']}")
        seen: dict[str, _Started] = {}
        if pending and self._stop_signal is None:
            jobs = [[point_job(self.sweep, p) for p in group] for group in share_groups(self.sweep, pending)]
            if len(jobs) < len(pending):
                self.say(f"{len(pending)} points in {len(jobs)} process(es): points of one flow share its DNS "
                         f"(sweep.points_per_process = {self.sweep.settings['points_per_process']})")
            durations = [d for d in (marker_wall(self.sweep.point_folder(p)) for p in done) if d > 0]
            threads = max(int(self.sweep.point_config(p).get("run", {}).get("swimmer_threads", 1)) for p in pending)
            with connect(self.spec, points=len(jobs),
                         sweep_processes=self.sweep.settings["processes"]) as connection:
                # a point's numba pool: what its process's environment will say (task.point_env)
                check_threads(threads, pool=int(point_env(connection.threads, worker="")["NUMBA_NUM_THREADS"]))
                self.say(f"running on {connection.kind}; {connection.dashboard}")
                self._drive(connection, jobs, durations, len(done), result, started, seen)
            self._wait_for_points(seen)
        result.interrupted = self._stop_signal is not None
        result.wall_s = wallclock.perf_counter() - started
        self.say(f"{'interrupted' if result.interrupted else 'finished'}: {len(result.completed)} run, "
                 f"{len(result.skipped)} skipped, {len(result.failed)} failed in {format_duration(result.wall_s)}")
        return result

    def _drive(self, connection: Connection, jobs: list[list[PointJob]], durations: list[float], done: int,
               result: SweepResult, started: float, seen: dict[str, _Started]) -> None:
        """Submit the jobs (one task per group of points on one DNS), follow them to the end (or to a
        stop signal), report progress."""
        from distributed import Event
        from distributed import wait as wait_for

        if self._stop_signal is not None:   # stopped while the cluster started: submit nothing
            return
        client, token = connection.client, uuid.uuid4().hex[:8]
        topic, stop_name = f"turbswim-sweep-{token}", f"turbswim-sweep-stop-{token}"
        events: queue.SimpleQueue = queue.SimpleQueue()
        client.subscribe_topic(topic, events.put)
        stop = Event(stop_name, client=client)
        remaining = {client.submit(run_point_task, group, topic, stop_name, connection.threads, pure=False,
                                   key=f"point-{'+'.join(job.name for job in group)}-{token}",
                                   retries=self.spec.retries): group
                     for group in jobs}
        running: dict[str, _Started] = {}
        last_report = 0.0
        while remaining and self._stop_signal is None:
            self._take_events(events, running, seen)
            for future in [f for f in remaining if f.done()]:
                self._finished(future, remaining.pop(future), running, durations, result)
                last_report = 0.0
            now = wallclock.perf_counter()
            if now - last_report >= self.report_every_s:
                last_report = now
                self._report(connection, running, durations, done, list(remaining.values()), result,
                             now - started)
            wallclock.sleep(self.poll_s)
        if self._stop_signal is not None:
            self.say(f"stopping {len(running)} running point(s) (signal {self._stop_signal}); "
                     "they will be redone on the next run")
            stop.set()
            try:
                wait_for(list(remaining), timeout=STOP_GRACE_S + 10.0)
            except TimeoutError:
                self.say("some points did not stop in time; closing the cluster stops them")
            self._take_events(events, running, seen)
            for future in [f for f in remaining if f.status == "finished"]:
                outcome = future.result()
                if outcome["status"] == "completed":   # finished while the others stopped
                    self._finished(future, remaining.pop(future), running, durations, result)

    def _take_events(self, events: queue.SimpleQueue, running: dict[str, _Started],
                     seen: dict[str, _Started]) -> None:
        while not events.empty():
            _, message = events.get()
            name = message["name"]
            if message["event"] == "started":
                if name in seen:
                    self.say(f"{name} started again on {message['worker']}")
                else:
                    self.say(f"started {name} on {message['worker']}")
                running[name] = seen[name] = _Started(wallclock.perf_counter(), message["worker"],
                                                      message["host"], int(message["pid"]))
            elif message["event"] == "progress":
                if name in running:
                    running[name].fraction = float(message["fraction"])
            elif message["event"] == "failed":
                running.pop(name, None)
                self.say(f"{name} failed on {message['worker']} ({message['reason']}); "
                         f"Dask retries it up to {self.spec.retries} time(s)")

    def _finished(self, future: Any, group: list[PointJob], running: dict[str, _Started],
                  durations: list[float], result: SweepResult) -> None:
        names = [job.name for job in group]
        for name in names:
            running.pop(name, None)
        log = Path(group[0].folder) / LOG_FILE
        if future.status == "finished":
            outcome = future.result()
            if outcome["status"] == "completed":
                durations.append(outcome["wall_s"])
                result.completed.extend(names)
                self.say(f"done {', '.join(names)} in {format_duration(outcome['wall_s'])} on {outcome['worker']}")
                return
            reason = f"{outcome['status']} on {outcome['worker']} without a stop of this sweep"
        else:
            reason = f"{type(future.exception()).__name__}: {future.exception()}"
        result.failed.extend(names)
        self.say(f"FAILED {', '.join(names)}: {reason}" + ("" if str(log) in reason else f"; see {log}"))

    def _report(self, connection: Connection, running: dict[str, _Started], durations: list[float],
                done: int, remaining: list[list[PointJob]], result: SweepResult, elapsed: float) -> None:
        live = connection.workers()
        for name, started in list(running.items()) if live is not None else ():
            if started.worker not in live:
                running.pop(name)
                self.say(f"worker {started.worker} lost while it ran {name}; Dask reruns it on another worker")
        workers = max(1, len(live or ()))
        now = wallclock.perf_counter()
        waiting = max(0, sum(map(len, remaining)) - len(running))
        processes = {r.pid: r for r in running.values()}   # a group of points on one DNS is one process
        eta = estimate_remaining(durations, [(now - r.since, r.fraction) for r in processes.values()],
                                 max(0, len(remaining) - len(processes)), workers)
        shown = [f"{name} {r.fraction:.0%}" for name, r in running.items() if r.fraction is not None]
        self.say(f"{done + len(result.completed)}/{len(self.sweep.points)} done, {len(running)} running"
                 f"{' (' + ', '.join(shown) + ')' if shown else ''}, {waiting} waiting, {len(result.failed)} "
                 f"failed on {workers} worker(s); elapsed {format_duration(elapsed)}, estimated time left "
                 f"{format_duration(eta)}")

    def _wait_for_points(self, seen: dict[str, _Started]) -> None:
        """Point processes this host started that still run (a stopped worker's): wait, then SIGKILL."""
        here = os.uname().nodename
        pids = [s.pid for s in seen.values() if s.host == here and _is_point_process(s.pid)]
        deadline = wallclock.perf_counter() + STOP_GRACE_S
        while pids and wallclock.perf_counter() < deadline:
            wallclock.sleep(0.2)
            pids = [pid for pid in pids if _is_point_process(pid)]
        for pid in pids:
            try:
                os.killpg(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass


def _is_point_process(pid: int) -> bool:
    """``pid`` runs ``turbswim_ros.cli.sweep point`` (not a zombie, not a reused pid)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        command = Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return False
    return state != "Z" and b"turbswim_ros.cli.sweep\0point" in command


__all__ = ["MARKER", "META_FILE", "SweepResult", "SweepRunner", "cache_lock", "ensure_flow", "estimate_remaining",
           "finish_point", "format_duration", "is_complete", "prepare_point", "run_point"]
