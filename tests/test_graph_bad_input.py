"""Bad input to the node graph: invalid parameters stop a node at start-up, bad messages are dropped.

* Invalid parameters (a negative swimming speed, an odd grid, ε outside
  [0, 1], an unknown controller, a shard id out of range) stop the node that
  reads them at start-up with exit status 2 and a message naming the
  parameter and its allowed range; ``launch_graph`` refuses them before
  starting anything.
* Malformed or out-of-range messages injected by a test publisher into a
  running graph (wrong array lengths, NaN, unknown swimmer ids, wrong shard
  ids, stale steps) are counted, logged and dropped by the node they reach;
  the graph survives and its result stays bitwise the in-process engine's.
* An external controller that stops answering costs a timeout per step, a
  logged warning and the naive fallback ô = T̂, so the run still ends and its
  trajectories equal those of the internal naive controller.
* A graph missing a shard does not hang: every node gives up after
  ``graph.timeout_s`` saying what it waited for; and when one node fails,
  ``launch_graph`` stops the others and names it with its exit status.
"""

from __future__ import annotations

import array
import os
import re
import subprocess
import time

import numpy as np
import pytest
import yaml

from turbswim_ros import topics
from turbswim_ros.core.row_threads import available_threads
from test_graph import (BASE, NUM_SWIMMERS, assert_same_learning, engine_reference, extract,
                        launch_command, write_config)

INJECT_STEPS = 400
CONTROL_STEPS = 40
ANSWERED_STEPS = 10
CONTROL_TIMEOUT_S = 0.2


# ---------------------------------------------------------------------------- parameters
BAD_PARAMETERS = [
    # (node, section overrides, extra ROS arguments, parameter named, allowed range in the message)
    ("swimmer", {"swimmers": {"swim_speed_ratio": -1.0}}, [], "swimmers.swim_speed_ratio", "[0, inf)"),
    ("flow_solver", {"flow": {"n": 33}}, [], "flow.n", "even integer in [8, 2048]"),
    ("learner", {"learning": {"epsilon": 1.5}}, [], "learning.epsilon", "[0, 1]"),
    ("swimmer", {"swimmers": {"controller": "telepathy"}}, [], "swimmers.controller",
     "'adversarial_q', 'naive', 'surfing', 'compensating', 'external'"),
    ("swimmer", {}, ["-p", "shard_id:=5"], "shard_id", "[0, 1]"),
    # beyond numba's pool in the node's process (the declared bound is looser)
    ("swimmer", {"run": {"swimmer_threads": 99}}, [], "run.swimmer_threads", f"[1, {available_threads()}]"),
    ("flow_solver", {"run": {"swimmer_threads": 99}}, [], "run.swimmer_threads", f"[1, {available_threads()}]"),
]


HALF_BUILT = r'''
import rclpy
from turbswim_ros.core.params import ParameterError
from turbswim_ros.nodes.runner import GraphNode, run_node

seen = []

class HalfBuilt(GraphNode):
    """A node whose constructor fails after the node exists (as a shard with a bad shard_id)."""

    def __init__(self, stop):
        super().__init__("half_built", stop)
        raise ParameterError("parameter 'shard_id' = 5 is invalid: allowed an integer in [0, 1]")

    def destroy_node(self):
        seen.append(rclpy.ok())                  # is the context still up while it is destroyed?
        return super().destroy_node()

status = run_node("half_built", HalfBuilt, ["half_built"])
print("status", status, "destroyed", seen)
'''


def test_a_node_whose_constructor_raises_is_destroyed_before_rclpy_shuts_down(run_built, ros_built, tmp_path):
    """A ParameterError in a node's __init__ leaves a half-built node (in a cycle with its executor):
    run_node destroys it while the context is up, not the garbage collector after rclpy's shutdown
    (where a node's teardown once segfaulted, exit -11 after its start-up error was printed)."""
    script = tmp_path / "half_built.py"
    script.write_text(HALF_BUILT, encoding="utf-8")
    logs = tmp_path / "ros_log"
    result = run_built(["python", "-P", str(script)], timeout=60, env=dict(os.environ, ROS_LOG_DIR=str(logs)))
    assert result.returncode == 0, f"the script failed:\n{result.stdout}\n{result.stderr[-3000:]}"
    assert "invalid parameter: parameter 'shard_id'" in result.stderr, result.stderr
    assert "status 2 destroyed [True]" in result.stdout, (
        f"the half-built node must be destroyed once, with the context up: {result.stdout!r}")
    assert not list(logs.glob("turbswim_*.txt")), "a teardown that ended on its own must leave no trace file"


HUNG_TEARDOWN = r"""
import ctypes, sys
from turbswim_ros import lifetime
from turbswim_ros.core.params import ParameterError
from turbswim_ros.nodes.runner import GraphNode, run_node

lifetime.TEARDOWN_S = 1.0
FAIL = sys.argv[1] == "parameter"

class HungTeardown(GraphNode):
    # A node whose destruction hangs in C holding the GIL, as rclpy's destroy_node once did in Fast DDS.

    def __init__(self, stop):
        super().__init__("hung_teardown", stop)
        if FAIL:
            raise ParameterError("parameter 'shard_id' = 5 is invalid: allowed an integer in [0, 1]")

    def run(self):
        print("done")                           # left in the buffer: the exit must flush it

    def destroy_node(self):
        ctypes.PyDLL(None).sleep(120)           # no Python handler, thread or signal runs from here

status = run_node("hung_teardown", HungTeardown, ["hung_teardown"])
print("returned", status)                       # never reached: the teardown never ends
"""


@pytest.mark.parametrize("case, expected", [("done", 0), ("parameter", 2)])
def test_a_node_whose_teardown_hangs_ends_with_the_status_of_its_work(run_built, ros_built, tmp_path, case, expected):
    """Law: once its files are closed, a node's exit status is its work's, even if rclpy's teardown
    hangs in C with the GIL held (a CI swimmer said "done", then ended -14 by the exit alarm in
    destroy_node): past lifetime.TEARDOWN_S a libc timer thread ends it with that status."""
    script = tmp_path / "hung_teardown.py"
    script.write_text(HUNG_TEARDOWN, encoding="utf-8")
    logs = tmp_path / "ros_log"
    started = time.monotonic()
    result = run_built(["python", "-P", str(script), case], timeout=90,
                       env=dict(os.environ, ROS_LOG_DIR=str(logs)))
    took = time.monotonic() - started
    assert result.returncode == expected, (f"a hung teardown after {case!r} ended with {result.returncode}, "
                                           f"expected {expected}:\n{result.stdout}\n{result.stderr[-3000:]}")
    assert took < 25, f"the hung teardown was ended after {took:.1f} s (the alarm's 30 s, not TEARDOWN_S's 1 s)"
    assert "returned" not in result.stdout, result.stdout
    traces = sorted(logs.glob("turbswim_teardown_*.txt"))
    assert len(traces) == 1, f"a hung teardown must leave one trace in the ROS log folder: {traces}"
    text = traces[0].read_text()
    assert f"ended with status {expected}" in text and "Timeout (" in text and "destroy_node" in text, text
    if case == "done":
        assert "done" in result.stdout, result.stdout
    else:
        assert "invalid parameter: parameter 'shard_id'" in result.stderr, result.stderr


def test_invalid_parameters_stop_each_node_at_start_up(ros_built, spawn_built, tmp_path):
    started = []
    for k, (node, sections, extra, name, allowed) in enumerate(BAD_PARAMETERS):
        body = {key: dict(value) for key, value in BASE.items()}
        for section, values in sections.items():
            body.setdefault(section, {}).update(values)
        body["num_shards"] = 2
        path = tmp_path / f"bad{k}.yaml"
        path.write_text(yaml.safe_dump({"/**": {"ros__parameters": body}}), encoding="utf-8")
        command = [str(ros_built / "lib" / "turbswim_ros" / node), "--ros-args", "--params-file", str(path),
                   "-p", f"output_dir:={tmp_path / f'out{k}'}", *extra]
        started.append((spawn_built(command), node, name, allowed))        # all at once: ~3 s each
    for process, node, name, allowed in started:
        try:
            out, err = process.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            process.kill()
            pytest.fail(f"{node} with an invalid {name} did not stop at start-up", pytrace=False)
        assert process.returncode == 2, (f"{node} with an invalid {name}: exit {process.returncode}, "
                                         f"expected 2 (invalid parameter)\n{out}\n{err}")
        assert f"'{name}'" in err and allowed in err, (
            f"{node}: the start-up error must name the parameter {name} and its allowed range "
            f"{allowed}; got:\n{err}")


@pytest.mark.parametrize("override, name", [("flow.n=31", "flow.n"), ("learning.epsilon=-0.1", "learning.epsilon"),
                                            ("swimmers.controller=psychic", "swimmers.controller"),
                                            ("run.swimmer_threads=99", "run.swimmer_threads")])
def test_launch_graph_refuses_invalid_parameters_before_starting(run_built, ros_built, tmp_path, override, name):
    config = write_config(tmp_path)
    result = run_built(launch_command(config, tmp_path / "runs", "refused", "--set", override), timeout=60)
    assert result.returncode == 2, f"launch_graph accepted {override}: {result.stdout}\n{result.stderr}"
    assert f"'{name}'" in result.stderr and "allowed" in result.stderr, result.stderr
    assert not (tmp_path / "runs" / "refused").exists(), "nothing may be written for an invalid run"


# ---------------------------------------------------------------------------- messages
def _spin_until(executor, predicate, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            pytest.fail(f"timed out after {timeout:g} s waiting for {what}", pytrace=False)
        executor.spin_once(timeout_sec=0.05)


def inject_while_running(executor, process, clocks: list, publishers: dict, receivers: dict,
                         after_step: int, send, what: str, total_steps: int) -> None:
    """Once the graph is past ``after_step`` and every receiver matched its publisher, pause it,
    ``send(topics)`` the messages of every topic, and let it go on only once every reader has
    them; then wait for it to finish.

    The pause is ``graph.paused`` set on the flow solver, as ``ros2 param set`` sets it: the
    lockstep holds while every node spins, so what is sent is handled by running nodes however far
    this process lags behind a loaded machine (a burst sent near the end of a run once reached
    shards that had already exited). The hold used before, a SIGSTOP of ``swimmer_0`` and then of
    the flow solver, froze their DDS as well: in CI a swimmer resumed from it never heard its
    peers again (Fast DDS's shared-memory transport: docs/protocol.md, "Pausing"). The held step
    is read from the /clock messages this process has drained.
    """
    from test_param_set import drain, set_parameter

    _spin_until(executor, lambda: len(clocks) > after_step or process.poll() is not None, 120,
                f"the graph to pass step {after_step}")
    assert process.poll() is None, f"the graph ended before the {what}:\n" + process.stdout.read()
    _spin_until(executor, lambda: all(publishers[t].get_subscription_count() >= k
                                      for t, k in receivers.items()),
                30, f"the graph's subscriptions to match the {what}")
    node = executor.get_nodes()[0]
    paused = set_parameter(node, executor, topics.FLOW_SOLVER_NODE, "graph.paused", True)
    assert paused.successful, f"the flow solver refused graph.paused: {paused.reason}"
    try:
        seen = drain(executor, clocks)                # the clocks sent before the hold
        assert seen < total_steps - 1, (
            f"the graph was at step {seen} of {total_steps} when held: too late for the {what}")
        send(list(publishers))
        _acknowledged(publishers, list(publishers), what)
    finally:
        resumed = set_parameter(node, executor, topics.FLOW_SOLVER_NODE, "graph.paused", False)
    assert resumed.successful, f"the flow solver refused graph.paused false: {resumed.reason}"
    _spin_until(executor, lambda: process.poll() is not None, 120, "the graph to finish")


def assert_held(out: str, what: str) -> None:
    """The flow solver's output says the pause of :func:`inject_while_running` held and was let go."""
    held = re.search(r"\[flow_solver\] .*paused before iteration (\d+)", out)
    assert held and f"resumed at iteration {held.group(1)}" in out, (
        f"the graph was not held during the {what} (no 'paused before' / 'resumed at' line of the "
        "flow solver):\n" + out[-3000:])


def _acknowledged(publishers: dict, names: list, what: str) -> None:
    """Every reader of each publisher in ``names`` has received what it sent (bounded)."""
    from rclpy.duration import Duration

    for topic in names:
        assert publishers[topic].wait_for_all_acked(Duration(seconds=60)), (
            f"the {what} on {topic} did not reach its readers within 60 s")


def _doubles(values) -> array.array:
    return array.array("d", np.asarray(values, dtype=np.float64).ravel().tobytes())


def _bad_messages(msgs):
    """(topic, message, reason the receiving node must give) for each injected message."""
    count0 = NUM_SWIMMERS // 2                          # swimmers of shard 0 (ids 0..99)
    future = 10**9
    out = []

    def request(step, shard, positions):
        m = msgs.SampleRequest(step=step, shard_id=shard, dimension=2)
        m.positions = _doubles(positions)
        return m
    good_positions = np.full(3 * count0 * 2, 1.0)
    nan_positions = good_positions.copy()
    nan_positions[7] = np.nan
    out += [(topics.SAMPLE_REQUESTS, request(future, 0, np.ones(5)), "positions has 5 entries"),
            (topics.SAMPLE_REQUESTS, request(future, 0, nan_positions), "positions holds non-finite"),
            (topics.SAMPLE_REQUESTS, request(future, 7, good_positions), "shard_id 7 outside [0, 1]"),
            (topics.SAMPLE_REQUESTS, request(0, 0, good_positions), "stale step 0")]

    def samples(step, shard, values):
        m = msgs.FlowSamples(step=step, time=0.0, dt=0.01, shard_id=shard, dimension=2, num_fields=3)
        m.values = _doubles(values)
        return m
    good_values = np.zeros(3 * count0 * 3)
    nan_values = good_values.copy()
    nan_values[0] = np.nan
    flow0 = topics.flow_samples(0)
    out += [(flow0, samples(future, 0, np.zeros(4)), "values has 4 entries"),
            (flow0, samples(future, 0, nan_values), "values holds non-finite"),
            (flow0, samples(future, 1, good_values), "shard_id 1, this shard is 0"),
            (flow0, samples(0, 0, good_values), "stale step 0")]

    def q(num_states, values):
        m = msgs.QMatrix(version=future, step=0, num_states=num_states, num_actions=4)
        m.values = _doubles(values)
        return m
    out += [(topics.Q_MATRIX, q(5, np.zeros(20)), "Q is 5×4"),
            (topics.Q_MATRIX, q(12, np.full(48, np.nan)), "values holds non-finite")]

    def changes(step, shard, ids, reward):
        m = msgs.StateChanges(step=step, time=0.0, shard_id=shard)
        m.swimmer_id = array.array("Q", ids)
        m.previous_state = array.array("H", [0] * len(ids))
        m.action = array.array("H", [0] * len(ids))
        m.next_state = array.array("H", [1] * len(ids))
        m.reward = _doubles(reward)
        m.terminal = [False] * len(ids)
        return m
    out += [(topics.STATE_CHANGES, changes(future, 0, [1, 2], [0.1]), "reward has 1 entries"),
            (topics.STATE_CHANGES, changes(future, 0, [1], [np.nan]), "reward holds non-finite"),
            (topics.STATE_CHANGES, changes(future, 0, [150], [0.1]), "outside shard 0's [0, 100)"),
            (topics.STATE_CHANGES, changes(future, 9, [1], [0.1]), "shard_id 9 outside [0, 1]"),
            (topics.STATE_CHANGES, changes(0, 0, [1], [0.1]), "stale step 0")]

    def arrivals(step, ids, release, arrival, population=0):
        m = msgs.Arrivals(step=step, time=0.0, shard_id=0)
        m.swimmer_id = array.array("Q", ids)
        m.population = array.array("B", [population] * len(ids))
        m.release_time = _doubles(release)
        m.arrival_time = _doubles(arrival)
        return m
    out += [(topics.ARRIVALS, arrivals(future, [10**6], [0.0], [1.0]), "outside shard 0's [0, 100)"),
            (topics.ARRIVALS, arrivals(future, [3], [0.0], [np.nan]), "arrival_time holds non-finite"),
            (topics.ARRIVALS, arrivals(future, [3, 4], [0.0], [1.0, 1.0]), "release_time has 1 entries"),
            (topics.ARRIVALS, arrivals(0, [3], [0.0], [1.0]), "stale step 0")]
    return out


def test_malformed_messages_are_counted_dropped_and_survived(ros_built, rclpy_context, spawn_built,
                                                            run_built, tmp_path):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rosgraph_msgs.msg import Clock

    import turbswim_ros.msg as msgs
    from turbswim_ros.nodes.graph_io import lockstep_qos, q_qos

    # The injector exists before the graph, and the graph waits for it (graph.clock_observers):
    # under load DDS discovery can take longer than the whole run.
    # pin_publishers false: the checks on contents, behind the publisher pins, are under test
    # (test_graph_senders.py tests the pins).
    config = write_config(tmp_path, graph={"max_steps": INJECT_STEPS, "log_samples_interval": 0,
                                           "clock_observers": 1, "pin_publishers": False})
    node = rclpy.create_node("bad_input_injector", context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    clocks = []
    node.create_subscription(Clock, topics.CLOCK, clocks.append, lockstep_qos())
    bad = _bad_messages(msgs)
    publishers = {}
    for topic, msg, _ in bad:
        if topic not in publishers:
            qos = q_qos() if topic == topics.Q_MATRIX else lockstep_qos()
            publishers[topic] = node.create_publisher(type(msg), topic, qos)
    receivers = {topics.SAMPLE_REQUESTS: 1, topics.flow_samples(0): 1, topics.Q_MATRIX: 2,
                 topics.STATE_CHANGES: 1, topics.ARRIVALS: 1}
    process = spawn_built(launch_command(config, tmp_path / "runs", "injected", "--shards", "2"))
    def send(selected) -> None:
        for topic, msg, _ in bad:
            if topic in selected:
                publishers[topic].publish(msg)
    try:
        # inject once every receiver is connected and step 0 is well past (so "stale" is stale)
        inject_while_running(executor, process, clocks, publishers, receivers, 9, send, "injection",
                             INJECT_STEPS)
    finally:
        executor.shutdown()
        node.destroy_node()
    out, err = process.communicate(timeout=30)
    assert process.returncode == 0, f"the graph did not survive bad input (exit {process.returncode}):\n{out[-6000:]}"
    assert_held(out, "injection")
    for topic, msg, reason in bad:
        kind = type(msg).__name__
        assert re.search(rf"dropped {kind}\(.*{re.escape(reason)}", out), (
            f"an injected {kind} on {topic} must be dropped with the reason '{reason}'; output:\n"
            + "\n".join(line for line in out.splitlines() if "dropped" in line))
    expected = {"flow_solver": 4, "swimmer_0": 6, "swimmer_1": 2, "learner": 9}
    for name, count in expected.items():
        assert re.search(rf"\[{name}\] .*done: .* {count} message\(s\) dropped", out), (
            f"{name} must count {count} dropped message(s):\n"
            + "\n".join(line for line in out.splitlines() if "done:" in line))
    folder = tmp_path / "runs" / "injected"
    got, _ = extract(run_built, tmp_path, folder)
    assert_same_learning(got, engine_reference(steps=INJECT_STEPS),
                         "graph with injected bad messages vs engine")


def test_silent_external_controller_times_out_to_the_naive_fallback(ros_built, rclpy_context, spawn_built,
                                                                    run_built, tmp_path):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from turbswim_ros.msg import ControlAction, ControlObservation
    from turbswim_ros.nodes.graph_io import lockstep_qos, publish_when_matched  # an answer before the match is lost

    interval = 10
    config = write_config(tmp_path, sections={"swimmers": {"controller": "external"}},
                          graph={"max_steps": CONTROL_STEPS, "control_timeout_s": CONTROL_TIMEOUT_S,
                                 "control_max_timeouts": CONTROL_STEPS,   # never declared lost here
                                 "swimmer_states_interval": interval, "log_samples_interval": 0})
    process = spawn_built(launch_command(config, tmp_path / "runs", "silent", "--shards", "1",
                                         "--external-controller", "none"))
    node = rclpy.create_node("silent_controller", context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    publisher = node.create_publisher(ControlAction, topics.control_action(0), lockstep_qos())

    def answer(msg) -> None:
        if msg.step >= ANSWERED_STEPS:
            return                                            # the controller falls silent
        count = len(msg.swimmer_id)
        if msg.step == 3:                                     # first a bad answer, then the good one
            bad = ControlAction(step=msg.step, shard_id=0)
            bad.swimmer_id = array.array("Q", [10**6] * count)
            bad.control_direction = msg.target_direction
            bad.action = array.array("h", [-1]) * count
            publish_when_matched(publisher, bad)
            skewed = ControlAction(step=msg.step, shard_id=0, swimmer_id=msg.swimmer_id)
            skewed.control_direction = _doubles(np.full(2 * count, 2.0))
            skewed.action = array.array("h", [-1]) * count
            publish_when_matched(publisher, skewed)
        good = ControlAction(step=msg.step, shard_id=0, swimmer_id=msg.swimmer_id)
        good.control_direction = msg.target_direction         # ô = T̂
        good.action = array.array("h", [-1]) * count
        publish_when_matched(publisher, good)

    node.create_subscription(ControlObservation, topics.control_observation(0), answer, lockstep_qos())
    try:
        _spin_until(executor, lambda: process.poll() is not None, 150, "the graph to finish")
    finally:
        executor.shutdown()
        node.destroy_node()
    out, _ = process.communicate(timeout=30)
    assert process.returncode == 0, f"a silent controller must not stall the graph:\n{out[-6000:]}"
    silent = CONTROL_STEPS - ANSWERED_STEPS
    assert f"no ControlAction for step {ANSWERED_STEPS} within {CONTROL_TIMEOUT_S:g} s" in out and \
        "naive fallback" in out, "each missing answer must be logged with the naive fallback:\n" + out[-4000:]
    counted = re.search(r"(\d+) control timeout\(s\)", out)
    # every silent step times out; on a loaded machine an answered one may too (its answer, ô = T̂,
    # equals the fallback, so the trajectories below do not change)
    assert counted and silent <= int(counted.group(1)) <= CONTROL_STEPS, (
        f"the shard must count at least the {silent} silent steps as control timeouts:\n" + out[-3000:])
    assert "not owned by shard 0" in out and "not unit vectors" in out, (
        "bad ControlAction messages must be dropped with their reason:\n" + out[-3000:])
    got, _ = extract(run_built, tmp_path, tmp_path / "runs" / "silent")
    steps = [int(s) for s in got["state_steps"]]
    want = engine_reference("naive", state_steps=set(steps), steps=CONTROL_STEPS)
    assert_same_learning(got, want, "silent external controller vs internal naive")
    assert steps == list(range(0, CONTROL_STEPS, interval))
    for step in steps:
        assert np.array_equal(got[f"position_{step}"], want["states"][step][0]), (
            f"step {step}: with the naive fallback the positions must be those of controller naive")


def test_a_graph_missing_a_shard_times_out_with_clear_errors(ros_built, spawn_built, tmp_path):
    body = {key: dict(value) for key, value in BASE.items()}
    body["num_shards"] = 2
    body["graph"] = {"timeout_s": 12.0}          # longer than the start-up of the three processes
    path = tmp_path / "missing_shard.yaml"
    path.write_text(yaml.safe_dump({"/**": {"ros__parameters": body}}), encoding="utf-8")
    lib = ros_built / "lib" / "turbswim_ros"
    ros = ["--ros-args", "--params-file", str(path)]
    # shard 1 never starts; what each node names as missing. Under load shard 0 may itself not have
    # reached the flow solver within the timeout, so the flow solver may name [0, 1] (never [0]).
    nodes = {
        "flow_solver": ([str(lib / "flow_solver"), *ros],
                        r"SampleRequest\(step 0\) from every shard \(missing \[(0, )?1\]\)"),
        "swimmer_0": ([str(lib / "swimmer"), *ros, "-r", "__node:=swimmer_0", "-p", "shard_id:=0"],
                      r"waiting for FlowSamples\(step 0\) from the flow solver\n"),
        "learner": ([str(lib / "learner"), *ros, "-p", f"output_dir:={tmp_path / 'out'}"],
                    r"StateChanges\(step 0\) from every shard \(missing \[0, 1\]\)"),
    }
    started = {name: spawn_built(command) for name, (command, _) in nodes.items()}
    for name, process in started.items():
        try:
            out, err = process.communicate(timeout=90)
        except subprocess.TimeoutExpired:
            process.kill()
            pytest.fail(f"{name} waited forever for a shard that never came", pytrace=False)
        expected = nodes[name][1]
        assert process.returncode == 1, f"{name}: exit {process.returncode}, expected 1 (timeout)\n{err}"
        assert "timed out after 12 s (graph.timeout_s)" in err and re.search(expected, err), (
            f"{name} must say how long it waited and for what ({expected}):\n{err}")
    assert (tmp_path / "out" / "graph.mcap").is_file(), "the learner must leave its log when it gives up"


def test_launch_graph_stops_every_node_when_one_fails(run_built, ros_built, tmp_path):
    # forcing at |k| >= 3 on an 8² grid lies beyond the dealiasing cut-off n/3: only the flow
    # solver, building the DNS, can tell; launch_graph's own checks pass
    config = write_config(tmp_path, sections={"flow": {"n": 8}})
    result = run_built(launch_command(config, tmp_path / "runs", "failing", "--shards", "2"), timeout=120)
    assert result.returncode == 1, f"launch_graph must fail when a node fails:\n{result.stdout[-3000:]}"
    assert "node 'flow_solver' failed with exit code 2; stopping the others" in result.stdout, (
        "launch_graph must name the failed node and its exit status:\n" + result.stdout[-3000:])
    assert "'flow.forcing_k_min'" in result.stdout and "dealiasing cut-off" in result.stdout, (
        "the flow solver's own message must name the parameter:\n" + result.stdout[-3000:])
