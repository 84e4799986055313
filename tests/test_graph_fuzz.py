"""Fuzzing the node graph: no message from outside can crash a node or change its result.

Law: whatever a process on the same DDS domain publishes on the topics the
graph subscribes to — random bytes behind a CDR header, random bytes without
one, well-typed messages with random contents at steps the graph is not at —
every node survives, refuses each message and counts it per topic and reason
(``turbswim_ros/nodes/input_checks.py``), the Q history, final Q and arrivals
stay bitwise those of the in-process engine, and the log holds exactly the
messages of the undisturbed run (the engine's log, message by message).

The messages are drawn from one seeded ``numpy.random.Generator`` (reproducible:
a failure names the seed). Valid-looking messages carry a step the graph can
never be at when they arrive: long past (the injection starts after step
:data:`START_STEP`, stale steps are below ``START_STEP - 15``) or beyond the
run's last step.

The ROS-free rules behind the counts (reasons, the /clock matcher, the checks
on logged topics) are tested first, without ROS.
"""

from __future__ import annotations

import array
import json
import re

import numpy as np
import pytest

from turbswim_ros import topics
from test_graph import (GRAPH, BASE, assert_logs_hold_the_same_messages, assert_same_learning,
                        engine_reference, extract, launch_command, write_config)
from test_graph_bad_input import assert_held, inject_while_running

SEED = 20240613
FUZZ_STEPS = 300
START_STEP = 40          # inject once the graph has passed this step
PER_TOPIC = 8            # random-bytes messages and well-typed messages, each, per topic
# pin_publishers false: the fuzz reaches the deserialization and the checks on contents (with the
# pins on, every message here would be refused unread as foreign: test_graph_senders.py).
GRAPH_OVERRIDES = {"max_steps": FUZZ_STEPS, "log_samples_interval": 0, "clock_observers": 1,
                   "progress_interval": 100, "pin_publishers": False}


# ---------------------------------------------------------------------------- the rules, without ROS
def test_rejections_are_counted_per_topic_and_reason():
    from turbswim_ros.nodes.input_checks import Rejections, reason_of

    cases = {"stale step 0; the node is at step 5": "stale", "future version; x": "future",
             "unreadable (RMWError: failed to deserialize ROS message)": "unreadable",
             "a second request of this shard for this step": "duplicate",
             "shard_id 7 outside [0, 1]": "wrong shard", "values has 4 entries, expected 300": "wrong size",
             "reward holds non-finite values": "non-finite", "an arrival precedes its release": "out of range",
             "invalid (OverflowError: x)": "invalid"}
    for text, reason in cases.items():
        assert reason_of(text) == reason, f"'{text}' must be counted as {reason}, not {reason_of(text)}"
    counts = Rejections()
    for topic, text in [("/a", "stale step 1"), ("/a", "stale step 2"), ("/b", "unreadable (x)")]:
        counts.count(topic, text)
    assert counts.total == 3 and counts.as_dict() == {"/a": {"stale": 2}, "/b": {"unreadable": 1}}
    assert counts.text() == "/a: stale 2 | /b: unreadable 1"
    assert list(counts.rows()) == [("/a", "stale", 2), ("/b", "unreadable", 1)]


def test_only_the_clock_of_each_iteration_is_logged():
    from turbswim_ros.nodes.graph_io import Rejected
    from turbswim_ros.nodes.input_checks import ClockMatcher

    matcher = ClockMatcher()
    matcher.offer(100, b"fake-early")               # before t_0: passed over when t_0 matches
    matcher.offer(1000, b"clock0")
    matcher.know(0, 1000, False)
    assert list(matcher.matched()) == [(0, b"clock0")] and matcher.discarded == 1
    with pytest.raises(Rejected, match="stale"):
        matcher.offer(500, b"fake-stale")
    matcher.know(1, 2000, True)                     # the last iteration: t_1; the end t_2 follows
    matcher.offer(10**15, b"fake-far-future")       # far beyond t_1 + a few dt: never the end clock
    matcher.offer(2000, b"clock1")
    matcher.offer(3000, b"clock-end")
    assert [data for _, data in matcher.matched()] == [b"clock1", b"clock-end"]
    assert matcher.leftover() == 2, "the far-future fake and the early one must be counted as refused"


def test_logged_records_are_checked_against_the_policy_and_the_step():
    from types import SimpleNamespace

    from turbswim_ros.io.log_policy import LoggingPolicy
    from turbswim_ros.nodes.graph_io import Rejected
    from turbswim_ros.nodes.input_checks import LoggedTopicChecks

    policy = LoggingPolicy.from_sections({"diagnostics_interval": 10},
                                         {**GRAPH, "status_interval": 10, "snapshot_decimation": 1,
                                          "log_level": "full"})
    checks = LoggedTopicChecks(policy, np.array([2, 2]), 2)
    status = lambda step, shard=0, swimmers=6: SimpleNamespace(  # noqa: E731
        step=step, shard_id=shard, num_shards=2, num_swimmers=swimmers)
    checks.shard_status(status(9), current=9)
    for msg, current, reason in [(status(9), 9, "second"), (status(9, shard=2), 9, "shard_id"),
                                 (status(19, swimmers=7), 19, "num_swimmers"), (status(9), 40, "stale"),
                                 (status(99), 40, "future")]:
        with pytest.raises(Rejected, match=reason):
            checks.shard_status(msg, current)
    with pytest.raises(Rejected, match="not logged"):
        checks.diagnostics(3, current=3)


# ---------------------------------------------------------------------------- the fuzzer
def receivers(num_shards: int) -> dict[str, int]:
    """Topics the graph subscribes to (with log_samples_interval 0) and how many nodes read each."""
    learner = [topics.STATE_CHANGES, topics.ARRIVALS, topics.PARAMETERS, topics.FLOW_DIAGNOSTICS,
               topics.CLOCK, topics.VORTICITY_SNAPSHOT, topics.SWIMMER_STATES, topics.SHARD_STATUS]
    out = {topic: 1 for topic in learner}
    out[topics.SAMPLE_REQUESTS] = 1                                  # the flow solver
    out.update({topics.flow_samples(k): 1 for k in range(num_shards)})
    out[topics.Q_MATRIX] = num_shards
    out[topics.FLOW_REFERENCE] = num_shards + 1                      # every shard and the learner
    return out


def readers(topic: str, num_shards: int) -> list[str]:
    """The node names that read ``topic`` (whose closing lines must count what was sent on it)."""
    if topic == topics.SAMPLE_REQUESTS:
        return ["flow_solver"]
    for k in range(num_shards):
        if topic == topics.flow_samples(k):
            return [f"swimmer_{k}"]
    shards = [f"swimmer_{k}" for k in range(num_shards)]
    if topic == topics.Q_MATRIX:
        return shards
    if topic == topics.FLOW_REFERENCE:
        return shards + ["learner"]
    return ["learner"]


class Fuzzer:
    """Random messages for a topic's type, from one seeded generator (see the module docstring)."""

    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    def raw(self, most: int = 96) -> bytes:
        """Random bytes, mostly behind a valid CDR_LE encapsulation header (``most`` bytes after it:
        Fast DDS refuses to send more than a fixed-size type's size, e.g. 8 for a Clock)."""
        body = self.rng.bytes(int(self.rng.integers(1, most)))
        return (b"\x00\x01\x00\x00" + body) if self.rng.random() < 0.8 else body

    def step(self) -> int:
        """A step the graph is never at once the injection starts: long past, or after the run."""
        if self.rng.random() < 0.5:
            return int(self.rng.integers(0, START_STEP - 15))
        return int(self.rng.integers(FUZZ_STEPS + 10, 2**63))

    def _scalar(self, kind: str):
        rng = self.rng
        if kind in ("double", "float"):
            scale = 10.0 ** float(rng.integers(-3, 300 if kind == "double" else 30))
            return float(rng.choice([rng.normal() * scale, np.nan, np.inf, -1.0, 0.0]))
        if kind == "boolean":
            return bool(rng.integers(0, 2))
        if kind == "string":
            return "".join(rng.choice(list("ab:{}[]- \n'\"x1"), size=int(rng.integers(0, 12))))
        bits = int(re.sub(r"\D", "", kind))
        if kind.startswith("uint"):
            return int(rng.integers(0, min(2**bits, 2**63)))
        return int(rng.integers(-(2 ** (bits - 1)), 2 ** (bits - 1)))

    def fill(self, msg):
        """Every field of ``msg`` random (sequences of 0 to 8 entries), nested messages too."""
        for name, kind in msg.get_fields_and_field_types().items():
            if kind.startswith("sequence<"):
                inner = kind[len("sequence<"):-1]
                values = [self._scalar(inner) for _ in range(int(self.rng.integers(0, 9)))]
                codes = {"double": "d", "float": "f", "uint64": "Q", "uint32": "I", "uint16": "H", "uint8": "B",
                         "int16": "h"}
                setattr(msg, name, array.array(codes[inner], values) if inner in codes else values)
            elif "/" in kind:
                self.fill(getattr(msg, name))
            else:
                setattr(msg, name, self._scalar(kind))
        return msg

    def typed(self, topic: str, msg_type):
        """A well-typed message for ``topic`` that no node of the graph may accept."""
        msg = self.fill(msg_type())
        if hasattr(msg, "step"):
            msg.step = self.step()
        if hasattr(msg, "version"):
            msg.version = self.step()
        if topic == topics.CLOCK:                       # long past (t < 0.1) or far in the future
            msg.clock.sec = 0 if self.rng.random() < 0.5 else int(self.rng.integers(10**5, 2**31))
            msg.clock.nanosec = int(self.rng.integers(0, 10**8))
        if topic == topics.PARAMETERS:                  # a record of a node already known, or a stranger
            msg.data = self.rng.choice(["learner: {ros__parameters: {num_shards: 9}}",
                                        "intruder: {ros__parameters: {x: 1}}", "", "[1, 2]", "{a: [", "3"])
        return msg


CLOSING = re.compile(r"^\[(\w+)\] .*done: .* (\d+) message\(s\) dropped \(rejected: (.*)\); time:", re.M)


def closing_counts(out: str) -> dict[str, dict[str, int]]:
    """``{node: {topic: refused}}`` from the nodes' closing lines."""
    found = {}
    for node, _, text in CLOSING.findall(out):
        per_topic = {}
        if text != "none":
            for part in text.split(" | "):
                topic, reasons = part.split(": ", 1)
                per_topic[topic] = sum(int(item.rsplit(" ", 1)[1]) for item in reasons.split(", "))
        found[node] = per_topic
    return found


def test_fuzzed_graph_survives_counts_every_rejection_and_equals_the_engine(
        ros_built, rclpy_context, spawn_built, run_built, tmp_path):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import String

    import turbswim_ros.msg as msgs
    from turbswim_ros.nodes.graph_io import LOCKSTEP_DEPTH, latched_qos, lockstep_qos

    num_shards = 2
    config = write_config(tmp_path, graph=GRAPH_OVERRIDES)
    node = rclpy.create_node("fuzzer", context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    clocks = []
    node.create_subscription(Clock, topics.CLOCK, clocks.append, lockstep_qos())
    types = {topic: getattr(msgs, name.split("/")[-1], None) for topic, name in
             ((t, topics.type_of(t)) for t in receivers(num_shards))}
    types[topics.CLOCK] = Clock
    types[topics.PARAMETERS] = String
    latched = {topics.Q_MATRIX, topics.FLOW_REFERENCE, topics.PARAMETERS}
    publishers = {topic: node.create_publisher(msg_type, topic, latched_qos(LOCKSTEP_DEPTH) if topic in latched
                                               else lockstep_qos())
                  for topic, msg_type in types.items()}
    fuzzer = Fuzzer(SEED)
    batches = {topic: [fuzzer.raw(9 if topic == topics.CLOCK else 96) for _ in range(PER_TOPIC)]
               + [fuzzer.typed(topic, types[topic]) for _ in range(PER_TOPIC)] for topic in publishers}
    process = spawn_built(launch_command(config, tmp_path / "runs", "fuzzed", "--shards", str(num_shards)))
    def send(selected) -> None:
        for k in range(2 * PER_TOPIC):                 # interleaved: the topics are hit at once
            for topic in selected:
                publishers[topic].publish(batches[topic][k])
    try:
        inject_while_running(executor, process, clocks, publishers, receivers(num_shards), START_STEP,
                             send, "fuzzing", FUZZ_STEPS)
    finally:
        executor.shutdown()
        node.destroy_node()
    out, _ = process.communicate(timeout=30)
    assert process.returncode == 0, f"a fuzzed graph must finish (exit {process.returncode}):\n{out[-6000:]}"
    assert_held(out, "fuzzing")
    assert "Traceback" not in out, "no node may raise on a message from outside:\n" + out[-6000:]

    counted = closing_counts(out)
    assert set(counted) == {"flow_solver", "learner", *(f"swimmer_{k}" for k in range(num_shards))}, (
        "every node must end with its closing line and rejection counts:\n" + out[-4000:])
    for topic, batch in batches.items():
        for reader in readers(topic, num_shards):
            got = counted[reader].get(topic, 0)
            assert got == len(batch), (
                f"{reader} refused {got} message(s) on {topic}, the fuzzer sent {len(batch)} that no "
                f"node may accept (seed {SEED}): each must be refused and counted, no real one refused; "
                f"its lines:\n" + "\n".join(line for line in out.splitlines()
                                              if line.startswith(f"[{reader}]"))[-4000:])

    folder = tmp_path / "runs" / "fuzzed"
    got, _ = extract(run_built, tmp_path, folder)
    assert_same_learning(got, engine_reference(steps=FUZZ_STEPS), "fuzzed graph vs engine")

    summary = json.loads((folder / "summary.json").read_text())
    expected_total = sum(sum(per.values()) for name, per in counted.items() if name != "flow_solver")
    assert summary["rejected_messages"]["total"] == expected_total, (
        "summary.json must hold the learner's and the shards' rejection counts "
        f"({expected_total}), got {summary['rejected_messages']}")

    # The fakes never reached the log: it holds the messages of the undisturbed run (the engine's).
    from turbswim_ros.core.engine import Engine
    from turbswim_ros.io.engine_log import EngineRecorder

    engine_config = {key: dict(value) for key, value in BASE.items()}
    engine_config["graph"] = {**GRAPH, **GRAPH_OVERRIDES}
    engine_config["num_shards"] = num_shards
    engine_log = tmp_path / "engine.mcap"
    with EngineRecorder(engine_log, Engine(engine_config)) as recorder:
        recorder.run(steps=FUZZ_STEPS)
    assert_logs_hold_the_same_messages(folder / "graph.mcap", engine_log)
