"""replay: a run's MCAP log back onto its topics, paced by recorded simulation time.

    ros2 run turbswim_ros replay --ros-args -p file:=runs/graph2d/graph.mcap -p rate:=5.0 \\
        -p include:="[/turbswim/q_matrix, /turbswim/arrivals]" -p start_time:=12.0

Reads an MCAP log written by the learner (``graph.mcap``) or by the in-process
engine (``run.mcap``) and publishes every message on its original topic, with
its original type (the schema name, e.g. ``turbswim_ros/msg/QMatrix``; one
publisher per topic, of the rclpy class of that name) and its original bytes:
the recorded CDR is published as it is (``publisher.publish(bytes)``), never
decoded and re-encoded, so a subscriber (``ros2 topic echo``, Foxglove, an
analysis node, the report) sees byte-identical messages, in the order the
learner received them (file order).

Pacing. The logs' ``log_time`` is simulation time (integer ns, the header
stamps). Message ``k`` goes out at wall time ``w_0 + (τ_k - τ_0)/rate``, where
``τ_k`` is the largest log time among messages ``0..k`` of the pass (a message
stamped earlier than one before it, e.g. the parameters stamped ``t_0`` that
the learner writes at the end, goes out at once, so time never runs
backwards); ``rate = 1`` is real time (one simulated second per second),
``rate = 0`` as fast as the middleware takes them.

``/clock`` (``rosgraph_msgs/Clock``, for nodes with ``use_sim_time``):
``clock: fill`` (default) replays the recorded ``/clock`` messages and, before
any message whose time is later than the last ``/clock`` sent, publishes one at
that time (so ``/clock`` is never behind the data even where the log has none,
e.g. between the engine's decimated clock records); ``recorded`` only replays
the recorded ones; ``none`` publishes no ``/clock`` at all.

Selection: ``include`` (empty: every topic) and ``exclude``, each a list of
topic names or ``fnmatch`` patterns (a string array, or one string with commas);
``start_time``/``end_time`` bound the log time [s of simulation] (inclusive);
``loop`` starts again at the end (the clock jumps back) until SIGINT/SIGTERM.

QoS as in the graph (``docs/protocol.md``): reliable everywhere; the latched
topics (reference statistics, parameters, Q matrix) transient_local, so a late
subscriber still gets their last values; the rest KEEP_LAST(1000), volatile.
Every 500 messages of a topic the node waits (``ack_timeout_s``) until its
subscribers have acknowledged them, so no reliable reader loses a message to
an overwritten history even at ``rate: 0``. Before the first message it waits
up to ``wait_subscribers_s`` for a subscriber on every replayed topic (volatile
messages sent before a match are lost), then starts anyway.

Damaged logs (a run killed mid-write, a cut copy, a corrupted chunk): the
readable part is replayed (:mod:`turbswim_ros.io.mcap_read`) and the recovery
message says what was lost. A file that is not MCAP or not from this package
is refused at start-up (exit status 2, like an invalid parameter).

Exit status: 0 done (or stopped by a signal), 1 runtime error, 2 invalid
parameter or refused file. ``docs/replay.md`` has the details.
"""

from __future__ import annotations

import argparse
import importlib
import math
import sys
import time as wallclock
from fnmatch import fnmatchcase
from pathlib import Path
from typing import Any, Sequence

from .. import topics
from ..core.params import Parameter, ParameterError, describe, resolve
from ..io.mcap_read import McapError, RecoveryReport, read_messages, summary
from ..io.records import nanoseconds_from_time
from .graph_io import LOCKSTEP_DEPTH, Q_DEPTH, latched_qos, lockstep_qos
from .ros_params import NODE_PARAMETERS, ROS_OWN_PARAMETERS
from .runner import GraphNode, Interrupted, StopFlag, guard_exit, run_node

NODE_NAME = "replay"

#: Topics published transient_local in the graph, with their history depth (late joiners get them).
LATCHED_TOPICS: dict[str, int] = {topics.FLOW_REFERENCE: 1, topics.PARAMETERS: 100,
                                  topics.Q_MATRIX: Q_DEPTH}

CLOCK_MODES = ("fill", "recorded", "none")
ACK_EVERY = LOCKSTEP_DEPTH // 2
"""Messages of one topic after which the node waits for its subscribers' acknowledgements."""

PARAMETERS: tuple[Parameter, ...] = (
    Parameter("file", "", "MCAP log to replay: graph.mcap (learner) or run.mcap (engine)", kind="str"),
    Parameter("rate", 1.0, "replay speed in simulated seconds per wall-clock second (1: real time; "
              "0: as fast as possible)", unit="sim s / s", low=0.0, high=1e9),
    Parameter("include", "", "topics to replay: names or fnmatch patterns, a string array or one "
              "comma-separated string (empty: every topic of the log)", kind="str"),
    Parameter("exclude", "", "topics not to replay (names or patterns, as include)", kind="str"),
    Parameter("start_time", 0.0, "replay the messages logged at or after this simulation time",
              unit="s", low=0.0),
    Parameter("end_time", math.inf, "replay the messages logged at or before this simulation time "
              "(inf: to the end of the log)", unit="s", low=0.0, allow_inf=True),
    Parameter("loop", False, "start again from start_time at the end, until stopped", kind="bool"),
    Parameter("clock", "fill", "/clock: fill (the recorded ones, plus one at each later message time), "
              "recorded (only the recorded ones), none", kind="str", choices=CLOCK_MODES),
    Parameter("wait_subscribers_s", 5.0, "before the first message, wait up to this long for a "
              "subscriber on every replayed topic (0: start at once)", unit="s", low=0.0, high=3600.0),
    Parameter("ack_timeout_s", 5.0, "longest wait for the subscribers' acknowledgements (every "
              f"{ACK_EVERY} messages of a topic, and at the end)", unit="s", low=0.0, high=3600.0),
)
_LIST_PARAMETERS = ("include", "exclude")
_FOREIGN_NAMES = frozenset(ROS_OWN_PARAMETERS) | {p.name for p in NODE_PARAMETERS}
"""Node-level names a shared parameter file (``/**:``) or rclpy itself gives every node; ignored."""


def topic_patterns(name: str, value: Any) -> tuple[str, ...]:
    """The topic names/patterns of ``include``/``exclude``: a string array or a comma-separated string."""
    if isinstance(value, str):
        items = [item.strip() for item in value.split(",")]
    elif isinstance(value, (list, tuple)) and all(isinstance(item, str) for item in value):
        items = [item.strip() for item in value]
    else:
        raise ParameterError(f"parameter '{name}' = {value!r} is invalid: allowed a list of topic names "
                             "or patterns (a string array, or one string separated by commas)")
    items = [item for item in items if item]
    for item in items:
        if not item.startswith("/") and not item.startswith("*"):
            raise ParameterError(f"parameter '{name}' = {value!r} is invalid: {item!r} is not an "
                                 "absolute topic name or pattern (start it with '/')")
    return tuple(items)


def select_topics(available: Sequence[str], include: Sequence[str], exclude: Sequence[str]) -> list[str]:
    """The topics of ``available`` that match an ``include`` pattern (all if none) and no ``exclude`` one.

    An include pattern that matches no topic of the log is an error (a typo
    must not replay nothing in silence).
    """
    for pattern in include:
        if not any(fnmatchcase(topic, pattern) for topic in available):
            raise ParameterError(f"parameter 'include' = {list(include)!r} is invalid: {pattern!r} matches "
                                 f"no topic of the log (its topics: {', '.join(sorted(available))})")
    chosen = [t for t in available if not include or any(fnmatchcase(t, p) for p in include)]
    return [t for t in chosen if not any(fnmatchcase(t, p) for p in exclude)]


def message_class(type_name: str) -> Any:
    """The rclpy message class of ``pkg/msg/Type`` (or ``pkg/Type``); ``LookupError`` if not installed."""
    parts = type_name.split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3 or not all(parts):
        raise LookupError(f"{type_name!r} is not a message type name pkg/msg/Type")
    package, kind, name = parts
    try:
        module = importlib.import_module(f"{package}.{kind}")
        return getattr(module, name)
    except (ImportError, AttributeError) as exc:
        raise LookupError(f"message type {type_name} is not installed here ({exc})") from None


def qos_of(topic: str) -> Any:
    """The graph's QoS for ``topic``: transient_local for the latched topics, else the lockstep profile."""
    if topic in LATCHED_TOPICS:
        return latched_qos(LATCHED_TOPICS[topic])
    return lockstep_qos()


class ReplayNode(GraphNode):
    """Publishes a log's messages on their topics, paced by their recorded simulation time."""

    def __init__(self, stop: StopFlag) -> None:
        super().__init__(NODE_NAME, stop)
        from rosgraph_msgs.msg import Clock

        self._Clock = Clock
        values = self._declare()
        self.file = Path(values["file"])
        self.rate = values["rate"]
        self.loop = values["loop"]
        self.clock_mode = values["clock"]
        self.wait_subscribers_s = values["wait_subscribers_s"]
        self.ack_timeout_s = values["ack_timeout_s"]
        if values["end_time"] < values["start_time"]:
            raise ParameterError(f"parameter 'end_time' = {values['end_time']!r} is invalid: allowed "
                                 f"values >= start_time = {values['start_time']!r}")
        self.start_ns = nanoseconds_from_time(values["start_time"])
        self.end_ns = None if math.isinf(values["end_time"]) else nanoseconds_from_time(values["end_time"])
        if not str(values["file"]):
            raise ParameterError("parameter 'file' = '' is invalid: give the MCAP log to replay "
                                 "(-p file:=runs/<run>/graph.mcap)")
        if not self.file.is_file():
            raise ParameterError(f"parameter 'file' = {str(self.file)!r} is invalid: no such file")
        try:
            contents = summary(self.file)
        except McapError as exc:
            raise ParameterError(f"parameter 'file' = {str(self.file)!r} is invalid: {exc}") from None
        log = self.get_logger()
        if not contents.recovery.ok and not contents.recovery.finished:
            log.warning(f"damaged log, replaying its readable part: {contents.recovery.message()}")

        chosen = select_topics(sorted(contents.topics), values["include"], values["exclude"])
        if self.clock_mode == "none" and topics.CLOCK in chosen:
            chosen.remove(topics.CLOCK)
        self.publishers_: dict[str, Any] = {}
        for topic in chosen:
            if not contents.topics[topic].message_count:      # registered, never written
                continue
            type_name = contents.topics[topic].type_name
            try:
                msg_type = message_class(type_name)
            except LookupError as exc:
                log.warning(f"not replaying {topic}: {exc}")
                continue
            self.publishers_[topic] = self.create_publisher(msg_type, topic, qos_of(topic))
        self.clock_publisher = self.publishers_.get(topics.CLOCK)
        if self.clock_mode == "fill" and self.clock_publisher is None:   # /clock filtered out or absent
            self.clock_publisher = self.create_publisher(Clock, topics.CLOCK, qos_of(topics.CLOCK))
        self.replayed = sorted(self.publishers_)
        self.counts: dict[str, int] = {}
        log.info(f"{self.file}: {contents.message_count} messages on {len(contents.topics)} topics; "
                 f"replaying {len(self.replayed)} topic(s) at rate {self.rate:g}"
                 f"{' (as fast as possible)' if self.rate == 0 else ''}, clock {self.clock_mode}"
                 f"{', loop' if self.loop else ''}: {', '.join(self.replayed)}")

    def _declare(self) -> dict[str, Any]:
        """Declare and validate the node's parameters (ParameterError names the first bad one)."""
        from rcl_interfaces.msg import ParameterDescriptor

        known = {p.name for p in PARAMETERS}
        for name in self.get_parameters_by_prefix(""):
            if "." not in name and name not in known and name not in _FOREIGN_NAMES:
                raise ParameterError(f"unknown parameter '{name}' for {NODE_NAME}; known: "
                                     f"{', '.join(sorted(known))}")
        given: dict[str, Any] = {}
        for p in PARAMETERS:
            if self.has_parameter(p.name):
                given[p.name] = self.get_parameter(p.name).value
            else:
                self.declare_parameter(p.name, p.default, ParameterDescriptor(
                    name=p.name, dynamic_typing=True,
                    description=f"{p.doc}" + (f" [{p.unit}]" if p.unit else "") + f"; {p.allowed()}"))
        lists = {name: topic_patterns(name, given.pop(name, "")) for name in _LIST_PARAMETERS}
        values = resolve(PARAMETERS, given).as_dict()
        values.update(lists)
        return values

    # -- pacing ----------------------------------------------------------------------
    def _sleep_until(self, deadline: float) -> None:
        """Wait until the monotonic ``deadline``, serving callbacks and the stop flag (≤ 50 ms apart)."""
        while (remaining := deadline - wallclock.monotonic()) > 0:
            if remaining > 0.002:
                self.spin_once(min(remaining - 0.001, 0.05))
            else:
                wallclock.sleep(remaining)
                if self.stop:
                    raise Interrupted

    def _publish_clock(self, time_ns: int) -> None:
        msg = self._Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(int(time_ns), 1_000_000_000)
        self.clock_publisher.publish(msg)
        self.counts["/clock (generated)"] = self.counts.get("/clock (generated)", 0) + 1

    def _acked(self, publisher: Any) -> None:
        from rclpy.duration import Duration

        if self.ack_timeout_s > 0 and not publisher.wait_for_all_acked(Duration(seconds=self.ack_timeout_s)):
            self.get_logger().warning(f"{publisher.topic_name}: subscribers did not acknowledge within "
                                      f"{self.ack_timeout_s:g} s (ack_timeout_s); going on")

    def replay_once(self) -> tuple[int, float, float, RecoveryReport]:
        """One pass over the log: (messages published, recorded span [s], wall time [s], report)."""
        report = RecoveryReport(str(self.file), 0)
        first_ns = pace_ns = last_clock_ns = None
        start_wall = wallclock.monotonic()
        published = 0
        since_ack = dict.fromkeys(self.publishers_, 0)
        wanted = set(self.publishers_)
        for message in read_messages(self.file, wanted, self.start_ns, self.end_ns, decode=False,
                                     report=report):
            if self.stop:
                raise Interrupted
            topic, time_ns = message.topic, message.log_time_ns
            pace_ns = time_ns if pace_ns is None else max(pace_ns, time_ns)
            if first_ns is None:
                first_ns, start_wall = pace_ns, wallclock.monotonic()
            if self.rate > 0:
                self._sleep_until(start_wall + (pace_ns - first_ns) / 1e9 / self.rate)
            if topic == topics.CLOCK:
                last_clock_ns = time_ns if last_clock_ns is None else max(last_clock_ns, time_ns)
            elif self.clock_mode == "fill" and (last_clock_ns is None or pace_ns > last_clock_ns):
                self._publish_clock(pace_ns)
                last_clock_ns = pace_ns
            publisher = self.publishers_[topic]
            publisher.publish(message.cdr_bytes)
            published += 1
            self.counts[topic] = self.counts.get(topic, 0) + 1
            since_ack[topic] += 1
            if since_ack[topic] >= ACK_EVERY:
                self._acked(publisher)
                since_ack[topic] = 0
        span = 0.0 if first_ns is None else (pace_ns - first_ns) / 1e9
        return published, span, wallclock.monotonic() - start_wall, report

    def _wait_for_subscribers(self) -> None:
        publishers = dict(self.publishers_)
        if self.clock_publisher is not None:
            publishers.setdefault(topics.CLOCK, self.clock_publisher)
        deadline = wallclock.monotonic() + self.wait_subscribers_s
        missing = lambda: sorted(t for t, p in publishers.items() if p.get_subscription_count() == 0)  # noqa: E731
        while missing() and wallclock.monotonic() < deadline:
            self.spin_once(min(0.05, max(deadline - wallclock.monotonic(), 0.0)))
        if missing() and self.wait_subscribers_s > 0:
            self.get_logger().info(f"no subscriber after {self.wait_subscribers_s:g} s (wait_subscribers_s) "
                                   f"on {', '.join(missing())}; starting anyway")

    def run(self) -> None:
        log = self.get_logger()
        if not self.replayed:
            log.warning("no topic to replay (include/exclude left none); done")
            return
        self._wait_for_subscribers()
        passes = 0
        while True:
            published, span, wall, report = self.replay_once()
            passes += 1
            text = (f"pass {passes}: {published} messages, recorded span {span:.6g} s in {wall:.3f} s "
                    f"wall (rate {self.rate:g}); {report.message()}")
            (log.info if report.ok else log.warning)(text)
            if not self.loop:
                break
            if published == 0:
                log.warning("nothing to replay in the chosen time window: not looping")
                break
        publishers = set(self.publishers_.values()) | ({self.clock_publisher} - {None})
        self.wait_all_acked(list(publishers), timeout=self.ack_timeout_s)
        log.info("done: " + ", ".join(f"{topic} {count}" for topic, count in sorted(self.counts.items())))


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of the ``replay`` executable; ``--help`` lists the parameters without starting ROS."""
    from rclpy.utilities import remove_ros_args

    argv = list(sys.argv if args is None else args)
    parser = argparse.ArgumentParser(
        prog=NODE_NAME, description=__doc__.strip().split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="ROS arguments: --ros-args [-p name:=value] [--params-file FILE] [-r __node:=name]\n"
               "parameters:\n" + describe(PARAMETERS) + "\n\ndetails: docs/replay.md")
    parser.parse_args(remove_ros_args(argv)[1:])
    status = run_node(NODE_NAME, ReplayNode, argv)
    guard_exit(status)
    return status


if __name__ == "__main__":
    sys.exit(main())
