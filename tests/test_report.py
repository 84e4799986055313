"""The report from an MCAP log alone: every figure, a summary equal to the statistics, damaged files.

A short 2D engine run (32², 200 + 200 swimmers, 300 iterations) is recorded
with :class:`~turbswim_ros.io.engine_log.EngineRecorder` in small chunks; the
report command must draw every figure from the file, and its ⟨T⟩, intervals,
arrival counts, ratio and control map must equal a direct computation with
:mod:`turbswim_ros.core.statistics` on the engine's own arrival log. Truncated
and corrupted copies give a message saying what was recovered and a report of
the readable part (whose arrivals are exactly the engine's, minus the lost
ones); files that are not MCAP, or not ours, are refused with exit status 2.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from turbswim_ros import topics

from turbswim_ros.cli.report import main as report_main
from turbswim_ros.core.engine import Engine
from turbswim_ros.core.statistics import MASTER, NAIVE
from turbswim_ros.io.engine_log import EngineRecorder
from turbswim_ros.report import RefusedFile, load_run
from turbswim_ros.report.figures import FIGURE_FILES
from turbswim_ros.report.summary import summarize

REPO = Path(__file__).resolve().parents[1]
STEPS = 300
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    folder = tmp_path_factory.mktemp("report")
    path = folder / "run.mcap"
    engine = Engine({
        "run": {"seed": 7, "diagnostics_interval": 20},
        "flow": {"dimension": 2, "n": 32, "dt_max": 0.02},
        "swimmers": {"num_swimmers": 200, "release_distance": 0.15, "target_radius": 0.04},
        "learning": {"epsilon": 0.1, "learning_rate": 0.1},
        "graph": {"swimmer_states_interval": 10, "snapshot_interval": 50},
    })
    with EngineRecorder(path, engine, chunk_size=1 << 14) as recorder:
        recorder.run(steps=STEPS)
    return {"path": path, "engine": engine, "folder": folder}


@pytest.fixture(scope="module")
def report(recorded):
    out = recorded["folder"] / "report"
    code = report_main([str(recorded["path"]), "--out", str(out), "--delta", "10", "--steady-from", "0.5",
                        "--quiet"])
    return {"code": code, "out": out, "summary": json.loads((out / "summary.json").read_text())}


def student_t_interval_95(T: np.ndarray) -> tuple[float, float, float]:
    """(⟨T⟩, low, high) written out here, not through the summary's own ``mean_with_confidence``:
    ⟨T⟩ ± t_{0.975, n-1} · s / √n with s² = Σ (T - ⟨T⟩)² / (n - 1)."""
    n = T.size
    mean = T.sum() / n
    s = np.sqrt(((T - mean) ** 2).sum() / (n - 1))
    half = stats.t.ppf(0.975, n - 1) * s / np.sqrt(n)
    return float(mean), float(mean - half), float(mean + half)


def png_pixels(path: Path) -> np.ndarray:
    from matplotlib.image import imread

    return imread(path)


def test_report_contains_every_figure_as_a_real_png(report):
    assert report["code"] == 0
    for name, file in FIGURE_FILES.items():
        path = report["out"] / file
        assert path.is_file(), f"figure {name} missing from the report"
        assert path.read_bytes()[:8] == PNG_MAGIC, f"{file} is not a PNG file"
        pixels = png_pixels(path)
        assert pixels.shape[0] >= 400 and pixels.shape[1] >= 700, f"{file} is too small to read"
        rgb = pixels[..., :3].reshape(-1, 3)
        packed = (rgb * 255).astype(np.uint32) @ np.array([1 << 16, 1 << 8, 1], dtype=np.uint32)
        colours = np.unique(packed).size
        assert rgb.std() > 0.05 and colours > 100, f"{file} has no drawing in it (blank or flat)"
        assert (rgb.mean(axis=1) < 0.99).mean() > 0.05, f"{file} is almost empty white"
    assert report["summary"]["figures"] == {k: v for k, v in FIGURE_FILES.items()}
    assert report["summary"]["figures_skipped"] == {}
    assert (report["out"] / "summary.md").read_text(encoding="utf-8").startswith("# Run report")


def test_summary_numbers_equal_the_statistics_of_the_engine_arrivals(recorded, report):
    engine, summary = recorded["engine"], report["summary"]
    assert summary["complete"] and summary["tau_omega"] == engine.tau_omega
    start, end = engine.start_time, engine.flow.time
    t_start = summary["steady_state_from"]
    assert abs(t_start - (start + 0.5 * (end - start))) < 1e-8, \
        "the steady window starts half-way through the logged run"
    log = engine.arrivals
    means = {}
    for name, code in (("smart", MASTER), ("naive", NAIVE)):
        mask = (log.population == code) & (log.arrival_time >= t_start)
        T = log.travel_time[mask]
        mean, low, high = student_t_interval_95(T)
        row = summary[name]
        assert row["arrivals"] == T.size > 10, f"{name}: number of arrivals in the steady window"
        assert row["arrivals_total"] == int((log.population == code).sum())
        assert row["mean_T"] == pytest.approx(mean, rel=1e-14), f"{name}: ⟨T⟩ = mean travel time"
        assert row["ci95"] == pytest.approx([low, high], rel=1e-14), f"{name}: Student-t 95 % interval"
        assert row["mean_T_over_tau"] == pytest.approx(mean / engine.tau_omega, rel=1e-14)
        means[name] = mean
    assert summary["ratio_smart_over_naive"] == pytest.approx(means["smart"] / means["naive"], rel=1e-14)
    cmap = summary["control_map"]
    assert cmap["actions"] == engine.learner.control_map().tolist(), "final control map = argmax_a Q"
    assert [row["action"] for row in cmap["table"]] == \
        [engine.state_space.action_labels[a] for a in engine.learner.control_map()]
    assert cmap["state_labels"] == engine.state_space.state_labels
    assert summary["counts"]["arrivals"] == len(log)
    assert summary["flow"]["samples"] == STEPS // 20, "diagnostics of iterations 0, 20, ... < N"
    markdown = (report["out"] / "summary.md").read_text(encoding="utf-8")
    assert f"{means['smart'] / engine.tau_omega:.3f}" in markdown, "Markdown shows ⟨T⟩ smart in τ_Ω"
    assert f"{means['smart'] / means['naive']:.3f}" in markdown, "Markdown shows the ratio"
    assert "\\|ω\\|≤ω0" in markdown, "state labels with '|' are escaped in Markdown tables"


def test_run_data_holds_the_logged_arrays(recorded):
    run = load_run(recorded["path"])
    engine = recorded["engine"]
    assert run.complete and run.dimension == 2
    times, maps = run.control_maps()
    assert maps.shape == (times.size, 12) and run.q_values.shape[1:] == (12, 4)
    np.testing.assert_array_equal(run.q_values[-1], engine.learner.q)
    assert run.spectra.shape == (STEPS // 20, run.wavenumber.size), "iterations 0, 20, ... < N"
    assert len(run.swimmer_states) == STEPS // 10 and len(run.vorticity) == STEPS // 50
    np.testing.assert_array_equal(run.arrivals.arrival_time, engine.arrivals.arrival_time)


def cut(source: Path, size: int, folder: Path, name: str) -> Path:
    target = folder / name
    target.write_bytes(source.read_bytes()[:size])
    return target


def assert_prefix(run_arrivals, engine_arrivals, what: str) -> int:
    got = run_arrivals.to_arrays()
    want = engine_arrivals.to_arrays()
    m = got["swimmer_id"].size
    for key in got:
        np.testing.assert_array_equal(got[key], want[key][:m], err_msg=f"{what}: recovered arrivals "
                                      "must be exactly the first ones of the run")
    return m


@pytest.mark.parametrize("fraction", [0.2, 0.55, 0.9, "minus_tail"])
def test_a_truncated_log_reports_what_it_recovered(recorded, tmp_path, fraction):
    size = os.path.getsize(recorded["path"])
    keep = size - 40 if fraction == "minus_tail" else int(fraction * size)
    path = cut(recorded["path"], keep, tmp_path, "cut.mcap")
    run = load_run(path)
    engine = recorded["engine"]
    m = assert_prefix(run.arrivals, engine.arrivals, f"cut at {keep} of {size} bytes")
    summary = summarize(run)
    assert summary["recovery"] == run.recovery_message
    if fraction == "minus_tail":       # only the summary section is cut: no message is lost
        assert run.complete and m == len(engine.arrivals), "all data precede the summary section"
        assert "summary section missing or cut" in run.recovery_message, run.recovery_message
        return
    assert not run.complete and summary["complete"] is False, "a cut file is not complete"
    assert "recovered" in run.recovery_message and "cut at byte" in run.recovery_message, \
        f"the message says what was recovered and where the file ends: {run.recovery_message}"
    assert 0 < m < len(engine.arrivals), "the readable part holds some, not all, arrivals"
    assert summary["counts"]["arrivals"] == m
    assert summary["end_time"] <= engine.flow.time + 1e-9


def test_a_truncated_log_still_gives_a_report_and_says_so(recorded, tmp_path, capsys):
    path = cut(recorded["path"], int(0.6 * os.path.getsize(recorded["path"])), tmp_path, "cut.mcap")
    out = tmp_path / "report"
    assert report_main([str(path), "--out", str(out), "--quiet"]) == 0, "a report from the readable part"
    err = capsys.readouterr().err
    assert "damaged log" in err and "recovered" in err, "the command says the file is damaged"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is False
    assert "Damaged log" in (out / "summary.md").read_text(encoding="utf-8")
    for file in summary["figures"].values():
        assert (out / file).read_bytes()[:8] == PNG_MAGIC


def test_a_corrupted_chunk_is_skipped_and_the_rest_reported(recorded, tmp_path, capsys):
    from mcap.reader import make_reader

    with open(recorded["path"], "rb") as handle:
        summary = make_reader(handle).get_summary()
    chunks = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    assert len(chunks) > 6, "the test log must have several chunks"
    arrivals = {cid for cid, ch in summary.channels.items() if ch.topic == topics.ARRIVALS}
    with_arrivals = [c for c in chunks if arrivals & set(c.message_index_offsets)]
    assert len(with_arrivals) > 2, "the test log must spread arrivals over several chunks"
    victim = with_arrivals[len(with_arrivals) // 2]
    data = bytearray(recorded["path"].read_bytes())
    middle = victim.chunk_start_offset + victim.chunk_length // 2
    for k in range(16):
        data[middle + k] ^= 0xFF
    path = tmp_path / "corrupt.mcap"
    path.write_bytes(bytes(data))
    run = load_run(path)
    assert not run.complete and "damaged region" in run.recovery_message, run.recovery_message
    assert str(victim.chunk_start_offset) in run.recovery_message, "the message locates the damage"
    engine = recorded["engine"]
    got = list(zip(run.arrivals.swimmer_id.tolist(), run.arrivals.arrival_time.tolist()))
    want = list(zip(engine.arrivals.swimmer_id.tolist(), engine.arrivals.arrival_time.tolist()))
    assert len(got) < len(want), "the damaged chunk's arrivals are lost"
    head = next(k for k in range(len(got) + 1) if k == len(got) or got[k] != want[k])
    tail = len(got) - head
    assert got[head:] == want[len(want) - tail:], \
        "the recovered arrivals are the run's with one contiguous block (one chunk) missing"
    lost_times = [a[1] for a in want[head:len(want) - tail]]
    assert victim.message_start_time <= round(min(lost_times) * 1e9) and \
        round(max(lost_times) * 1e9) <= victim.message_end_time, "the lost arrivals are the damaged chunk's"
    out = tmp_path / "report"
    assert report_main([str(path), "--out", str(out), "--quiet"]) == 0
    assert "damaged" in capsys.readouterr().err
    assert len(json.loads((out / "summary.json").read_text())["figures"]) == len(FIGURE_FILES)


def test_a_file_cut_inside_its_header_is_refused(recorded, tmp_path, capsys):
    path = cut(recorded["path"], 30, tmp_path, "stub.mcap")
    assert report_main([str(path), "--out", str(tmp_path / "r")]) == 2
    assert "refused" in capsys.readouterr().err
    with pytest.raises(RefusedFile):
        load_run(path)


@pytest.mark.parametrize("content", [b"", b"time,arrival\n1,2\n" * 10, b"\x89PNG\r\n\x1a\n" + bytes(64)])
def test_a_file_that_is_not_mcap_is_refused(tmp_path, capsys, content):
    path = tmp_path / "not.mcap"
    path.write_bytes(content)
    assert report_main([str(path), "--out", str(tmp_path / "r")]) == 2, "not MCAP: exit status 2"
    err = capsys.readouterr().err
    assert "refused" in err and "not an MCAP file" in err, err
    assert not (tmp_path / "r").exists(), "nothing is written for a refused file"


def foreign_mcap(path: Path, profile: str) -> Path:
    from mcap.writer import Writer

    with open(path, "wb") as handle:
        writer = Writer(handle)
        writer.start(profile=profile, library="someone-else 1.0")
        schema = writer.register_schema("std_msgs/msg/String", "ros2msg", b"string data")
        channel = writer.register_channel("/chatter", "cdr", schema)
        writer.add_message(channel, 1, b"\x00\x01\x00\x00\x03\x00\x00\x00hi\x00", 1)
        writer.finish()
    return path


@pytest.mark.parametrize("profile, why", [("ros2", "not from turbswim_ros"), ("", "not 'ros2'")])
def test_an_mcap_from_elsewhere_is_refused(tmp_path, capsys, profile, why):
    path = foreign_mcap(tmp_path / "other.mcap", profile)
    assert report_main([str(path), "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert "refused" in err and why in err, err


def test_the_console_command_runs_as_a_module(tmp_path):
    path = foreign_mcap(tmp_path / "other.mcap", "ros2")
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    done = subprocess.run([sys.executable, "-m", "turbswim_ros.cli.report", str(path), "--out",
                           str(tmp_path / "r")], capture_output=True, text=True, env=env, cwd=tmp_path,
                          timeout=60)
    assert done.returncode == 2 and "refused" in done.stderr, done.stderr


def test_help_and_bad_arguments(capsys):
    with pytest.raises(SystemExit) as shown:
        report_main(["--help"])
    assert shown.value.code == 0 and "--steady-from" in capsys.readouterr().out
    for bad in (["x.mcap", "--delta", "0"], ["x.mcap", "--steady-from", "1.0"]):
        with pytest.raises(SystemExit) as refused:
            report_main(bad)
        assert refused.value.code == 2, f"invalid arguments {bad} exit with status 2"


def test_summary_carries_censoring_aware_estimators_of_the_engine_trips(recorded, report):
    """KM, restricted-mean and rate-based ⟨T⟩ of summary.json = :mod:`core.survival` on the engine's own
    arrivals (to the log's integer-ns times), with every swimmer still in flight at the end censored (one trip per swimmer)."""
    from turbswim_ros.core import survival

    engine, summary = recorded["engine"], report["summary"]
    est, tau = summary["estimators"], engine.tau_omega
    t_start, end = summary["steady_state_from"], engine.flow.time
    assert summary["end_time"] == pytest.approx(end, abs=1e-9), "trips are censored at t_N, the log's end"
    log, N = engine.arrivals, 200
    for name, code in (("smart", MASTER), ("naive", NAIVE)):
        mask = log.population == code
        all_trips = survival.fleet_trips(log.swimmer_id[mask], log.release_time[mask], log.arrival_time[mask],
                                         N, engine.start_time, end)
        assert (~all_trips.observed).sum() == N, "one censored trip per swimmer"
        trips = all_trips.started_in(t_start)
        row = est[name]
        assert row["censoring"]["censored"] == int((~trips.observed).sum()) > 0
        km, _ = survival.km_mean(trips)
        assert row["kaplan_meier"]["value_over_tau"] == pytest.approx(km.value / tau, rel=1e-8)
        assert row["kaplan_meier"]["interval_over_tau"] == pytest.approx([km.low / tau, km.high / tau], rel=1e-8)
        h = est["restricted_horizon_tau_omega"][name] * tau
        assert row["restricted_mean"]["value_over_tau"] == pytest.approx(
            survival.restricted_mean(trips, h).value / tau, rel=1e-8)
        late = mask & (log.arrival_time >= t_start)
        delay = row["censoring"]["restart_delay"]
        assert delay == pytest.approx(engine.flow.cfl_dt(), rel=0.5), "δ = one time step"
        assert row["rate_based"]["value_over_tau"] == pytest.approx(
            (N * (end - t_start) / late.sum() - delay) / tau, rel=1e-8), "Little's law N Δ / A − δ"
        assert row["window_mean"]["value_over_tau"] == pytest.approx(summary[name]["mean_T_over_tau"], rel=1e-14)
    ratio = est["ratios"]["kaplan_meier"]
    assert ratio["value"] == pytest.approx(est["smart"]["kaplan_meier"]["value_over_tau"]
                                           / est["naive"]["kaplan_meier"]["value_over_tau"], rel=1e-8)
    assert ratio["interval"][0] < ratio["value"] < ratio["interval"][1]
    assert est["block_bootstrap"]["blocks"] < 5 and "delta method" in ratio["interval_method"], \
        "a window shorter than 5 blocks of 10 τ_Ω has no block bootstrap"
    markdown = (report["out"] / "summary.md").read_text(encoding="utf-8")
    assert "window mean, censored trips excluded" in markdown and "Kaplan–Meier" in markdown
