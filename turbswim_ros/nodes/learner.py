"""learner: the shared Q matrix of all masters; it also keeps the graph's MCAP log.

    ros2 run turbswim_ros learner --ros-args --params-file config/graph2d.yaml \\
        -p num_shards:=2 -p output_dir:=runs/graph2d

The node only moves messages: ``StateChanges`` and ``Arrivals`` of every
shard become :class:`~turbswim_ros.core.iteration.ShardReport` and
:class:`~turbswim_ros.core.shard.Arrivals` for the learner side of the
iteration (:class:`~turbswim_ros.core.iteration.LearnerSide`: the engine's
code, joining, arbitration, Bellman update), and its result goes out as
``QMatrix(v_0 + n + 1)`` (transient_local), which the shards need for
iteration ``n + 1``. The learner comes from
:func:`turbswim_ros.io.checkpoint.learner_for_run` (fresh with the engine's
arbitration stream, ``-p resume:=<checkpoint>`` bitwise, or ``-p
resume:=<run>.mcap [-p resume_time:=<t>]`` from a log's Q). Every accepted
message (checked first: :mod:`turbswim_ros.nodes.graph_io` for what enters Q,
:mod:`turbswim_ros.nodes.input_checks` for the records only logged and
``/clock``; refusals are counted per topic and reason, and the learner's and
the shards' counts end up in the log's ``rejected_messages`` record) is
written through :class:`turbswim_ros.io.graph_log.GraphRecorder`
(the engine's logging policy) to ``<output_dir>/graph.mcap``; Q is
checkpointed every ``graph.checkpoint_interval`` iterations and at exit; at
the end the run folder gets the arrays and the summary made from the log
(:func:`turbswim_ros.io.run_folder.write_run_outputs`,
:func:`turbswim_ros.report.run_report.write_report`). A progress line every
``graph.progress_interval`` steps (:class:`turbswim_ros.core.progress.ProgressPrinter`).
"""

from __future__ import annotations

import contextlib
import math
import sys
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence

import numpy as np
import yaml
from rosgraph_msgs.msg import Clock
from rclpy.serialization import deserialize_message
from std_msgs.msg import String

from .. import topics
from ..core.engine import split_seeds
from ..core.grid import BOX_LENGTH
from ..core.iteration import LearnerSide, ProtocolError, RunClock, ShardReport, reward_bound
from ..core.params import ParameterError
from ..core.progress import ProgressPrinter, RunProgress
from ..core.shard import shard_bounds
from ..core.states import state_space as make_state_space
from ..core.statistics import ArrivalLog
from ..io import run_folder
from ..io.checkpoint import learner_for_run, save_checkpoint
from ..io.engine_log import reference_parameters
from ..io.graph_log import MCAP_NAME, GraphRecorder
from ..io.log_policy import LoggingPolicy
from ..io.cdr import peek_stamp_ns
from ..io.records import nanoseconds_from_time, parameters_from_record, parameters_record, q_matrix_record
from .graph_io import (Rejected, arrivals_from_message, diagnostics_from_message, fill, latched_qos,
                       lockstep_qos, q_qos, state_changes_from_message)
from .input_checks import ClockMatcher, LoggedTopicChecks, rejected_record, rejections_from_status
from .ros_params import NUM_SHARDS, OUTPUT_DIR, RESUME, RESUME_TIME, declare_node_parameter, declare_sections
from .runner import GraphError, GraphNode, StopFlag, node_main

NODE_NAME = "learner"
SECTIONS = ("run", "flow", "swimmers", "states", "learning", "graph")


class LearnerNode(GraphNode):
    """Collects state changes, updates and publishes Q, logs the graph to MCAP."""

    _output_error: str | None = None
    """The first output that could not be written (said once; no summary from a cut log)."""

    def __init__(self, stop: StopFlag) -> None:
        super().__init__(NODE_NAME, stop)
        import turbswim_ros.msg as interfaces

        Arrivals, StateChanges, QMatrix = interfaces.Arrivals, interfaces.StateChanges, interfaces.QMatrix
        FlowDiagnostics = interfaces.FlowDiagnostics
        self._types = {"Arrivals": Arrivals, "StateChanges": StateChanges, "FlowDiagnostics": FlowDiagnostics,
                       "String": String, "Clock": Clock, "SwimmerStates": interfaces.SwimmerStates,
                       "ShardStatus": interfaces.ShardStatus, "VorticitySnapshot": interfaces.VorticitySnapshot}
        self.sections, self.given = declare_sections(self, SECTIONS)
        self.require_name(topics.LEARNER_NODE)
        self.num_shards = declare_node_parameter(self, NUM_SHARDS)
        output_dir = declare_node_parameter(self, OUTPUT_DIR)
        resume = declare_node_parameter(self, RESUME)
        resume_time = declare_node_parameter(self, RESUME_TIME)
        run, graph = self.sections["run"], self.sections["graph"]
        self.timeout_s, self.graph = graph["timeout_s"], graph
        self.startup_timeout_s = graph["startup_timeout_s"]
        self.state_space = space = make_state_space(self.sections["flow"]["dimension"], **self.sections["states"])
        self.bounds = shard_bounds(self.sections["swimmers"]["num_swimmers"], self.num_shards)

        made = learner_for_run((space.num_states, space.num_actions), self.given["learning"],
                               split_seeds(run["seed"])["arbitration"], resume, resume_time)
        for line in made.notes:
            self.get_logger().info(line)
        for line in made.warnings:
            self.get_logger().warning(line)
        self.learner = made.learner
        self.side = LearnerSide(self.learner, self.num_shards,
                                reward_limit=reward_bound(self.sections["flow"]["dimension"], BOX_LENGTH))

        # The run folder and its log.
        if output_dir:
            self.folder = Path(output_dir)
            self.folder.mkdir(parents=True, exist_ok=True)
        else:
            self.folder = run_folder.make_run_folder(run["output"], run["name"])
        if (self.folder / MCAP_NAME).exists():
            raise ParameterError(f"parameter 'output_dir' = {str(self.folder)!r} is invalid: it already "
                                 f"holds {MCAP_NAME} (give a new folder)")
        if not (self.folder / "params.yaml").exists():
            run_folder.write_params(self.folder, self.sections)
        self.policy = LoggingPolicy.from_sections(run, graph)
        self.checks = LoggedTopicChecks(self.policy, np.diff(self.bounds), self.sections["flow"]["dimension"])
        self.clock_matcher = ClockMatcher()
        self.shard_rejections: dict[int, dict[str, dict[str, int]]] = {}   # from each shard's last status
        self.reference_seen = False
        self.graph_nodes = {topics.FLOW_SOLVER_NODE, topics.LEARNER_NODE, "naive_controller",
                            *topics.shard_senders(self.num_shards)}
        self.recorder = GraphRecorder(self.folder, self.sections, self.policy, topics.type_of)
        self._closed = False
        if graph["mcap_flush_interval"] and np.isfinite(graph["mcap_flush_interval"]):
            self.create_timer(min(graph["mcap_flush_interval"], 1.0), self.recorder.flush_if_due)

        # The run as the learner knows it: scales from the reference statistics, the arrivals.
        self.duration = run["duration"]
        self.tau_omega = float("nan")
        self.start_time = self.time = 0.0
        self.arrivals = ArrivalLog()
        self.flow_diagnostics: list[dict[str, float]] = []
        self.arrival_bytes: dict[tuple[int, int], bytes] = {}
        self.printer: ProgressPrinter | None = None
        self.last_checkpoint_version: int | None = None

        lockstep, latched = lockstep_qos(), latched_qos()
        self.q_publisher = self.create_publisher(QMatrix, topics.Q_MATRIX, q_qos())
        self.recorder.register(topics.Q_MATRIX, q_qos())
        self.parameters_publisher = self.create_publisher(String, topics.PARAMETERS, latched)
        shards, flow = topics.shard_senders(self.num_shards), {topics.FLOW_SOLVER_NODE: "flow"}
        self._subscribe(topics.STATE_CHANGES, StateChanges, lockstep, self.on_state_changes, shards)
        self._subscribe(topics.ARRIVALS, Arrivals, lockstep, self.on_arrivals, shards)
        self._subscribe(topics.FLOW_REFERENCE, FlowDiagnostics, latched, self.on_reference, flow)
        self._subscribe(topics.PARAMETERS, String, latched_qos(depth=100), self.on_parameters,
                        {name: name for name in self.graph_nodes})
        self._subscribe(topics.FLOW_DIAGNOSTICS, FlowDiagnostics, lockstep, self.on_diagnostics, flow)
        self._subscribe(topics.CLOCK, Clock, lockstep, self.on_clock, flow)
        self._subscribe(topics.VORTICITY_SNAPSHOT, interfaces.VorticitySnapshot, lockstep, self.on_snapshot, flow)
        self._subscribe(topics.SWIMMER_STATES, interfaces.SwimmerStates, lockstep, self.on_swimmer_states,
                        shards)
        self._subscribe(topics.SHARD_STATUS, interfaces.ShardStatus, lockstep, self.on_shard_status, shards)
        if graph["log_samples_interval"]:
            traffic = [(topics.SAMPLE_REQUESTS, interfaces.SampleRequest, shards)]
            traffic += [(topics.flow_samples(k), interfaces.FlowSamples, flow) for k in range(self.num_shards)]
            if self.sections["swimmers"]["controller"] == "external":
                traffic += [(topics.control_observation(k), interfaces.ControlObservation,
                             {topics.shard_node_name(k): k}) for k in range(self.num_shards)]
                traffic += [(topics.control_action(k), interfaces.ControlAction, None)
                            for k in range(self.num_shards)]
            for topic, msg_type, senders in traffic:
                self._subscribe(topic, msg_type, lockstep,
                                lambda data, topic=topic, kind=msg_type: self.on_traffic(topic, kind, data),
                                senders)

        self.parameters_publisher.publish(fill(String(), parameters_record(
            self.get_name(), {**self.sections, "num_shards": self.num_shards,
                              "output_dir": str(self.folder), "resume": resume,
                              "resume_time": resume_time})))
        self._publish_q(0, None, time=0.0)
        self.get_logger().info(f"Q {space.num_states}×{space.num_actions} version {self.learner.version}; "
                               f"logging to {self.recorder.path}")

    # -- subscriptions -----------------------------------------------------------
    def _subscribe(self, topic: str, msg_type: Any, qos: Any, callback: Callable[[bytes], None],
                   senders: dict[str, Any] | None) -> None:
        """A raw subscription (the log keeps the bytes as received) that never crashes the node and
        takes only ``senders``' messages (None: any publisher's, a controller's topic)."""
        self.recorder.register(topic, qos)

        def timed(data: bytes) -> None:
            with self.timed("log"):
                callback(data)
        self.subscribe(msg_type, topic, timed, qos, raw=True, senders=senders)

    @contextlib.contextmanager
    def _checking(self, what: str, topic: str) -> Iterator[None]:
        """Drop (and count) the message ``what`` if a check in the block refuses it."""
        try:
            yield
        except (Rejected, ProtocolError) as exc:
            self.drop(what, str(exc), topic)

    def _decode(self, data: bytes, kind: str | Any) -> Any:
        """Deserialize ``data``; :class:`Rejected` ("unreadable") if it is not a ``kind``."""
        msg_type = self._types[kind] if isinstance(kind, str) else kind
        try:
            return deserialize_message(data, msg_type)
        except Exception as exc:              # rclpy raises RMWError (and others) on foreign bytes
            raise Rejected(f"unreadable as {msg_type.__name__} ({type(exc).__name__}: {exc})") from None

    def on_reference(self, data: bytes) -> None:
        msg = self._decode(data, "FlowDiagnostics")
        if self.reference_seen:
            raise Rejected("a second reference (the first one holds)")
        if not (np.isfinite(msg.omega_rms) and msg.omega_rms > 0 and np.isfinite(msg.u_rms) and msg.u_rms > 0
                and np.isfinite(msg.time) and msg.time >= 0):
            raise Rejected(f"reference statistics omega_rms={msg.omega_rms}, u_rms={msg.u_rms}, "
                           f"time={msg.time} not positive")
        self.reference_seen = True
        self.tau_omega = 1.0 / float(msg.omega_rms)
        self.start_time = self.time = float(msg.time)
        # the flow solver's clock, computed as it does: `final` is checked against it
        self.side.clock = RunClock(self.start_time + self.sections["run"]["duration"] * self.tau_omega,
                                   self.graph["max_steps"])
        self.side.dt_max = float(self.sections["flow"]["dt_max"])
        self.recorder.set_reference(reference_parameters(msg.u_rms, msg.omega_rms, self.tau_omega,
                                                         self.sections["flow"]["dimension"], self.start_time),
                                    nanoseconds_from_time(self.start_time))
        self.recorder.write(topics.FLOW_REFERENCE, data)

    def on_parameters(self, data: bytes) -> None:
        msg = self._decode(data, "String")
        try:
            record = parameters_from_record(msg.data)
        except (ValueError, yaml.YAMLError) as exc:
            raise Rejected(str(exc)) from None
        if not record:
            raise Rejected("a parameters message that names no node")
        if self.sender is not None and set(record) != {self.sender}:
            raise Rejected(f"a parameters record of {sorted(record)} sent by {self.sender}")
        strangers = sorted(set(record) - self.graph_nodes)
        if strangers:
            raise Rejected(f"a parameters record of {strangers}, not a node of this graph "
                           f"({sorted(self.graph_nodes)})")
        known = set(record) & set(self.recorder.node_parameters)
        if known:
            raise Rejected(f"a second parameters record of {sorted(known)} (the first one holds)")
        self.recorder.node_parameters.update(record)
        self.recorder.write(topics.PARAMETERS, data, self.recorder.start_ns)

    def on_diagnostics(self, data: bytes) -> None:
        step, values = diagnostics_from_message(self._decode(data, "FlowDiagnostics"))
        self.checks.diagnostics(step, self.side.step)
        self.flow_diagnostics.append({"step": step, **values})
        self.recorder.write(topics.FLOW_DIAGNOSTICS, data)

    def on_clock(self, data: bytes) -> None:
        self._decode(data, "Clock")
        self.clock_matcher.offer(peek_stamp_ns(data), data)
        self._flush_clock()

    def _flush_clock(self) -> None:
        """Log, in order, the /clock messages that match an iteration's t_n; count the others."""
        matcher = self.clock_matcher
        for _, data in matcher.matched():
            self.recorder.clock(topics.CLOCK, data)
        self._drop_clocks(matcher.discarded)
        matcher.discarded = 0

    def _drop_clocks(self, count: int) -> None:
        for _ in range(count):
            self.drop(f"message on {topics.CLOCK}", "unmatched /clock (no iteration starts then)", topics.CLOCK)

    def on_snapshot(self, data: bytes) -> None:
        self.checks.snapshot(self._decode(data, "VorticitySnapshot"), self.side.step)
        self.recorder.write(topics.VORTICITY_SNAPSHOT, data)

    def on_swimmer_states(self, data: bytes) -> None:
        msg = self._decode(data, "SwimmerStates")
        self.check_sender(int(msg.shard_id))
        self.checks.swimmer_states(msg, self.side.step)
        self.recorder.write(topics.SWIMMER_STATES, data)

    def on_shard_status(self, data: bytes) -> None:
        msg = self._decode(data, "ShardStatus")
        self.check_sender(int(msg.shard_id))
        self.checks.shard_status(msg, self.side.step)
        self.shard_rejections[int(msg.shard_id)] = rejections_from_status(msg)
        self.recorder.write(topics.SHARD_STATUS, data)

    def on_traffic(self, topic: str, msg_type: Any, data: bytes) -> None:
        msg = self._decode(data, msg_type)
        self.check_sender(int(msg.shard_id))
        if self.policy.samples(int(msg.step)):
            self.checks.sample_traffic(topic, msg, self.side.step)
            self.recorder.sample_traffic(topic, data)

    def on_state_changes(self, data: bytes) -> None:
        msg = self._decode(data, "StateChanges")
        space = self.state_space
        with self._checking(f"StateChanges(step {msg.step}, shard {msg.shard_id})", topics.STATE_CHANGES):
            self.check_sender(int(msg.shard_id))
            changes = state_changes_from_message(msg, num_shards=self.num_shards, bounds=self.bounds,
                                                 num_states=space.num_states, num_actions=space.num_actions)
            if not math.isfinite(msg.time) or msg.time < 0:
                raise Rejected(f"time {msg.time} not finite and positive")
            self.side.add(ShardReport(int(msg.shard_id), int(msg.step), float(msg.time), changes,
                                      int(msg.num_arrivals), bool(msg.final)))
            if self.policy.state_changes():
                self.recorder.write(topics.STATE_CHANGES, data)
            self.clock_matcher.know(int(msg.step), nanoseconds_from_time(float(msg.time)), bool(msg.final))
        self._flush_clock()

    def on_arrivals(self, data: bytes) -> None:
        msg = self._decode(data, "Arrivals")
        step, shard = int(msg.step), int(msg.shard_id)
        with self._checking(f"Arrivals(step {step}, shard {shard})", topics.ARRIVALS):
            self.check_sender(shard)
            batch = arrivals_from_message(msg, num_shards=self.num_shards, bounds=self.bounds)
            self.side.arrivals.check(step, shard, batch, latest_step=self.side.step + 1)
            self.side.arrivals.add(step, shard, batch)
            self.arrival_bytes[step, shard] = data
            self._flush_arrivals()

    def _flush_arrivals(self) -> None:
        """Log and keep, in step order, the arrivals of every step whose batches are all in."""
        for step, merged, shards in self.side.arrivals.completed():
            for shard in shards:
                self.recorder.write(topics.ARRIVALS, self.arrival_bytes.pop((step, shard)))
            if len(merged):
                self.arrivals.append(merged.swimmer_id, merged.population, merged.release_time,
                                     merged.arrival_time)
        for step, shard, reason in self.side.arrivals.rejected:
            self.arrival_bytes.pop((step, shard), None)
            self.drop(f"Arrivals(step {step}, shard {shard})", reason, topics.ARRIVALS)
        self.side.arrivals.rejected.clear()

    # -- Q -----------------------------------------------------------------------
    def _q_record(self, step: int, applied: Any, time: float) -> dict[str, Any]:
        space = self.state_space
        return q_matrix_record(self.learner, step, applied, space.state_labels, space.action_labels,
                               time=time)

    def _q_bytes(self, step: int, applied: Any, time: float) -> bytes:
        """The CDR bytes of the current Q as the engine's log encodes them."""
        return self._encoder.encode(topics.type_of(topics.Q_MATRIX), self._q_record(step, applied, time))

    def _publish_q(self, step: int, applied: Any, *, time: float) -> bytes:
        """Publish the current Q; return its CDR bytes (what the log keeps)."""
        return self.send(self.q_publisher, self._q_record(step, applied, time))   # encoded once

    # -- the lockstep ------------------------------------------------------------
    def run(self) -> None:
        """The lockstep; a full disk or an unwritable folder ends it with one line (path, OS error)."""
        try:
            self._lockstep()
        except OSError as exc:
            self._output_error = output_error(exc, self.recorder.path)
            raise GraphError(self._output_error) from None

    def _lockstep(self) -> None:
        self.printer = ProgressPrinter(stream=sys.stdout)
        while True:
            n = self.side.step
            if n == 1:
                self.reset_timings()             # the closing line covers iterations 1 ... end
            wait = self.wait_for_start if n == 0 else self.spin_until   # the first waits for the flow
            wait(lambda: self.side.ready, lambda: f"StateChanges(step {n}) from every shard "
                 f"(missing {self.side.missing()})")
            if n == 0:                           # the initial Q, logged at t_0 (known from now on)
                self.recorder.write(topics.Q_MATRIX, self._q_bytes(0, None, self.side.reports[0].time))
            with self.timed("learn"):
                result = self.side.process()
            self.time = result.time
            with self.timed("publish"):
                data = self._publish_q(n, result.applied, time=result.time)
            self.recorder.q_matrix(topics.Q_MATRIX, data, self.learner.version,
                                   0 if result.applied is None else len(result.applied), result.final,
                                   nanoseconds_from_time(result.time))
            self._flush_arrivals()
            self._progress(n + 1, result.final)
            if self.graph["checkpoint_interval"] and (n + 1) % self.graph["checkpoint_interval"] == 0:
                self._checkpoint()
            if result.final:
                break
        steps = n + 1
        self.spin_until(lambda: not self.side.arrivals.waiting and self.recorder.clock_count > steps,
                        lambda: "the arrivals of the last steps (reported but not received: steps >= "
                        f"{self.side.arrivals.next_step}) and the end-of-run /clock",
                        timeout=min(self.timeout_s, 10.0))
        self.recorder.end_clock(steps)
        self.spin_for(0.3)                    # the last status, states and clock messages
        self._drop_clocks(self.clock_matcher.leftover())
        self.get_logger().info(f"done: {n + 1} steps, Q version {self.learner.version}, "
                               f"{len(self.arrivals)} arrivals, {self.closing_counts()}; "
                               f"{self.timings()}")

    def live_parameters(self) -> dict[str, Callable[[Any], None]]:
        """The progress lines' interval only: everything else shapes the run and its log."""
        return {"graph.progress_interval": lambda value: self.graph.__setitem__("progress_interval", int(value))}

    def _progress(self, steps: int, final: bool) -> None:
        interval = self.graph["progress_interval"]
        if self.printer is None or not interval or not (steps % interval == 0 or final):
            return
        self.printer(RunProgress(steps, self.time, self.start_time, self.tau_omega, self.duration,
                                 self.arrivals))

    def _checkpoint(self) -> None:
        if self.last_checkpoint_version != self.learner.version:
            save_checkpoint(self.learner, self.folder)
            self.last_checkpoint_version = self.learner.version

    # -- the end -------------------------------------------------------------------
    def rejection_counts(self) -> dict[str, dict[str, dict[str, int]]]:
        """``{node: {topic: {reason: n}}}``: the learner's own and each shard's (from its last ShardStatus)."""
        parts = {f"swimmer_{k}": counts for k, counts in sorted(self.shard_rejections.items())}
        parts[self.get_name()] = self.rejections.as_dict()
        return parts

    def close(self) -> None:
        """Finish the MCAP file, checkpoint Q, write the outputs and summary (idempotent; on signals too).

        The log, the checkpoint and the outputs take milliseconds and are
        shielded from a second Ctrl-C; the summary, which can take seconds, is
        what that second signal skips (``cli.report`` writes it from the log).
        """
        if self._closed:
            return
        self._closed = True
        try:
            with self.stop.shielded():
                self._write_outputs()
            if self._output_error:
                return                           # no summary from a log the disk cut short
            from ..report.run_report import write_report

            try:
                write_report(self.recorder.path, self.folder, figures=False)
            except Exception as exc:           # a summary must never cost the log or the checkpoint
                self.get_logger().error(f"no summary written: {type(exc).__name__}: {exc}")
        except KeyboardInterrupt:
            self.get_logger().warning(
                f"summary skipped (second signal); the log is complete: python -m turbswim_ros.cli.report "
                f"{self.recorder.path} --out {self.folder}")

    def _write_outputs(self) -> None:
        for write in (lambda: self.recorder.close(rejected=rejected_record(self.rejection_counts())),
                      self._checkpoint, lambda: run_folder.write_run_outputs(
                          self.folder, self.arrivals, self.learner, self.flow_diagnostics)):
            try:                                 # each output on its own: one failing keeps the others
                write()
            except OSError as exc:
                if not self._output_error:                           # said once, not per file
                    self._output_error = output_error(exc, self.recorder.path)
                    self.get_logger().error(self._output_error)


def output_error(exc: OSError, folder: Any) -> str:
    """One line for an output the learner could not write: the path and the OS error."""
    return f"cannot write {exc.filename or folder}: {exc.strerror or exc}"


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of the ``learner`` executable; returns the exit status (docs/protocol.md)."""
    return node_main(NODE_NAME, __doc__, LearnerNode, args)


if __name__ == "__main__":
    sys.exit(main())
