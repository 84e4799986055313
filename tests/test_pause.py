"""A node paused (SIGSTOP) for less than ``graph.timeout_s`` loses no step; a longer pause names it.

Law: the lockstep is reliable end to end. A process stopped for 30 s misses
DDS heartbeats and liveliness announcements; when it resumes (SIGCONT) every
sample published meanwhile must still reach it, or be delivered once it is
matched again, so the run completes with the in-process engine's result
bitwise. A pause longer than the timeout ends the run, and the launcher's
message names the node whose message is missing, not only the node that gave
up waiting.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time

import pytest
from processes import node_pid
from test_graph import (assert_same_learning, engine_reference, extract, launch_command,
                        wait_for_lockstep, write_config)

# slow (three 30-s pauses of real graph runs: about 3.5 min): `make test-slow` runs it, `make test` leaves it out (pytest.ini)
pytestmark = pytest.mark.slow

PAUSE_S = 30.0
TIMEOUT_S = 90.0            # graph.timeout_s: longer than the pause
STEPS = 1200                # long enough that the pause falls in the middle of the run


@pytest.fixture(scope="module")
def reference() -> dict:
    return engine_reference(steps=STEPS)


@pytest.mark.parametrize("node", ["swimmer_0", "flow_solver"])
def test_a_paused_node_loses_no_step(spawn_built, run_built, ros_built, tmp_path, reference, node):
    config = write_config(tmp_path, graph={"max_steps": STEPS, "progress_interval": 20,
                                           "log_samples_interval": 0, "swimmer_states_interval": 0,
                                           "timeout_s": TIMEOUT_S})
    process = spawn_built(launch_command(config, tmp_path / "runs", "paused", "--shards", "2"))
    wait_for_lockstep(process, step=40, timeout=180.0)
    pid = node_pid(process, node)
    os.kill(pid, signal.SIGSTOP)
    try:
        time.sleep(PAUSE_S)
    finally:
        os.kill(pid, signal.SIGCONT)
    try:
        rest, err = process.communicate(timeout=TIMEOUT_S + 120)
    except subprocess.TimeoutExpired:
        process.kill()
        pytest.fail(f"the graph did not finish after {node} was paused for {PAUSE_S:g} s", pytrace=False)
    assert process.returncode == 0, (f"pausing {node} for {PAUSE_S:g} s (graph.timeout_s {TIMEOUT_S:g}) "
                                     f"ended the run (exit {process.returncode}):\n{rest[-5000:]}\n{err[-2000:]}")
    got, _ = extract(run_built, tmp_path, tmp_path / "runs" / "paused")
    assert_same_learning(got, reference, f"{node} paused for {PAUSE_S:g} s")


def test_a_pause_past_the_timeout_names_the_silent_node(spawn_built, ros_built, tmp_path):
    timeout = 15.0
    config = write_config(tmp_path, graph={"max_steps": 0, "progress_interval": 20,
                                           "log_samples_interval": 0, "swimmer_states_interval": 0,
                                           "timeout_s": timeout})
    process = spawn_built(launch_command(config, tmp_path / "runs", "stalled", "--shards", "2"))
    wait_for_lockstep(process, step=40, timeout=180.0)
    pid = node_pid(process, "swimmer_1")
    os.kill(pid, signal.SIGSTOP)
    lines, deadline = [], time.monotonic() + timeout + 120
    try:
        while time.monotonic() < deadline:
            line = process.stdout.readline()
            if not line:
                break
            lines.append(line)
            if line.startswith("launch_graph: node"):
                break
    finally:
        os.kill(pid, signal.SIGCONT)
    rest, _ = process.communicate(timeout=120)
    failure = [line for line in lines if line.startswith("launch_graph: node")]
    assert failure, "no failure line from launch_graph after the timeout:\n" + "".join(lines[-40:])
    assert "swimmer_1" in failure[0], (
        f"the launcher's failure line must name the node whose message is missing (swimmer_1): "
        f"{failure[0]!r}")
    assert process.returncode == 1, f"exit status {process.returncode} after a timeout"
