"""Sweeps on Dask distributed: workers lost, drivers killed, clusters reached by address.

Laws checked, on a grid of 16² flows with 20 swimmers and 4 τ_Ω per point:

- a point's results do not depend on the worker that ran it, nor on the
  number of workers: its arrivals, Q history and summary are bitwise those of
  the point run serially in this process;
- a point whose worker is SIGKILLed mid-point completes on another worker
  (Dask reruns the task; the half-done folder is cleaned first);
- a driver stopped by SIGTERM exits with 130 and one killed by SIGKILL leaves
  nothing running (no Dask worker, no point process); started again, it
  resumes without redoing completed points;
- a sweep runs on a scheduler and two workers started as separate processes
  (``python -m distributed.cli.dask_scheduler`` / ``dask_worker``) on the
  loopback, given by address;
- ``--cluster slurm`` without dask-jobqueue stops at start-up naming the
  package and the pip command.
"""

from __future__ import annotations

import importlib.util
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import yaml
from processes import alive, children, command_line
from sweep_points import point_results, run_serially

from turbswim_ros.sweep.cluster import ClusterSpec
from turbswim_ros.sweep.grid import load_sweep, read_sweep_file
from turbswim_ros.sweep.point import MARKER
from turbswim_ros.sweep.runner import SweepRunner

REPO = Path(__file__).resolve().parents[1]
TINY = REPO / "config" / "sweep_tiny.yaml"


def grid_data(tmp: Path, cache: Path, **overrides) -> dict:
    """The tiny preset shrunk: 16², 20 swimmers, 4 + 4 τ_Ω, one Ṽ_s and B̃, seeds 1 and 2."""
    data = yaml.safe_load(TINY.read_text(encoding="utf-8"))
    data["sweep"].update(name="dask", output=str(tmp / "runs"), cache_dir=str(cache), n=16, num_swimmers=20,
                         swim_speed_ratios=[1.0], reorientation_ratios=[0.5], seeds=[1, 2],
                         training_tau=4.0, measurement_tau=4.0, diagnostics_interval=50)
    data["sweep"].update(overrides)
    data["base"]["run"].update(spinup_time=2.0, spinup_average=1.0)
    return data


def write(tmp: Path, data: dict) -> Path:
    tmp.mkdir(parents=True, exist_ok=True)
    path = tmp / "sweep.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


def child_env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


def markers(sweep) -> dict[str, int]:
    return {p.name: (sweep.point_folder(p) / MARKER).stat().st_mtime_ns
            for p in sweep.points if (sweep.point_folder(p) / MARKER).is_file()}


def computing(folder: Path) -> bool:
    """The point's engine is running: its log is open, its marker not yet written."""
    return (folder / "run.mcap").is_file() and not (folder / MARKER).is_file()


def point_processes_of(points_folder: Path) -> set[int]:
    """Every live process whose command line names a folder under ``points_folder``."""
    return {int(p.name) for p in Path("/proc").glob("[0-9]*")
            if str(points_folder) in command_line(int(p.name)) and alive(int(p.name))}


def descendants(pid: int) -> set[int]:
    found, todo = set(), [pid]
    while todo:
        for child in children(todo.pop()):
            if child not in found:
                found.add(child)
                todo.append(child)
    return found


@pytest.fixture(scope="module")
def cache(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("flow_cache")


@pytest.fixture(scope="module")
def serial(tmp_path_factory, cache) -> dict[str, dict[str, object]]:
    """Every point of the grid run serially, in this process (the reference)."""
    return run_serially(load_sweep(grid_data(tmp_path_factory.mktemp("serial"), cache)))


def test_a_point_whose_worker_is_killed_completes_on_another_bitwise(tmp_path, cache, serial):
    from distributed import Client, LocalCluster

    data = grid_data(tmp_path, cache)
    sweep = load_sweep(data)
    victim = sweep.points[0]
    half_done = sweep.point_folder(sweep.points[1])
    half_done.mkdir(parents=True)
    (half_done / "stale.txt").write_text("a half-done attempt without a marker")
    killed: dict[str, object] = {}

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=":0") as cluster, Client(cluster) as client:
        def kill_the_victims_worker() -> None:
            deadline = time.monotonic() + 120
            while time.monotonic() < deadline:
                owner = [w for w, keys in client.processing().items() if any(victim.name in k for k in keys)]
                if owner and computing(sweep.point_folder(victim)):
                    address = owner[0]
                    pid = client.run(os.getpid, workers=[address])[address]
                    killed.update(address=address, pid=pid, points=list(client.processing()[address]))
                    os.kill(pid, signal.SIGKILL)
                    return
                time.sleep(0.05)

        killer = threading.Thread(target=kill_the_victims_worker, daemon=True)
        killer.start()
        result = SweepRunner(sweep, cluster=ClusterSpec(cluster="scheduler", scheduler=cluster.scheduler_address),
                             report_every_s=1.0).run()
        killer.join(timeout=5)
    assert killed, "the victim's worker was never seen computing the point"
    assert result.status == 0 and sorted(result.completed) == sorted(p.name for p in sweep.points), result
    marker = json.loads((sweep.point_folder(victim) / MARKER).read_text())
    assert marker["worker"] != killed["address"], "the killed worker cannot have completed the point"
    assert not (half_done / "stale.txt").exists(), "a half-done folder must be cleaned before a point reruns"
    for point in sweep.points:
        assert point_results(sweep.point_folder(point)) == serial[point.name], \
            f"{point.name}: a point's results must not depend on the worker that ran it"


def test_a_stopped_or_killed_driver_leaves_nothing_and_resumes(tmp_path, cache):
    data = grid_data(tmp_path, cache, processes=1, training_tau=16.0)   # long enough to be stopped mid-run
    path = write(tmp_path, data)
    sweep = read_sweep_file(path)
    command = [sys.executable, "-m", "turbswim_ros.cli.sweep", "run", str(path), "--report-every", "0.5",
               "--no-aggregate"]

    def start(name: str):
        log = open(tmp_path / f"{name}.log", "w")
        return subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT, env=child_env(), cwd=tmp_path), log

    def watch(process, until) -> set[int]:
        """Descendants (Dask workers, point processes) seen until ``until()`` holds."""
        seen: set[int] = set()
        deadline = time.monotonic() + 150
        while not until() and process.poll() is None and time.monotonic() < deadline:
            seen |= descendants(process.pid)
            time.sleep(0.1)
        seen |= descendants(process.pid)
        assert process.poll() is None, "the sweep ended before it could be stopped"
        return seen

    def survivors(pids: set[int], grace: float = 40.0) -> list[str]:
        deadline = time.monotonic() + grace
        while time.monotonic() < deadline and any(alive(pid) for pid in pids):
            time.sleep(0.2)
        left = [f"{pid}: {command_line(pid)}" for pid in pids if alive(pid)]
        for pid in pids:
            if alive(pid):
                os.kill(pid, signal.SIGKILL)
        return left

    def a_point_computes() -> bool:
        return any(computing(sweep.point_folder(p)) for p in sweep.points)

    # 1. SIGTERM while a point computes: status 130, no process left, no marker.
    process, log = start("first")
    seen = watch(process, a_point_computes)
    assert any(" point " in command_line(pid) for pid in seen), "no point process was seen"
    process.send_signal(signal.SIGTERM)
    status = process.wait(timeout=90)
    log.close()
    first = (tmp_path / "first.log").read_text()
    assert status == 130, f"a driver stopped by SIGTERM must exit with 130, got {status}:\n{first}"
    left = survivors(seen | point_processes_of(sweep.points_folder), grace=20.0)
    assert not left, f"processes outlived their driver stopped by SIGTERM: {left}"
    assert not markers(sweep), "an interrupted point must not be marked completed"
    assert "dashboard" in first, "the dashboard's address (or why it is off) must be printed"

    # 2. Again; SIGKILL once a point is done and the next computes: nothing survives.
    process, log = start("second")
    seen = watch(process, lambda: len(markers(sweep)) >= 1 and a_point_computes())
    done = markers(sweep)
    process.kill()
    process.wait()
    log.close()
    left = survivors(seen | point_processes_of(sweep.points_folder))
    assert not left, f"processes outlived their SIGKILLed driver by 40 s: {left}"
    assert markers(sweep) == done, "a point completed after its driver was killed"

    # 3. Resume: only the points without a marker run; the done ones are not redone.
    third = subprocess.run(command, capture_output=True, text=True, env=child_env(), cwd=tmp_path, timeout=300)
    assert third.returncode == 0, third.stderr
    assert f"{len(done)} already done, {2 - len(done)} to run" in third.stderr, third.stderr
    final = markers(sweep)
    assert len(final) == 2, "after resuming, every point must be completed"
    assert all(final[name] == mtime for name, mtime in done.items()), "resuming redid a completed point"
    assert "done, " in third.stderr and "running" in third.stderr and "failed" in third.stderr
    assert "estimated time left" in third.stderr


def test_a_sweep_runs_on_a_scheduler_and_workers_started_by_address(tmp_path, cache, serial):
    scheduler_file = tmp_path / "scheduler.json"
    cli = [sys.executable, "-m"]
    started = [subprocess.Popen(cli + ["distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", "0",
                                       "--no-dashboard", "--scheduler-file", str(scheduler_file)],
                                env=child_env(), cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        deadline = time.monotonic() + 60
        while not scheduler_file.is_file() and time.monotonic() < deadline:
            time.sleep(0.1)
        address = json.loads(scheduler_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        for _ in range(2):
            started.append(subprocess.Popen(cli + ["distributed.cli.dask_worker", address, "--nthreads", "1",
                                                   "--no-dashboard", "--host", "127.0.0.1"],
                                            env=child_env(), cwd=tmp_path, stdout=subprocess.DEVNULL,
                                            stderr=subprocess.DEVNULL))
        path = write(tmp_path, grid_data(tmp_path, cache))
        run = subprocess.run([sys.executable, "-m", "turbswim_ros.cli.sweep", "run", str(path), "--scheduler",
                              address, "--report-every", "1", "--no-aggregate"],
                             capture_output=True, text=True, env=child_env(), cwd=tmp_path, timeout=240)
    finally:
        for process in started:
            process.terminate()
        for process in started:
            try:
                process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                process.kill()
    assert run.returncode == 0, run.stderr
    assert f"running on scheduler {address}" in run.stderr
    sweep = read_sweep_file(path)
    for point in sweep.points:
        marker = json.loads((sweep.point_folder(point) / MARKER).read_text())
        assert marker["worker"].startswith("tcp://127.0.0.1:"), "points must run on the cluster's workers"
        assert point_results(sweep.point_folder(point)) == serial[point.name], \
            f"{point.name}: results must not depend on the cluster or the number of workers"


@pytest.mark.skipif(importlib.util.find_spec("dask_jobqueue") is not None,
                    reason="dask-jobqueue is installed: the missing-package error cannot be shown")
def test_slurm_without_dask_jobqueue_names_the_package_and_the_pip_command(tmp_path, capsys):
    from turbswim_ros.cli.sweep import main

    path = write(tmp_path, grid_data(tmp_path, tmp_path / "cache"))
    assert main(["run", str(path), "--cluster", "slurm", "--queue", "short"]) == 2
    error = capsys.readouterr().err
    assert "dask-jobqueue" in error and "pip install dask-jobqueue" in error, error
    assert not (tmp_path / "runs" / "dask" / "points").exists(), "nothing may run without a cluster"


def test_cluster_options_are_rejected_by_name(tmp_path, capsys):
    from turbswim_ros.cli.sweep import main

    path = write(tmp_path, grid_data(tmp_path, tmp_path / "cache"))
    for argv, name in ((["--cores", "0"], "cores"), (["--cluster", "kubernetes"], "cluster"),
                       (["--cluster", "scheduler"], "scheduler"), (["--processes", "-1"], "processes")):
        assert main(["run", str(path), *argv]) == 2, argv
        assert f"'{name}'" in capsys.readouterr().err, f"{argv} must be refused naming '{name}'"


def _worker_housekeeping(dask_worker) -> dict:
    calls = dask_worker.periodic_callbacks
    return {"tick ms": calls["tick"].callback_time, "system monitor ms": calls["monitor"].callback_time,
            "profiler": "profile" in calls, "memory monitor ms": calls["memory_monitor"].callback_time}


def _scheduler_housekeeping(dask_scheduler) -> dict:
    calls = dask_scheduler.periodic_callbacks
    return {"tick ms": calls["tick"].callback_time, "system monitor ms": calls["monitor"].callback_time,
            "stealing": "stealing" in dask_scheduler.extensions}


def test_the_embedded_cluster_runs_its_housekeeping_slowly():
    """The LocalCluster a sweep starts has SWEEP_DASK_CONFIG in its scheduler and its worker processes.

    Dask's watchdog (20 ms), profiler (10 ms) and monitors took 7-13 % of a
    core from the points beside an idle two-worker cluster (bench/sweep_cluster.py);
    what counts is the running callbacks, not the config echoed back.
    """
    from turbswim_ros.sweep.cluster import connect

    with connect(ClusterSpec(processes=2), points=2) as connection:
        workers = connection.client.run(_worker_housekeeping)
        scheduler = connection.client.run_on_scheduler(_scheduler_housekeeping)
    assert len(workers) == 2, workers
    for address, seen in workers.items():
        assert seen == {"tick ms": 1000, "system monitor ms": 5000, "profiler": False,
                        "memory monitor ms": 1000}, (address, seen)
    assert scheduler == {"tick ms": 1000, "system monitor ms": 5000, "stealing": False}, scheduler


def test_the_documented_environment_of_a_cluster_you_start_is_the_sweeps():
    """docs/distributed.md's ``export DASK_...`` lines set exactly SWEEP_DASK_CONFIG, as Dask reads them."""
    import re

    import dask

    from turbswim_ros.sweep.cluster import SWEEP_DASK_CONFIG

    text = (REPO / "docs" / "distributed.md").read_text(encoding="utf-8")
    exported = dict(re.findall(r"\b(DASK_[A-Z_]+)=(\S+)", text))
    assert exported, "docs/distributed.md exports no DASK_ variable"
    seen = dask.config.collect_env(exported)   # Dask's own reading of DASK_ variables
    read = {k: dask.config.get(k, config=seen) for k in SWEEP_DASK_CONFIG}
    assert read == SWEEP_DASK_CONFIG, read
    assert len(exported) == len(SWEEP_DASK_CONFIG), sorted(exported)
