"""Running a sweep: every point in its own process and run folder, resumable, with progress.

Layout of a sweep folder (``<sweep.output>/<sweep.name>``)::

    sweep.yaml                 the sweep file as run (aggregate DIR reads it)
    points/<point name>/       one run folder per point, e.g. Vs1.00_B0.50_seed2
        point.yaml             the point's run file (engine sections; the graph takes it too)
        point.json             grid values, runner, measurement window, config hash
        run.mcap, params.yaml, arrivals.csv, q_history.npz, flow_diagnostics.csv
        summary.json, summary.md   made from the MCAP log (the measurement window's ⟨T⟩)
        worker.log             the point process's output
        completed.json         the completed marker, written last (atomically)

A point is done when its ``completed.json`` exists and names the same
config hash as the sweep file now gives; a folder without the marker is a
half-done point (interrupted, failed) and is removed and run again. A
completed point whose parameters changed is an error: its results would be
silently mixed with the new ones.

Parallelism: up to ``processes`` point processes at once, each started in its
own session, so a Ctrl-C at the terminal reaches the runner only; the runner
then sends SIGINT to every running point (they stop without writing the
marker), waits for them, and exits with status 130. A runner killed outright
(SIGKILL) forwards nothing; its points get a SIGINT from the kernel instead
(:mod:`turbswim_ros.lifetime`) and stop the same way. Spun-up flows are shared
through ``run.cache_dir``: the runner spins each distinct flow up once, under
an exclusive lock on the cache file, before any point starts, and the point
processes take the same lock, so no two processes ever spin up the same flow.
"""

from __future__ import annotations

import fcntl
import json
import os
import shutil
import signal
import subprocess
import sys
import time as wallclock
from contextlib import contextmanager
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping, Sequence, TextIO

from ..lifetime import PARENT_ENV, die_with_parent
from .grid import Point, Sweep

MARKER = "completed.json"
POINT_FILE = "point.yaml"
META_FILE = "point.json"
LOG_FILE = "worker.log"
STOP_GRACE_S = 30.0
BASE_PYTHONPATH = "TURBSWIM_SWEEP_BASE_PYTHONPATH"
"""The PYTHONPATH the runner was started with (point processes get the source tree in front)."""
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
    """Spin up (once, under :func:`cache_lock`) the cached flow a run file with ``flow_state: auto`` needs."""
    from ..core.engine import cached_flow_path, spin_up
    from ..core.run_file import RUN_PARAMETERS
    from ..core.params import resolve

    run = resolve(RUN_PARAMETERS, config.get("run") or {}, section="run").as_dict()
    if run["flow_state"] != "auto":
        return None
    flow_section = dict(config.get("flow") or {})
    path = cached_flow_path(flow_section, run)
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


def _write_json_atomic(path: Path, data: Mapping[str, Any]) -> None:
    partial = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    partial.write_text(json.dumps(data, indent=2, ensure_ascii=False) + "\n", encoding="utf-8")
    os.replace(partial, path)


def prepare_point(sweep: Sweep, point: Point) -> Path:
    """A fresh folder for ``point`` with its run file and meta data (a half-done one is removed)."""
    import yaml

    folder = sweep.point_folder(point)
    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir(parents=True)
    (folder / POINT_FILE).write_text(yaml.safe_dump(sweep.runner_config(point), sort_keys=False),
                                     encoding="utf-8")
    _write_json_atomic(folder / META_FILE, sweep.point_meta(point))
    return folder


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


def finish_point(folder: Path, log_path: Path, meta: Mapping[str, Any], wall_s: float) -> dict[str, Any]:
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
              "complete_log": bool(summary["complete"])}
    _write_json_atomic(folder / MARKER, marker)
    return marker


def run_point(folder: str | Path, *, python: str = sys.executable, out: TextIO = sys.stderr) -> int:
    """Run the point in ``folder`` (its ``point.yaml``/``point.json``) to completion; 0 when done.

    Engine runner: the in-process engine with :class:`~turbswim_ros.io.engine_log.EngineRecorder`
    (the same MCAP as ``train``). Graph runner: ``python -m turbswim_ros.cli.launch_graph
    --config point.yaml``, whose run folder is ``<point>/graph``. Either way the summary and the
    completed marker are written here, from the MCAP log. A SIGINT stops the run without a marker.
    """
    die_with_parent(signal.SIGINT)   # a runner killed outright stops its points like a Ctrl-C
    folder = Path(folder)
    meta = json.loads((folder / META_FILE).read_text(encoding="utf-8"))
    started = wallclock.perf_counter()
    from ..core.run_file import load_run_file

    config = load_run_file(folder / POINT_FILE).engine_config()
    say = lambda text: print(text, file=out, flush=True)  # noqa: E731
    try:
        ensure_flow(config, say)
        if meta["runner"] == "engine":
            log_path = _run_engine(folder, config, meta, out)
        else:
            log_path = _run_graph(folder, meta, python, out)
            if log_path is None:
                return 1
    except KeyboardInterrupt:
        say(f"point {meta['name']}: interrupted; no completed marker written")
        return INTERRUPTED
    marker = finish_point(folder, log_path, meta, wallclock.perf_counter() - started)
    say(f"point {meta['name']}: completed in {marker['wall_s']:.1f} s")
    return 0


def _run_engine(folder: Path, config: Mapping[str, Any], meta: Mapping[str, Any], out: TextIO) -> Path:
    from dataclasses import replace

    from ..core.engine import Engine
    from ..core.progress import ProgressPrinter
    from ..io.engine_log import EngineRecorder
    from ..io.log_policy import LoggingPolicy
    from ..io.run_folder import write_engine_run

    engine = Engine(config, progress=ProgressPrinter(stream=out),
                    messages=lambda text: print(text, file=out, flush=True))
    log_path = folder / "run.mcap"
    policy = replace(LoggingPolicy.for_engine(engine), swimmer_states_interval=meta["swimmer_state_interval"])
    with EngineRecorder(log_path, engine, policy=policy) as recorder:
        recorder.run(progress_every=5000)
    write_engine_run(folder, engine)
    return log_path


def _run_graph(folder: Path, meta: Mapping[str, Any], python: str, out: TextIO) -> Path | None:
    command = [python, "-m", "turbswim_ros.cli.launch_graph", "--config", str((folder / POINT_FILE).resolve()),
               "--shards", str(meta["graph_shards"])]
    # The graph's nodes import the built package (its generated turbswim_ros.msg): undo the
    # source-tree PYTHONPATH the runner gave this process, and start outside the source tree.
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
    except KeyboardInterrupt:   # a Ctrl-C reached launch_graph too (same process group); a SIGINT
        try:                    # for a dead runner did not, and the kill below stops its nodes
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


def _marker_wall(folder: Path) -> float:
    try:
        return float(json.loads((folder / MARKER).read_text(encoding="utf-8")).get("wall_s", 0.0))
    except (OSError, ValueError, TypeError):
        return 0.0


# ---------------------------------------------------------------------------- the runner
@dataclass
class _Running:
    point: Point
    folder: Path
    process: subprocess.Popen
    started: float
    log: TextIO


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


def estimate_remaining(durations: Sequence[float], running_elapsed: Sequence[float], pending: int,
                       processes: int) -> float:
    """Seconds left: pending points and the rest of the running ones at the mean point duration.

    NaN until a point has finished in this session (no duration to go by).
    """
    if not durations:
        return float("nan")
    mean = sum(durations) / len(durations)
    work = pending * mean + sum(max(mean - e, 0.05 * mean) for e in running_elapsed)
    return work / max(1, min(processes, pending + len(running_elapsed)))


class SweepRunner:
    """Runs the pending points of a :class:`Sweep` in parallel (see the module docstring)."""

    def __init__(self, sweep: Sweep, *, processes: int | None = None, python: str = sys.executable,
                 out: TextIO = sys.stderr, poll_s: float = 0.2, report_every_s: float = 10.0,
                 source_text: str | None = None) -> None:
        self.sweep = sweep
        self.processes = int(processes or sweep.settings["processes"])
        if self.processes < 1:
            raise ValueError("processes must be at least 1")
        self.python, self.out = python, out
        self.poll_s, self.report_every_s = poll_s, report_every_s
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

    def _child_env(self) -> dict[str, str]:
        env = dict(os.environ)
        threads = str(max(1, (os.cpu_count() or 1) // self.processes))
        for key in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
            env.setdefault(key, threads if key == "NUMBA_NUM_THREADS" else "1")
        root = str(Path(__file__).resolve().parents[2])
        env[PARENT_ENV] = str(os.getpid())   # points stop if the runner dies (turbswim_ros.lifetime)
        env[BASE_PYTHONPATH] = env.get("PYTHONPATH", "")
        env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
        return env

    def _start(self, point: Point) -> _Running:
        folder = prepare_point(self.sweep, point)
        log = open(folder / LOG_FILE, "w", encoding="utf-8")
        process = subprocess.Popen([self.python, "-m", "turbswim_ros.cli.sweep", "point", str(folder)],
                                   stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                   env=self._child_env(), start_new_session=True)
        return _Running(point, folder, process, wallclock.perf_counter(), log)

    def _on_signal(self, signum: int, frame: Any) -> None:
        self._stop_signal = signum

    def _stop_all(self, running: list[_Running]) -> None:
        for r in running:
            if r.process.poll() is None:
                try:
                    os.killpg(r.process.pid, signal.SIGINT)
                except ProcessLookupError:
                    pass
        deadline = wallclock.perf_counter() + STOP_GRACE_S
        for r in running:
            try:
                r.process.wait(timeout=max(0.1, deadline - wallclock.perf_counter()))
            except subprocess.TimeoutExpired:
                os.killpg(r.process.pid, signal.SIGKILL)
                r.process.wait()
            r.log.close()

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

    def run(self) -> SweepResult:
        """Run every pending point; Ctrl-C/SIGTERM stops the running ones cleanly (status 130).

        Only one runner may work on a sweep folder at a time (an exclusive lock
        on ``<sweep folder>/.runner.lock``); a second one raises RuntimeError.
        """
        self.sweep.folder.mkdir(parents=True, exist_ok=True)
        with open(self.sweep.folder / ".runner.lock", "a+") as lock:
            try:
                fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                raise RuntimeError(f"another sweep runner is working on {self.sweep.folder}") from None
            try:
                return self._run()
            finally:
                fcntl.flock(lock, fcntl.LOCK_UN)

    def _run(self) -> SweepResult:
        result = SweepResult()
        started = wallclock.perf_counter()
        done, pending = self.plan()
        result.skipped = [p.name for p in done]
        total = len(self.sweep.points)
        self._write_sweep_file()
        self.say(f"{total} points in {self.sweep.folder}: {len(done)} already done, {len(pending)} to run, "
                 f"{self.processes} at a time, runner {self.sweep.settings['runner']}")
        try:   # before the handlers: a Ctrl-C here stops at once (a partial flow is never renamed)
            if pending:
                self._spin_up_flows(pending)
        except KeyboardInterrupt:
            self.say("interrupted while spinning up the flow; nothing was run")
            result.interrupted, result.wall_s = True, wallclock.perf_counter() - started
            return result
        previous = {s: signal.signal(s, self._on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        running: list[_Running] = []
        durations = [_marker_wall(self.sweep.point_folder(p)) for p in done]   # resumed: the ETA starts informed
        durations = [d for d in durations if d > 0]
        try:
            queue = list(pending)
            last_report = 0.0
            while (queue or running) and self._stop_signal is None:
                while queue and len(running) < self.processes and self._stop_signal is None:
                    point = queue.pop(0)
                    running.append(self._start(point))
                    self.say(f"started {point.name}")
                for r in list(running):
                    status = r.process.poll()
                    if status is None:
                        continue
                    r.log.close()
                    running.remove(r)
                    elapsed = wallclock.perf_counter() - r.started
                    if status == 0 and is_complete(r.folder):
                        durations.append(elapsed)
                        result.completed.append(r.point.name)
                        self.say(f"done {r.point.name} in {format_duration(elapsed)}")
                    else:
                        result.failed.append(r.point.name)
                        self.say(f"FAILED {r.point.name} (exit status {status}); see {r.folder / LOG_FILE}")
                    last_report = 0.0
                now = wallclock.perf_counter()
                if now - last_report >= self.report_every_s:
                    last_report = now
                    eta = estimate_remaining(durations, [now - r.started for r in running], len(queue),
                                             self.processes)
                    finished = len(done) + len(result.completed)
                    self.say(f"{finished}/{total} done, {len(running)} running, {len(queue)} waiting, "
                             f"{len(result.failed)} failed; elapsed {format_duration(now - started)}, "
                             f"estimated time left {format_duration(eta)}")
                wallclock.sleep(self.poll_s)
        except KeyboardInterrupt:
            self._stop_signal = signal.SIGINT
        finally:
            if self._stop_signal is not None:
                self.say(f"stopping {len(running)} running point(s) (signal {self._stop_signal}); "
                         "they will be redone on the next run")
            self._stop_all(running)
            for signum, handler in previous.items():
                signal.signal(signum, handler)
        result.interrupted = self._stop_signal is not None
        result.wall_s = wallclock.perf_counter() - started
        self.say(f"{'interrupted' if result.interrupted else 'finished'}: {len(result.completed)} run, "
                 f"{len(result.skipped)} skipped, {len(result.failed)} failed in {format_duration(result.wall_s)}")
        return result

    def _spin_up_flows(self, points: Sequence[Point]) -> None:
        """Each distinct flow the points need, spun up once before they start."""
        seen: set[str] = set()
        for point in points:
            config = self.sweep.point_config(point)
            key = json.dumps([config.get("flow"), {k: config["run"].get(k) for k in
                                                   ("flow_state", "spinup_time", "spinup_average")}],
                             sort_keys=True, default=str)
            if key in seen:
                continue
            seen.add(key)
            path = ensure_flow(config, self.say)
            if path is not None:
                self.say(f"flow {path.name} ready")


__all__ = ["MARKER", "SweepResult", "SweepRunner", "cache_lock", "ensure_flow", "estimate_remaining",
           "finish_point", "format_duration", "is_complete", "prepare_point", "run_point"]
