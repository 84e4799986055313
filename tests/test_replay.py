"""Replay of a recorded run onto its topics, and resuming the learner from a log (real rclpy and DDS).

A short 2D engine run (32², 100 swimmers, 300 iterations, ε = 0.2 so Q moves)
is recorded to MCAP in small chunks by
:class:`~turbswim_ros.io.engine_log.EngineRecorder`. The ``replay`` executable
(installed by colcon, as ``ros2 run`` starts it) then republishes it in a
subprocess while this process subscribes with raw subscriptions on a private
rclpy context, and the properties checked are:

* the chosen topics carry exactly the recorded messages (count, order, CDR
  bytes), the filtered-out topics nothing, and ``/clock`` never goes back;
* pacing by recorded simulation time: the wall time between the first and the
  last message is the recorded span / rate (within 25 %), uniformly;
* ``start_time``/``end_time`` replay exactly the messages of that window;
* a truncated file replays its readable part and says what it recovered;
* ``q_from_log`` gives the Q matrix of the engine's learner history at any
  recorded time, and a learner started with ``resume:=<mcap> resume_time:=<t>``
  publishes exactly that Q (and version) as its first QMatrix.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
import yaml

from turbswim_ros import topics
from turbswim_ros.core.engine import Engine
from turbswim_ros.io.engine_log import EngineRecorder
from turbswim_ros.io.mcap_read import read_messages
from turbswim_ros.io.q_from_log import q_at_time

REPO = Path(__file__).resolve().parents[1]
ENV = REPO / "tools" / "env.sh"
BIN = REPO / ".ws" / "install" / "turbswim_ros" / "lib" / "turbswim_ros"
STEPS = 300
CONFIG = {
    "run": {"seed": 7, "diagnostics_interval": 20},
    "flow": {"dimension": 2, "n": 32, "dt_max": 0.02},
    "swimmers": {"num_swimmers": 100, "release_distance": 0.15, "target_radius": 0.04},
    "learning": {"epsilon": 0.2, "learning_rate": 0.1},
}
PACED_SECONDS = 2.0          # wall time the paced replay should take
PROCESS_TIMEOUT = 60.0


# ---------------------------------------------------------------------------- the recorded run
@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> dict:
    folder = tmp_path_factory.mktemp("replay")
    path = folder / "run.mcap"
    engine = Engine({**{section: dict(values) for section, values in CONFIG.items()},
                     "graph": {"swimmer_states_interval": 10, "snapshot_interval": 50}})
    times, q_after = [], []
    with EngineRecorder(path, engine, chunk_size=1 << 14) as recorder:
        for n in range(STEPS):
            record = engine.step()
            recorder.record(record, final=n == STEPS - 1)
            times.append(float(record.time))
            q_after.append(engine.learner.q.copy())
    return {"path": path, "folder": folder, "engine": engine, "times": np.array(times),
            "q_after": q_after, "history": engine.learner.history.updates()}


def recorded_messages(path: Path, chosen, start_ns=None, end_ns=None) -> dict[str, list]:
    """{topic: [LoggedMessage, ...]} in file order, for the chosen topics."""
    out: dict[str, list] = {topic: [] for topic in chosen}
    for message in read_messages(path, chosen, start_ns, end_ns, decode=False):
        out[message.topic].append(message)
    return out


# ---------------------------------------------------------------------------- ROS helpers
@pytest.fixture(scope="module")
def context(ros_built):
    import rclpy
    from rclpy.context import Context

    ctx = Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.shutdown(context=ctx)


class Listener:
    """Raw subscriptions on a private context: every message's bytes and wall receive time."""

    def __init__(self, context, topic_types: dict[str, str], latched: tuple[str, ...] = ()) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

        from turbswim_ros.nodes.replay import message_class

        self.node = rclpy.create_node(f"replay_listener_{os.getpid()}_{id(self)}", context=context)
        self.received: dict[str, list[tuple[float, bytes]]] = {topic: [] for topic in topic_types}
        for topic, type_name in topic_types.items():
            qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=(DurabilityPolicy.TRANSIENT_LOCAL if topic in latched
                                         else DurabilityPolicy.VOLATILE))
            self.node.create_subscription(message_class(type_name), topic, self._callback(topic), qos,
                                          raw=True)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)

    def _callback(self, topic: str):
        def callback(data: bytes) -> None:
            self.received[topic].append((time.monotonic(), bytes(data)))
        return callback

    def spin_until(self, done, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while not done() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.005)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()


def start(executable: str, parameters: dict, log: Path, params_file: Path | None = None) -> subprocess.Popen:
    command = [str(ENV), str(BIN / executable), "--ros-args"]
    if params_file is not None:
        command += ["--params-file", str(params_file)]
    for name, value in parameters.items():
        command += ["-p", f"{name}:={value}"]
    with log.open("w") as output:
        return subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=output, stderr=subprocess.STDOUT,
                                env=os.environ.copy())


@contextmanager
def stopped_at_exit(process: subprocess.Popen, listener, grace: float):
    """On leaving: SIGINT to ``process`` if it still runs (then wait ``grace`` s), close ``listener``."""
    try:
        yield process
    finally:
        if process.poll() is None:
            process.send_signal(signal.SIGINT)
            process.wait(grace)
        listener.close()


def ros_float(value: float) -> str:
    """A float as a ``-p name:=value`` argument that ROS parses back to the same double."""
    return f"{float(value):.17f}"


def replay(context, tmp_path: Path, subscribed: dict[str, str], parameters: dict, name: str) -> tuple:
    """Run the replay node to its end while listening; (received, output text)."""
    listener = Listener(context, subscribed)
    log = tmp_path / f"{name}.log"
    process = start("replay", {"wait_subscribers_s": 20.0, **parameters}, log)
    with stopped_at_exit(process, listener, 10):
        listener.spin_until(lambda: process.poll() is not None, PROCESS_TIMEOUT)
        listener.spin_until(lambda: False, 0.5)           # what is still in flight
    output = log.read_text()
    assert process.returncode == 0, f"replay exited {process.returncode}:\n{output[-3000:]}"
    return listener.received, output


def assert_same_messages(received: dict, expected: dict, what: str) -> None:
    for topic, messages in expected.items():
        got = [data for _, data in received[topic]]
        assert len(got) == len(messages), (
            f"{what}: {topic} carried {len(got)} messages, the log holds {len(messages)}: replay must "
            "republish every recorded message of a chosen topic, once")
        for k, (data, message) in enumerate(zip(got, messages)):
            assert data == message.cdr_bytes, (
                f"{what}: {topic} message {k} differs from the recorded CDR bytes (or comes out of "
                "order): replay must publish the recorded bytes, in file order")


def clock_ns(data: bytes) -> int:
    sec, nanosec = np.frombuffer(data, "<i4", 1, 4)[0], np.frombuffer(data, "<u4", 1, 8)[0]
    return int(sec) * 1_000_000_000 + int(nanosec)


# ---------------------------------------------------------------------------- replay
INCLUDE = "/turbswim/q_matrix,/turbswim/arrivals,/turbswim/flow/*"
EXCLUDE = "/turbswim/flow/vorticity"
CHOSEN = (topics.Q_MATRIX, topics.ARRIVALS, topics.FLOW_DIAGNOSTICS)
LEFT_OUT = (topics.VORTICITY_SNAPSHOT, topics.SWIMMER_STATES, topics.STATE_CHANGES)


@pytest.fixture(scope="module")
def paced(recorded, context, tmp_path_factory) -> dict:
    """The log replayed at a rate that makes its chosen span last PACED_SECONDS, with /clock filled in."""
    expected = recorded_messages(recorded["path"], CHOSEN)
    ordered = [m for m in read_messages(recorded["path"], CHOSEN, decode=False)]
    pace = np.maximum.accumulate([m.log_time_ns for m in ordered])
    span = (pace[-1] - pace[0]) / 1e9
    rate = span / PACED_SECONDS
    subscribed = {topic: topics.type_of(topic) for topic in CHOSEN + LEFT_OUT + (topics.CLOCK,)}
    received, output = replay(context, tmp_path_factory.mktemp("paced"), subscribed,
                              {"file": recorded["path"], "rate": rate, "include": INCLUDE,
                               "exclude": EXCLUDE}, "paced")
    return {"expected": expected, "received": received, "output": output, "rate": rate,
            "span": span, "pace": pace, "ordered": ordered}


def test_replay_republishes_exactly_the_recorded_messages_of_the_chosen_topics(paced):
    assert_same_messages(paced["received"], paced["expected"], "include/exclude replay")
    assert all(len(paced["expected"][t]) > 0 for t in CHOSEN), "the test log must hold every chosen topic"


def test_filtered_out_topics_carry_nothing(paced):
    for topic in LEFT_OUT:
        assert not paced["received"][topic], (
            f"{topic} was filtered out (not included, or excluded) but {len(paced['received'][topic])} "
            "messages were published on it")


def test_clock_is_filled_in_from_the_recorded_times_and_never_goes_back(paced):
    stamps = [clock_ns(data) for _, data in paced["received"][topics.CLOCK]]
    assert stamps, "clock fill must publish /clock when the chosen topics do not include it"
    assert all(b >= a for a, b in zip(stamps, stamps[1:])), "/clock must never run backwards in a pass"
    assert stamps[0] == paced["pace"][0] and stamps[-1] == paced["pace"][-1], (
        "/clock must start at the first replayed message's recorded time and end at the last one's")
    assert set(stamps) <= {int(p) for p in paced["pace"]}, "/clock must take only recorded message times"


def test_pacing_follows_recorded_simulation_time(paced):
    received = sorted(t for topic in CHOSEN for t, _ in paced["received"][topic])
    elapsed = received[-1] - received[0]
    want = paced["span"] / paced["rate"]
    assert abs(elapsed - want) <= 0.25 * want, (
        f"the replay of {paced['span']:.3f} s of simulation at rate {paced['rate']:.3f} took {elapsed:.3f} s "
        f"of wall time, expected {want:.3f} s ± 25 %: pacing by recorded simulation time broke")
    # uniform, not a burst: the message recorded half-way through the span comes out half-way
    order = {m.cdr_bytes: k for k, m in enumerate(paced["ordered"])}
    arrivals = sorted((t, order[data]) for topic in CHOSEN for t, data in paced["received"][topic])
    pace = paced["pace"]
    middle = int(np.searchsorted(pace, pace[0] + (pace[-1] - pace[0]) // 2))
    seen = next(t for t, k in arrivals if k >= middle) - received[0]
    assert abs(seen - (pace[middle] - pace[0]) / 1e9 / paced["rate"]) <= 0.25 * want, (
        f"the message recorded at mid-span came out after {seen:.3f} s of {elapsed:.3f} s: the pace is "
        "not proportional to recorded simulation time")


def test_start_and_end_time_replay_exactly_that_window(recorded, context, tmp_path):
    from turbswim_ros.io.records import nanoseconds_from_time

    times = recorded["times"]
    start, end = times[100], times[200]
    start_ns, end_ns = nanoseconds_from_time(start), nanoseconds_from_time(end)
    chosen = (topics.Q_MATRIX, topics.STATE_CHANGES)
    expected = recorded_messages(recorded["path"], chosen, start_ns, end_ns)
    assert 0 < len(expected[topics.STATE_CHANGES]) < STEPS, "the window must hold part of the run"
    subscribed = {topic: topics.type_of(topic) for topic in chosen + (topics.CLOCK, topics.ARRIVALS)}
    received, _ = replay(context, tmp_path, subscribed,
                         {"file": recorded["path"], "rate": 0.0, "include": "[" + ", ".join(chosen) + "]",
                          "start_time": ros_float(start), "end_time": ros_float(end),
                          "clock": "none"}, "window")
    assert_same_messages(received, expected, f"window [{start:.4g}, {end:.4g}] s")
    full = recorded_messages(recorded["path"], chosen)
    for topic in chosen:
        inside = [m for m in full[topic] if start_ns <= m.log_time_ns <= end_ns]
        assert len(inside) == len(expected[topic]) < len(full[topic]), (
            f"{topic}: the window must be exactly the messages logged in [start_time, end_time]")
    assert not received[topics.CLOCK], "clock none must publish no /clock at all"
    assert not received[topics.ARRIVALS], "a topic that is not included must stay silent"


def test_a_truncated_log_replays_its_readable_part(recorded, context, tmp_path):
    data = recorded["path"].read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[:int(0.6 * len(data))])
    chosen = (topics.Q_MATRIX, topics.STATE_CHANGES)
    expected = recorded_messages(cut, chosen)
    full = recorded_messages(recorded["path"], chosen)
    for topic in chosen:
        assert 0 < len(expected[topic]) < len(full[topic]), "the cut must keep part of each topic"
        assert [m.cdr_bytes for m in expected[topic]] == [m.cdr_bytes for m in full[topic]][:len(expected[topic])]
    subscribed = {topic: topics.type_of(topic) for topic in chosen + (topics.CLOCK,)}
    received, output = replay(context, tmp_path, subscribed,
                              {"file": cut, "rate": 0.0, "include": ",".join(chosen)}, "cut")
    assert_same_messages(received, expected, "truncated log")
    assert "recovered" in output and "cut at byte" in output, (
        f"the replay of a cut file must log what it recovered:\n{output[-2000:]}")


@pytest.mark.parametrize("parameter, value, why", [
    ("rate", "-1.0", "allowed [0"),
    ("include", "/turbswim/no_such_topic", "matches no topic"),
    ("file", "NOT_MCAP", "not an MCAP file"),
    ("end_time", "0.5", ">= start_time"),
])
def test_invalid_parameters_are_rejected_at_start_up(recorded, ros_built, tmp_path, parameter, value, why):
    not_mcap = tmp_path / "notes.txt"
    not_mcap.write_text("not a log\n" * 10)
    parameters = {"file": recorded["path"], parameter: value}
    if value == "NOT_MCAP":
        parameters["file"] = not_mcap
    if parameter == "end_time":
        parameters["start_time"] = "1.0"
    log = tmp_path / "bad.log"
    process = start("replay", parameters, log)
    code = process.wait(PROCESS_TIMEOUT)
    output = log.read_text()
    assert code == 2 and f"parameter '{parameter}'" in output and why in output, (
        f"an invalid {parameter} must stop the replay at start-up with exit 2 naming it ({why}); "
        f"got exit {code}:\n{output[-2000:]}")


def test_help_works_without_ros(ros_built):
    result = subprocess.run([str(ENV), str(BIN / "replay"), "--help"], capture_output=True, text=True,
                            timeout=PROCESS_TIMEOUT)
    assert result.returncode == 0 and "rate" in result.stdout and "wait_subscribers_s" in result.stdout, (
        f"replay --help must list the parameters:\n{result.stdout}\n{result.stderr}")


# ---------------------------------------------------------------------------- resume
def q_from_history(history: dict, step: int, shape: tuple[int, int], q_initial: float = 0.0) -> np.ndarray:
    """Q after iteration ``step``, rebuilt from the engine's update history alone."""
    q = np.full(shape, q_initial)
    for s, a, value in zip(history["state"][history["step"] <= step], history["action"][history["step"] <= step],
                           history["q_new"][history["step"] <= step]):
        q[s, a] = value
    return q


def test_q_from_log_is_the_engine_learner_history_at_each_recorded_time(recorded):
    engine, history, times = recorded["engine"], recorded["history"], recorded["times"]
    shape = engine.learner.q.shape
    q_initial = float(engine.learner.params.q_initial)
    updated_steps = np.unique(history["step"])
    assert updated_steps.size > 100, "ε = 0.2 must make Q move at most iterations"
    for n in (0, 37, 150, 211, STEPS - 1):
        want = q_from_history(history, n, shape, q_initial)
        assert np.array_equal(want, recorded["q_after"][n]), "the history rebuild must be the engine's Q"
        last = updated_steps[updated_steps <= n]
        for t in (times[n], times[n] + 0.5 * (times[min(n + 1, STEPS - 1)] - times[n])):
            got = q_at_time(recorded["path"], float(t))
            assert np.array_equal(got.q, want), (
                f"t = {t:.6g} s (iteration {n}): the logged Q differs from the engine's learner at that "
                "iteration: the last QMatrix at or before t must be the Q in force at t")
            want_version = int(last[-1]) + 1 if last.size else 0
            assert got.version == want_version and got.step == (int(last[-1]) if last.size else 0), (
                f"t = {t:.6g} s: version/step {got.version}/{got.step}, expected {want_version}")
    end = q_at_time(recorded["path"])
    assert np.array_equal(end.q, engine.learner.q) and end.complete, "the end of the log holds the final Q"
    cut = recorded["folder"] / "cut_q.mcap"
    data = recorded["path"].read_bytes()
    cut.write_bytes(data[:len(data) // 2])
    partial = q_at_time(cut)
    assert not partial.complete and "recovered" in partial.recovery, "a cut log must say it was cut"
    n = int(np.searchsorted(times, partial.time))
    assert np.array_equal(partial.q, recorded["q_after"][n]), (
        "a cut log's last readable Q must be the engine's Q at that time")


def test_learner_resumed_from_a_log_publishes_the_recorded_q_first(recorded, context, tmp_path):
    from rclpy.serialization import deserialize_message

    from turbswim_ros.msg import QMatrix

    history, times = recorded["history"], recorded["times"]
    n = int(np.unique(history["step"])[np.unique(history["step"]) >= 150][0])
    resume_time = float(times[n] + 0.3 * (times[n + 1] - times[n]))      # between two recorded stamps
    want = q_at_time(recorded["path"], resume_time)
    assert want.step == n and np.array_equal(want.q, recorded["q_after"][n])
    body = {section: dict(values) for section, values in CONFIG.items()}
    body["graph"] = {"timeout_s": 30.0}
    body["num_shards"] = 1
    params = tmp_path / "learner.yaml"
    params.write_text(yaml.safe_dump({"/**": {"ros__parameters": body}}))
    listener = Listener(context, {topics.Q_MATRIX: topics.type_of(topics.Q_MATRIX)}, latched=(topics.Q_MATRIX,))
    log = tmp_path / "learner.log"
    process = start("learner", {"resume": recorded["path"], "resume_time": ros_float(resume_time),
                                "output_dir": tmp_path / "resumed"}, log, params)
    with stopped_at_exit(process, listener, 30):
        listener.spin_until(lambda: listener.received[topics.Q_MATRIX] or process.poll() is not None,
                            PROCESS_TIMEOUT)
    output = log.read_text()
    assert listener.received[topics.Q_MATRIX], f"the resumed learner published no Q:\n{output[-3000:]}"
    first = deserialize_message(listener.received[topics.Q_MATRIX][0][1], QMatrix)
    q = np.array(first.values).reshape(first.num_states, first.num_actions)
    assert np.array_equal(q, want.q) and first.version == want.version, (
        f"the resumed learner's first Q (version {first.version}) must be the recorded Q at t = "
        f"{resume_time:.6g} s (version {want.version}) bitwise")
    assert "arbitration is seeded from run.seed" in output, (
        "a learner resumed from a log must say that its arbitration generator is not the earlier run's")


def test_resume_time_without_a_log_is_rejected(recorded, ros_built, tmp_path):
    params = tmp_path / "learner.yaml"
    body = {section: dict(values) for section, values in CONFIG.items()}
    params.write_text(yaml.safe_dump({"/**": {"ros__parameters": body}}))
    log = tmp_path / "learner.log"
    process = start("learner", {"resume_time": "1.0", "output_dir": tmp_path / "x"}, log, params)
    code = process.wait(PROCESS_TIMEOUT)
    output = log.read_text()
    assert code == 2 and "parameter 'resume_time'" in output, (
        f"resume_time without resume:=<MCAP log> must be refused at start-up (exit 2):\n{output[-2000:]}")
