"""Sweeps: a tiny grid runs, is interrupted and resumed without redoing work, and aggregates truthfully.

The tiny preset (config/sweep_tiny.yaml: 2 Ṽ_s × 2 B̃ × 2 seeds, 32², 100
swimmers, 8 τ_Ω per point) is run by the command line in a subprocess; a
SIGINT part-way must stop it with status 130, leaving the completed points'
markers untouched and the running ones without a marker; a second run must
redo only the unfinished points. The aggregated table must repeat exactly the
numbers of every point's summary.json, and its error bars must be the
standard error over seeds (checked on hand-made summaries with known values).
A point run twice with one seed must give the same summary (determinism).
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from processes import children, command_line, kill_and_list_survivors

from turbswim_ros.core.params import ParameterError
from turbswim_ros.sweep.aggregate import aggregate, group_points, read_point, seed_statistics
from turbswim_ros.sweep.grid import load_sweep, read_sweep_file
from turbswim_ros.sweep.runner import (MARKER, SweepRunner, estimate_remaining, is_complete, prepare_point,
                                       run_point)
from turbswim_ros.sweep.point import resummarize_point

REPO = Path(__file__).resolve().parents[1]
TINY = REPO / "config" / "sweep_tiny.yaml"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def tiny_data(tmp_path: Path, **sweep_overrides) -> dict:
    data = yaml.safe_load(TINY.read_text(encoding="utf-8"))
    data["sweep"].update(output=str(tmp_path / "runs"), cache_dir=str(tmp_path / "cache"), **sweep_overrides)
    return data


def write_sweep(tmp_path: Path, data: dict, name: str = "sweep.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


def sweep_command(*args: str) -> list[str]:
    return [sys.executable, "-m", "turbswim_ros.cli.sweep", *args]


def child_env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


def markers(sweep) -> dict[str, int]:
    return {p.name: (sweep.point_folder(p) / MARKER).stat().st_mtime_ns
            for p in sweep.points if (sweep.point_folder(p) / MARKER).is_file()}


def test_tiny_sweep_is_interrupted_resumed_and_aggregated(tmp_path):
    path = write_sweep(tmp_path, tiny_data(tmp_path))
    sweep = read_sweep_file(path)
    assert len(sweep.points) == 8, "the tiny grid is 2 Ṽ_s × 2 B̃ × 2 seeds"

    # 1. Start, let at least two points finish, interrupt with SIGINT (as Ctrl-C would).
    log1 = open(tmp_path / "first.log", "w")
    process = subprocess.Popen(sweep_command("run", str(path), "--processes", "2", "--report-every", "0.5"),
                               stdout=log1, stderr=subprocess.STDOUT, env=child_env(), cwd=tmp_path)
    deadline = time.monotonic() + 150
    while len(markers(sweep)) < 2 and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.1)
    assert process.poll() is None, "the sweep ended before it could be interrupted: " + \
        (tmp_path / "first.log").read_text()
    process.send_signal(signal.SIGINT)
    status = process.wait(timeout=60)
    log1.close()
    first_text = (tmp_path / "first.log").read_text()
    assert status == 130, f"an interrupted sweep must exit with 130, got {status}:\n{first_text}"
    done_first = markers(sweep)
    assert 2 <= len(done_first) < 8, f"interruption part-way: {len(done_first)} points done"
    time.sleep(1.0)
    assert markers(sweep) == done_first, \
        "point processes kept running after the runner stopped (a marker appeared or changed)"

    # 2. Resume: only the unfinished points run; finished markers are not rewritten.
    second = subprocess.run(sweep_command("run", str(path), "--report-every", "0.5"), capture_output=True,
                            text=True, env=child_env(), cwd=tmp_path, timeout=300)
    assert second.returncode == 0, second.stderr
    assert f"{len(done_first)} already done, {8 - len(done_first)} to run" in second.stderr, second.stderr
    done_second = markers(sweep)
    assert len(done_second) == 8, "after resuming, every point must be completed"
    for name, mtime in done_first.items():
        assert done_second[name] == mtime, f"resuming redid the finished point {name}"
    assert "estimated time left" in second.stderr and "running" in second.stderr

    # 3. Aggregation: the table repeats the summaries' numbers; the figure exists.
    result = aggregate(path)
    assert not result.missing and len(result.rows) == 8
    import csv

    with open(result.files["points_csv"], newline="") as handle:
        table = {row["name"]: row for row in csv.DictReader(handle)}
    for point in sweep.points:
        summary = json.loads((sweep.point_folder(point) / "summary.json").read_text())
        row = table[point.name]
        for column, value in (("smart_T", summary["smart"]["mean_T_over_tau"]),
                              ("naive_T", summary["naive"]["mean_T_over_tau"]),
                              ("ratio", summary["ratio_smart_over_naive"]),
                              ("smart_ci_low", summary["smart"]["ci95_over_tau"][0]),
                              ("naive_ci_high", summary["naive"]["ci95_over_tau"][1])):
            expected = "" if value is None else repr(float(value))
            assert row[column] == expected, f"table {column} of {point.name} differs from its summary.json"
        assert int(row["smart_arrivals"]) == summary["smart"]["arrivals"]
        assert int(row["naive_arrivals"]) == summary["naive"]["arrivals"]
        assert float(row["training_tau"]) == 4.0 and float(row["measurement_tau"]) == 4.0
        assert summary["steady_state_from_tau_omega"] == pytest.approx(4.0, rel=1e-9), \
            "⟨T⟩ must be measured over the measurement window, after training_tau"
    with open(result.files["table_csv"], newline="") as handle:
        groups = list(csv.DictReader(handle))
    assert len(groups) == 4 and all(g["seeds"] == "1 2" for g in groups)
    for g in groups:
        seeds = [r for r in result.rows if r.swim_speed_ratio == float(g["swim_speed_ratio"])
                 and r.reorientation_ratio == float(g["reorientation_ratio"])]
        values = [r.smart_T for r in seeds if math.isfinite(r.smart_T)]
        if values:
            assert float(g["smart_T"]) == pytest.approx(np.mean(values), rel=1e-12), \
                "a group's ⟨T⟩ must be the mean of its seeds' ⟨T⟩"
    figure = result.files["figure"]
    assert figure.read_bytes()[:8] == PNG_MAGIC and figure.stat().st_size > 10_000
    assert "| default | 0.5 | 1 | 1 2 |" in result.files["table_md"].read_text()

    # 4. A changed parameter must not be mixed with completed results.
    changed = tiny_data(tmp_path)
    changed["base"]["learning"]["epsilon"] = 0.5
    with pytest.raises(RuntimeError, match="other parameters"):
        SweepRunner(read_sweep_file(write_sweep(tmp_path, changed, "changed.yaml"))).plan()


def test_one_point_with_one_seed_gives_identical_summaries(tmp_path):
    summaries = []
    for copy in ("a", "b"):
        data = tiny_data(tmp_path / copy, seeds=[3], swim_speed_ratios=[1.0], reorientation_ratios=[0.5])
        data["sweep"]["cache_dir"] = str(tmp_path / "cache")   # the same spun-up flow
        sweep = load_sweep(data)
        folder = prepare_point(sweep, sweep.points[0])
        with open(folder / "worker.log", "w") as log:
            assert run_point(folder, out=log) == 0
        summary = json.loads((folder / "summary.json").read_text())
        summary.pop("file")   # the only field that names the folder
        summary.pop("recovery")   # counts the log's chunks, closed after run.mcap_flush_interval of wall time
        summaries.append((summary, (folder / "arrivals.csv").read_bytes()))
    assert summaries[0][1] == summaries[1][1], "same seed, same point: the arrivals must be identical"
    assert summaries[0][0] == summaries[1][0], "same seed, same point: the summaries must be identical"
    assert summaries[0][0]["smart"]["arrivals"] > 0
    (folder / "summary.json").write_text("{}")             # lost, or made by older report code
    again = resummarize_point(folder)
    again.pop("file")
    again.pop("recovery")
    assert json.loads(json.dumps(again)) == json.loads(json.dumps(summaries[1][0])), (
        "a summary made again from the log must equal the point's own")
    assert json.loads((folder / "summary.json").read_text())["smart"]["arrivals"] > 0


def _hand_made_point(points: Path, seed: int, smart: float, smart_half: float, naive: float,
                     naive_half: float, vs: float = 1.0, b: float = 0.5) -> None:
    name = f"Vs{vs:.2f}_B{b:.2f}_seed{seed}"
    folder = points / name
    folder.mkdir(parents=True)
    point = {"variant": "default", "swim_speed_ratio": vs, "reorientation_ratio": b, "seed": seed}
    (folder / "point.json").write_text(json.dumps({"point": point, "name": name, "runner": "engine",
                                                   "training_tau": 100.0, "measurement_tau": 50.0,
                                                   "steady_from": 2 / 3, "config_hash": "x"}))
    summary = {"smart": {"mean_T_over_tau": smart, "ci95_over_tau": [smart - smart_half, smart + smart_half],
                         "arrivals": 100 + seed},
               "naive": {"mean_T_over_tau": naive, "ci95_over_tau": [naive - naive_half, naive + naive_half],
                         "arrivals": 50 + seed},
               "ratio_smart_over_naive": smart / naive, "simulated_time_tau_omega": 150.0,
               "tau_omega": 0.5, "steady_state_from": 50.0}
    (folder / "summary.json").write_text(json.dumps(summary))
    (folder / MARKER).write_text(json.dumps({"wall_s": 10.0 * seed, "log": "run.mcap"}))


def test_error_bars_are_the_standard_error_over_seeds(tmp_path):
    sweep_folder = tmp_path / "hand"
    points = sweep_folder / "points"
    # smart ⟨T⟩ = 10, 12, 14 (mean 12, SE 2/√3); naive 20, 20, 26 (mean 22, SE 2).
    for seed, smart, sh, naive, nh in ((1, 10.0, 1.0, 20.0, 3.0), (2, 12.0, 2.0, 20.0, 0.0),
                                       (3, 14.0, 2.0, 26.0, 4.0)):
        _hand_made_point(points, seed, smart, sh, naive, nh)
    (points / "Vs1.00_B0.50_seed9").mkdir()   # half-done: no marker, must be ignored
    result = aggregate(sweep_folder, figures=False)
    assert len(result.rows) == 3, "a point folder without the completed marker must not be aggregated"
    (g,) = result.groups
    assert g.n_seeds == 3 and g.seeds == "1 2 3"
    assert g.smart_T == pytest.approx(12.0) and g.naive_T == pytest.approx(22.0)
    assert g.smart_T_se == pytest.approx(2.0 / math.sqrt(3.0)), "error bar = std of seed means / √n_seeds"
    assert g.naive_T_se == pytest.approx(2.0)
    assert g.smart_T_within == pytest.approx(1.0), "within-run half-width = sqrt(Σ h²)/n = 3/3"
    assert g.naive_T_within == pytest.approx(5.0 / 3.0)
    ratios = [10 / 20, 12 / 20, 14 / 26]
    assert g.ratio == pytest.approx(np.mean(ratios))
    from scipy import stats

    half = stats.t.ppf(0.975, 2) * np.std(ratios, ddof=1) / math.sqrt(3)
    assert (g.ratio_ci_low, g.ratio_ci_high) == pytest.approx((np.mean(ratios) - half, np.mean(ratios) + half))
    assert g.verdict == "smart faster", "a 95 % interval of the ratio below 1 means smart beats naive"
    assert g.smart_arrivals == 306 and g.naive_arrivals == 156 and g.wall_s == pytest.approx(20.0)
    # The figure is drawn from such a table too (no arrivals needed without an inset).
    from turbswim_ros.sweep.figure import sweep_figure

    png = sweep_figure(result.groups, None, tmp_path / "f.png")
    assert png.read_bytes()[:8] == PNG_MAGIC
    # Seeds that overlap 1 are 'not resolved'.
    again = group_points([read_point(points / f"Vs1.00_B0.50_seed{s}") for s in (1, 2)])
    assert again[0].n_seeds == 2
    assert seed_statistics([1.0, float("nan"), 3.0])["n"] == 2, "seeds without arrivals are left out"


def _with_estimators(folder: Path, km: tuple[float, float], ratio_interval: tuple[float, float], how: str) -> None:
    """Add a summary's censoring-aware ``estimators`` (Kaplan–Meier smart, naive; its ratio interval)."""
    summary = json.loads((folder / "summary.json").read_text())
    entry = {name: {"kaplan_meier": {"value_over_tau": v, "interval_over_tau": [0.9 * v, 1.1 * v]},
                    "rate_based": {"value_over_tau": 1.1 * v}} for name, v in zip(("smart", "naive"), km)}
    summary["estimators"] = {**entry, "ratios": {
        "kaplan_meier": {"value": km[0] / km[1], "interval": list(ratio_interval), "interval_method": how},
        "rate_based": {"value": km[0] / km[1]}}}
    (folder / "summary.json").write_text(json.dumps(summary))


def test_verdicts_rest_on_the_kaplan_meier_ratio_and_never_on_one_run_iid_interval(tmp_path):
    """Law: one seed gives a verdict only from its block bootstrap; seeds from the t-interval over seeds."""
    points = tmp_path / "one" / "points"
    _hand_made_point(points, 1, 10.0, 0.1, 20.0, 0.1)             # window-mean intervals far apart
    (row,) = group_points([read_point(points / "Vs1.00_B0.50_seed1")])
    assert row.verdict == "1 seed: no verdict", "a single run's i.i.d. interval must not give a verdict"
    _with_estimators(points / "Vs1.00_B0.50_seed1", (12.0, 24.0), (0.40, 0.60), "delta method")
    (row,) = group_points([read_point(points / "Vs1.00_B0.50_seed1")])
    assert row.verdict == "1 seed: no verdict" and row.ratio_km == pytest.approx(0.5)
    _with_estimators(points / "Vs1.00_B0.50_seed1", (12.0, 24.0), (0.40, 0.60), "block bootstrap (10 blocks)")
    (row,) = group_points([read_point(points / "Vs1.00_B0.50_seed1")])
    assert row.verdict == "smart faster (1 seed, block bootstrap)"
    points = tmp_path / "three" / "points"
    km = {1: (10.0, 10.0), 2: (12.0, 10.0), 3: (8.0, 10.0)}        # KM ratios 1.0, 1.2, 0.8
    for seed in km:
        _hand_made_point(points, seed, 10.0, 1.0, 20.0, 1.0)       # window-mean ratio 0.5 each
        _with_estimators(points / f"Vs1.00_B0.50_seed{seed}", km[seed], (0.0, 2.0), "block bootstrap")
    result = aggregate(tmp_path / "three", figures=False)
    (g,) = result.groups
    assert g.ratio == pytest.approx(0.5) and g.ratio_km == pytest.approx(1.0)
    assert g.smart_km_T == pytest.approx(10.0) and g.smart_km_T_se == pytest.approx(2.0 / math.sqrt(3.0))
    assert g.verdict == "not resolved" and g.verdict_basis.startswith("Kaplan–Meier ratio, t over 3 seeds"), \
        "the verdict follows the censoring-aware ratio, not the biased window mean"
    table = result.files["table_md"].read_text()
    assert "window mean" in table and "Kaplan–Meier" in table and "| 1.000 |" in table


def test_sweep_file_is_validated_with_parameter_names(tmp_path):
    data = tiny_data(tmp_path)
    for key, bad in (("runner", "docker"), ("processes", -1), ("seeds", [1.5]), ("n", 33),
                     ("swim_speed_ratios", [1.0, 1.0]), ("typo_key", 1)):
        broken = yaml.safe_load(yaml.safe_dump(data))
        broken["sweep"][key] = bad
        with pytest.raises(ParameterError, match=key):
            load_sweep(broken)
    broken = yaml.safe_load(yaml.safe_dump(data))
    broken["base"]["learning"]["epsilon"] = 2.0
    with pytest.raises(ParameterError, match="epsilon"):
        load_sweep(broken)
    broken["base"] = {"learning": {"nonsense": 1}}
    with pytest.raises(ParameterError, match="nonsense"):
        load_sweep(broken)
    sweep = load_sweep(data)
    config = sweep.point_config(sweep.points[0])
    assert config["run"]["duration"] == 8.0 and config["flow"]["n"] == 32
    assert sweep.steady_from == pytest.approx(0.5)
    assert not is_complete(sweep.point_folder(sweep.points[0]))


def test_concurrent_points_spin_the_shared_flow_up_once(tmp_path):
    data = tiny_data(tmp_path)
    sweep = load_sweep(data)
    config_file = tmp_path / "point.yaml"
    config_file.write_text(yaml.safe_dump(sweep.point_config(sweep.points[0])))
    code = ("import sys, yaml; from turbswim_ros.sweep.runner import ensure_flow; "
            "ensure_flow(yaml.safe_load(open(sys.argv[1])), lambda t: print(t, flush=True))")
    procs = [subprocess.Popen([sys.executable, "-c", code, str(config_file)], stdout=subprocess.PIPE,
                              text=True, env=child_env()) for _ in range(2)]
    outputs = [p.communicate(timeout=120)[0] for p in procs]
    assert all(p.returncode == 0 for p in procs)
    spins = sum(text.count("spinning up") for text in outputs)
    assert spins == 1, f"two concurrent points must share one spin-up, saw {spins}"
    assert len(list((tmp_path / "cache").glob("*.npz"))) == 1


def test_estimated_time_left():
    assert math.isnan(estimate_remaining([], [(1.0, None)], 3, 2)), "nothing finished, no progress: no estimate"
    # mean point 10 s; 4 waiting + one running for 4 s (6 s left) on 2 processes: (40 + 6)/2.
    assert estimate_remaining([8.0, 12.0], [(4.0, None)], 4, 2) == pytest.approx(23.0)
    # The same running point reporting 25 % after 4 s has 12 s left at its own rate: (40 + 12)/2.
    assert estimate_remaining([8.0, 12.0], [(4.0, 0.25)], 4, 2) == pytest.approx(26.0)
    # Nothing finished yet: the running points' projected durations (16 s, 20 s) stand in for the mean.
    assert estimate_remaining([], [(4.0, 0.25), (10.0, 0.5)], 2, 2) == pytest.approx((2 * 18.0 + 12.0 + 10.0) / 2)


def test_a_points_progress_file_is_what_the_run_reported(tmp_path):
    from turbswim_ros.core.progress import RunProgress
    from turbswim_ros.sweep.point import PROGRESS_FILE, ProgressFile, read_progress

    assert read_progress(tmp_path) is None, "no file yet"
    write = ProgressFile(tmp_path)
    write(RunProgress(step=10, time=float("nan"), start_time=0.0, tau_omega=float("nan"), duration=100.0,
                      arrivals=None))
    assert read_progress(tmp_path) is None, "τ_Ω not known yet: nothing written"
    write(RunProgress(step=500, time=3.5, start_time=1.5, tau_omega=0.5, duration=16.0, arrivals=None))
    assert read_progress(tmp_path) == {"fraction": 0.25, "simulated_tau": 4.0, "duration_tau": 16.0, "step": 500}
    (tmp_path / PROGRESS_FILE).write_text("{not json", encoding="utf-8")
    assert read_progress(tmp_path) is None, "an unreadable file is no progress, not an error"
    ProgressFile(tmp_path / "gone")(RunProgress(step=1, time=1.0, start_time=0.0, tau_omega=0.5, duration=4.0,
                                                arrivals=None))   # cannot write: the run goes on


@pytest.mark.skipif(not (REPO / ".ws" / "install" / "setup.bash").is_file(),
                    reason="the node graph needs the built package (make setup)")
def test_graph_runner_point_file_is_accepted_by_launch_graph(tmp_path):
    data = tiny_data(tmp_path, runner="graph", seeds=[1], swim_speed_ratios=[1.0], reorientation_ratios=[0.5])
    sweep = load_sweep(data)
    from turbswim_ros.sweep.runner import ensure_flow

    ensure_flow(sweep.point_config(sweep.points[0]))   # what the runner does before any point starts
    folder = prepare_point(sweep, sweep.points[0])
    config = yaml.safe_load((folder / "point.yaml").read_text())
    assert config["run"]["flow_state"].endswith(".npz"), "the graph needs the cached flow's path, not 'auto'"
    assert sweep.point_meta(sweep.points[0])["config_hash"] == \
        load_sweep(tiny_data(tmp_path, seeds=[1], swim_speed_ratios=[1.0], reorientation_ratios=[0.5])
                   ).point_meta(sweep.points[0])["config_hash"], "engine and graph runs of a point are the same run"
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    dry = subprocess.run([str(REPO / "tools" / "env.sh"), "python", "-m", "turbswim_ros.cli.launch_graph",
                          "--config", str(folder / "point.yaml"), "--dry-run"],
                         capture_output=True, text=True, cwd=folder, env=env, timeout=120)
    assert dry.returncode == 0, "launch_graph refused the graph runner's point file:\n" + dry.stdout + dry.stderr
    assert (folder / "graph" / "params.yaml").is_file(), "the graph's run folder must be <point>/graph"


def test_a_second_runner_on_the_same_sweep_is_refused(tmp_path):
    import fcntl

    sweep = load_sweep(tiny_data(tmp_path))
    sweep.folder.mkdir(parents=True)
    with open(sweep.folder / ".runner.lock", "a+") as held:
        fcntl.flock(held, fcntl.LOCK_EX)
        with pytest.raises(RuntimeError, match="another sweep runner"):
            SweepRunner(sweep).run()
    assert not sweep.points_folder.exists(), "a refused runner must not touch the points"


def test_swimmer_threads_beyond_a_points_pool_are_refused_before_any_point_starts(tmp_path):
    """A point's numba pool is its task's share of the cores: run.swimmer_threads above it is a
    ParameterError naming the parameter and the range, before any point runs."""
    data = tiny_data(tmp_path)
    data["base"].setdefault("run", {})["swimmer_threads"] = 200
    sweep = load_sweep(data)
    with pytest.raises(ParameterError, match=r"'run.swimmer_threads' = 200 is invalid: allowed an integer in \[1, "):
        SweepRunner(sweep).run()
    assert not any(is_complete(sweep.point_folder(p)) for p in sweep.points)


def test_points_stop_when_the_runner_is_killed(tmp_path):
    """SIGKILL of `sweep run` forwards nothing; its Dask workers and point processes must still stop.

    Law: no point outlives its runner (the embedded cluster's workers exit with the runner,
    each point asks for SIGINT on its worker's death), and an interrupted point has no marker.
    """
    data = tiny_data(tmp_path, seeds=[1], swim_speed_ratios=[1.0], reorientation_ratios=[0.5],
                     training_tau=5000.0, processes=1)
    path = write_sweep(tmp_path, data)
    sweep = read_sweep_file(path)
    log = open(tmp_path / "run.log", "w")
    process = subprocess.Popen(sweep_command("run", str(path), "--report-every", "0.5"),
                               stdout=log, stderr=subprocess.STDOUT, env=child_env(), cwd=tmp_path)
    deadline = time.monotonic() + 120
    workers: list[int] = []
    while time.monotonic() < deadline and not workers and process.poll() is None:
        time.sleep(0.2)
        tree = children(process.pid)                      # Dask workers, then their point processes
        tree += [pid for worker in tree for pid in children(worker)]
        workers = tree if any(" point " in command_line(pid) for pid in tree) else []
    assert workers, "no point process started:\n" + (tmp_path / "run.log").read_text()
    time.sleep(2.0)                                       # the point is computing
    left = kill_and_list_survivors(process, workers)
    log.close()
    assert not left, f"point processes {left} outlived their killed runner by 40 s"
    assert not markers(sweep), "an interrupted point must not be marked completed"

