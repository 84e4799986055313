"""A graph log survives SIGKILL on a loaded machine: mcap's own reader reads it.

Law: whatever kills the graph — SIGKILL of the launcher (the nodes stop at
their next safe point, the learner finishes its file) or SIGKILL of the
learner itself (nothing can finish the file) — while two busy loops saturate
both cores, the learner's ``graph.mcap`` holds every iteration up to a few
flush intervals before the kill (chunks are closed every
``graph.mcap_flush_interval`` s and handed to the OS at once), and what it
holds is a prefix of the undisturbed run (the in-process engine's Q updates and
arrivals, bitwise).

Readers: ``mcap``'s streaming reader (``mcap.reader.NonSeekingReader``, with
``mcap-ros2-support``'s decoder) reads an unfinished file up to its last
complete chunk, then stops with ``EndOfFile``; ``python -m
turbswim_ros.io.mcap_recovery`` (docs/mcap.md) copies it into a finished file
that ``mcap.reader.make_reader`` (seeking, summary-based) reads whole.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from processes import alive, children, command_line, kill_and_list_survivors

from test_graph import engine_reference, launch_command, wait_for_lockstep, write_config

KILL_STEP = 60
FLUSH_INTERVAL_S = 0.5
MARGIN_STEPS = 30        # iterations a loaded machine may run in a few flush intervals

# Runs in a fresh interpreter: mcap's own readers, mcap-ros2-support's decoder, no rclpy.
READ = r'''
import json, sys
from mcap.exceptions import EndOfFile
from mcap.reader import NonSeekingReader, make_reader
from mcap_ros2.decoder import DecoderFactory

path, mode, out = sys.argv[1], sys.argv[2], sys.argv[3]
found = {"counts": {}, "last_step": -1, "q": [], "arrivals": [], "ended": "footer"}
with open(path, "rb") as handle:
    reader = (NonSeekingReader(handle, decoder_factories=[DecoderFactory()]) if mode == "stream"
              else make_reader(handle, decoder_factories=[DecoderFactory()]))
    try:
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            topic = channel.topic
            found["counts"][topic] = found["counts"].get(topic, 0) + 1
            if topic == "/turbswim/state_changes":
                found["last_step"] = max(found["last_step"], decoded.step)
            elif topic == "/turbswim/q_matrix":
                found["q"] += [[decoded.version, int(s), int(a), int(b), float(r)] for s, a, b, r in zip(
                    decoded.updated_swimmer, decoded.updated_state, decoded.updated_action,
                    decoded.updated_reward)]
            elif topic == "/turbswim/arrivals":
                population = list(decoded.population)
                found["arrivals"] += [[decoded.step, population[i], int(decoded.swimmer_id[i]),
                                       float(decoded.arrival_time[i])] for i in range(len(decoded.swimmer_id))]
    except EndOfFile:
        found["ended"] = "end of file"          # an unfinished file: every complete chunk was read
assert "rclpy" not in sys.modules
json.dump(found, open(out, "w"))
'''


@pytest.fixture
def saturated_cores():
    """Two busy loops (both cores of the test machine) for the duration of the test."""
    loops = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)]
    try:
        yield
    finally:
        for loop in loops:
            loop.kill()
            loop.wait()


def read_log(run_built, tmp_path: Path, path: Path, mode: str) -> dict:
    """What mcap's own reader (``stream``: non-seeking; ``seek``: make_reader) decodes from ``path``."""
    script = tmp_path / "read_mcap.py"
    script.write_text(READ, encoding="utf-8")
    out = tmp_path / f"{path.stem}.{mode}.json"
    result = run_built(["python", "-P", str(script), str(path), mode, str(out)], timeout=120)
    assert result.returncode == 0, f"mcap's reader ({mode}) could not read {path}:\n{result.stderr[-3000:]}"
    return json.loads(out.read_text())


def start_graph(spawn_built, tmp_path: Path, name: str) -> tuple[subprocess.Popen, Path]:
    config = write_config(tmp_path, graph={"max_steps": 0, "progress_interval": 20, "timeout_s": 600.0,
                                           "mcap_flush_interval": FLUSH_INTERVAL_S, "log_samples_interval": 0})
    process = spawn_built(launch_command(config, tmp_path / "runs", name, "--shards", "2"))
    wait_for_lockstep(process, step=KILL_STEP, timeout=240)
    # What a kill loses is bounded in time (the open chunk: at most a flush interval, the learner's
    # timer flushes it), not in steps: a graph that ran its first KILL_STEP iterations within one
    # interval had flushed none of them yet (a fresh clone's suite once saw "the log ends at step -1").
    # The kill comes four intervals after step KILL_STEP, so the log must reach it, at any rate.
    time.sleep(4 * FLUSH_INTERVAL_S)
    return process, tmp_path / "runs" / name / "graph.mcap"


def assert_prefix_of_the_engine(found: dict, what: str) -> None:
    """The log's Q updates and arrivals are those of the undisturbed run up to its last step."""
    last = found["last_step"]
    assert last >= KILL_STEP - MARGIN_STEPS, (
        f"{what}: the log ends at step {last}, the graph was killed after step {KILL_STEP}: more than "
        f"{MARGIN_STEPS} iterations (a few {FLUSH_INTERVAL_S} s flush intervals) were lost")
    want = engine_reference(steps=last + 1)
    history = want["history"]
    q = np.array(found["q"], dtype=np.float64).reshape(-1, 5)
    logged_versions = int(q[:, 0].max()) if q.size else 0
    keep = history["step"] < logged_versions
    for column, key in ((1, "swimmer_id"), (2, "state"), (3, "action"), (4, "reward")):
        assert np.array_equal(q[:, column], history[key][keep].astype(np.float64)), (
            f"{what}: Q update column {key} up to version {logged_versions} differs from the engine's")
    logged = sorted((row[1], row[2], row[3]) for row in found["arrivals"])

    def engine_arrivals(steps: int) -> list:
        a = engine_reference(steps=steps)["arrivals"] if steps != last + 1 else want["arrivals"]
        return sorted(zip(a["population"].tolist(), a["swimmer_id"].tolist(), a["arrival_time"].tolist()))
    surely, at_most = engine_arrivals(max(last - 1, 0)), engine_arrivals(last + 1)
    assert set(surely) <= set(logged) <= set(at_most), (
        f"{what}: the logged arrivals ({len(logged)}) must be the engine's up to step {last} "
        f"({len(surely)} to {len(at_most)}), bitwise")

def test_repair_makes_a_cut_log_readable_by_the_seeking_reader(tmp_path):
    """Law: repair keeps every message of every complete chunk of a file whose writer never finished."""
    from mcap.reader import make_reader

    from turbswim_ros.io.cdr import MessageEncoder
    from turbswim_ros.io.mcap_log import McapLogger
    from turbswim_ros.io.mcap_recovery import repair

    path, encoder = tmp_path / "cut.mcap", MessageEncoder()
    log = McapLogger(path, chunk_size=1024, finish_at_exit=False)
    for k in range(200):
        log.write("/t", "std_msgs/msg/String", encoder.encode("std_msgs/msg/String", {"data": f"m{k:04d}"}), k)
    log.flush()
    data = path.read_bytes()                      # as SIGKILL leaves it: no summary, no footer
    log.finish()
    path.write_bytes(data)
    out = tmp_path / "repaired.mcap"
    report = repair(path, out)
    assert report.messages_recovered == 200 and not report.finished
    with open(out, "rb") as handle:
        reader = make_reader(handle)
        texts = [bytes(m.data)[8:13].decode() for _, _, m in reader.iter_messages(log_time_order=False)]
        assert reader.get_summary().statistics.message_count == 200
    assert texts == [f"m{k:04d}" for k in range(200)], "repair must keep every message, in order"


def test_log_is_finished_when_the_launcher_is_killed_on_a_loaded_machine(
        saturated_cores, spawn_built, run_built, ros_built, tmp_path):
    process, log = start_graph(spawn_built, tmp_path, "launcher_killed")
    nodes = children(process.pid)
    left = kill_and_list_survivors(process, nodes, grace=60.0)
    assert not left, f"node processes {left} outlived their killed launcher by 60 s"
    found = read_log(run_built, tmp_path, log, "seek")
    assert found["ended"] == "footer", "the learner must finish its log when its launcher dies"
    assert found["counts"].get("/turbswim/state_changes", 0) >= 2 * (KILL_STEP - MARGIN_STEPS)
    assert_prefix_of_the_engine(found, "launcher killed")


def test_log_is_readable_when_the_learner_is_killed_on_a_loaded_machine(
        saturated_cores, spawn_built, run_built, ros_built, tmp_path):
    process, log = start_graph(spawn_built, tmp_path, "learner_killed")
    learner = [pid for pid in children(process.pid) if "turbswim_ros/learner " in command_line(pid)]
    assert len(learner) == 1, f"expected one learner process among {children(process.pid)}"
    import os

    os.kill(learner[0], signal.SIGKILL)
    deadline = time.monotonic() + 60
    while alive(learner[0]) and time.monotonic() < deadline:
        time.sleep(0.1)
    try:                                     # the launcher names the dead learner and stops the rest
        out, _ = process.communicate(timeout=90)
    except subprocess.TimeoutExpired:
        process.kill()
        pytest.fail("launch_graph did not stop the graph within 90 s of the learner's death", pytrace=False)
    assert "learner" in out and process.returncode != 0, out[-3000:]

    streamed = read_log(run_built, tmp_path, log, "stream")
    assert streamed["ended"] == "end of file", "a killed learner cannot have finished its file"
    assert_prefix_of_the_engine(streamed, "learner killed (streaming reader)")

    repaired = log.with_name("repaired.mcap")
    result = run_built(["python", "-P", "-m", "turbswim_ros.io.mcap_recovery", str(log), str(repaired)])
    assert result.returncode == 0 and "recovered" in result.stdout, result.stdout + result.stderr
    whole = read_log(run_built, tmp_path, repaired, "seek")
    assert whole["ended"] == "footer" and whole["counts"] == streamed["counts"], (
        "the repaired file must hold, finished, every message the streaming reader found: "
        f"{whole['counts']} vs {streamed['counts']}")
