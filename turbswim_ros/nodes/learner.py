"""learner: the shared Q matrix of all masters, and the graph's MCAP log.

    ros2 run turbswim_ros learner --ros-args --params-file config/graph2d.yaml \\
        -p num_shards:=2 -p output_dir:=runs/graph2d

Q-learning. The node owns a :class:`~turbswim_ros.core.learner.Learner` with
the arbitration generator of :func:`turbswim_ros.core.engine.split_seeds`
(the engine's). It publishes the initial Q (transient_local: version ``v_0``,
0 for a fresh learner); at each iteration ``n`` it collects ``StateChanges(n)``
from every shard (buffered, order-independent: they are joined sorted by
swimmer id), applies ``Learner.process`` (arbitration and Bellman update, the
engine's code) and publishes ``QMatrix(v_0 + n + 1)``, which the shards need
for iteration ``n + 1``. Q is checkpointed every ``graph.checkpoint_interval``
iterations and at exit (``learner_checkpoint.npz``); ``-p resume:=<checkpoint>``
restarts from one (Q, version, the arbitration generator's state, history).
``-p resume:=<run>.mcap [-p resume_time:=<t>]`` restarts from an earlier run's
MCAP log instead (the learner's ``graph.mcap`` or the engine's ``run.mcap``):
Q, version and step of the last QMatrix logged at or before simulation time
``t`` (default: the end of the log; :func:`turbswim_ros.io.q_from_log.q_at_time`).
A log does not hold the arbitration generator's state, so a learner resumed
from a log draws its arbitration from ``split_seeds(run.seed)`` like a fresh
learner (and says so in its log): its Q and version continue the earlier run,
its sequence of random choices does not (``docs/replay.md``).

Logging. Raw subscriptions (the serialized CDR bytes, never decoded and
re-encoded) on every topic of the graph go to ``<output_dir>/graph.mcap``
through :class:`~turbswim_ros.io.mcap_log.McapLogger` (ROS 2 profile, chunked,
readable after a crash): state changes and arrivals (the ones accepted),
diagnostics, the reference statistics, vorticity snapshots, swimmer states,
shard status, every node's parameters, ``/clock`` every
``graph.log_clock_interval`` steps, the per-step sample traffic every
``graph.log_samples_interval`` steps (0: not subscribed at all), and the
node's own Q messages for every version with an applied update and every
``graph.log_q_interval``-th. MCAP times are simulation times (the messages'
header stamps), as in the in-process engine's log
(:mod:`turbswim_ros.io.engine_log`). The file is finished at the end of the
run, on SIGINT/SIGTERM, and at interpreter exit.

Outputs beside the log: ``arrivals.csv``, ``q_history.npz``,
``flow_diagnostics.csv``, ``summary.json``/``summary.md`` (the train CLI's
summary), and a progress line every ``graph.progress_interval`` steps.
"""

from __future__ import annotations

import math
import os
import struct
import sys
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import yaml
from rosgraph_msgs.msg import Clock
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import String

from .. import topics
from ..core.engine import split_seeds
from ..core.learner import Learner
from ..core.params import Parameter, ParameterError
from ..core.qlearning import StateChanges
from ..core.states import state_space as make_state_space
from ..core.statistics import ArrivalLog
from ..io import run_folder
from ..io.engine_log import REFERENCE_NODE
from ..io.mcap_log import McapLogger
from ..io.records import nanoseconds_from_time, parameters_from_record, parameters_record, q_matrix_record
from .graph_io import (Rejected, arrivals_from_message, cdr_stamp_ns, check_step, concatenate_arrivals, fill,
                       latched_qos, lockstep_qos, q_qos, set_stamp, shard_bounds,
                       state_changes_from_message)
from .ros_params import NUM_SHARDS, declare_node_parameter, declare_sections
from .runner import GraphNode, StopFlag, node_main

NODE_NAME = "learner"
SECTIONS = ("run", "flow", "swimmers", "states", "learning", "graph")
MCAP_NAME = "graph.mcap"
CHECKPOINT_NAME = "learner_checkpoint.npz"

OUTPUT_DIR = Parameter("output_dir", "", "run folder for the MCAP log, checkpoints and summary "
                       "(empty: a new folder run.output/run.name)", kind="str")
RESUME = Parameter("resume", "", "where to continue from: a Q checkpoint (learner_checkpoint.npz of "
                   "an earlier run) or an earlier run's MCAP log (graph.mcap or run.mcap: its Q at "
                   "resume_time) (empty: a fresh Q)", kind="str")
RESUME_TIME = Parameter("resume_time", math.inf, "with resume:=<MCAP log>: the recorded simulation "
                        "time whose Q to continue from (the last QMatrix logged at or before it; "
                        "inf: the end of the log)", unit="s", low=0.0, allow_inf=True)


def cdr_step(data: bytes | memoryview) -> int | None:
    """The ``uint64 step`` that follows ``std_msgs/Header`` in a serialized message (None if unreadable).

    Used to decimate the per-step traffic without decoding 100k-element arrays:
    after the 4-byte encapsulation come ``stamp`` (8 bytes), ``frame_id``
    (uint32 length + bytes), then ``step`` aligned to 8 (XCDR1) or 4 (XCDR2).
    """
    if len(data) < 16:
        return None
    order = "<" if data[1] & 1 else ">"
    align = 4 if data[1] >= 6 else 8
    (length,) = struct.unpack_from(order + "I", data, 12)
    position = 12 + length
    position = (position + align - 1) // align * align
    if 4 + position + 8 > len(data):
        return None
    return struct.unpack_from(order + "Q", data, 4 + position)[0]


class _RunView:
    """What the train CLI's :class:`ProgressPrinter` reads from an Engine, for a graph run."""

    class _Flow:
        time = 0.0

    def __init__(self, duration: float) -> None:
        self.arrivals = ArrivalLog()
        self.flow_diagnostics: list[dict[str, float]] = []   # decoded diagnostics, for the CSV
        self.reference: dict[str, float] = {}
        self.u_rms = self.omega_rms = self.tau_omega = float("nan")
        self.start_time = 0.0
        self.step_index = 0
        self.run_params = type("RunParams", (), {"duration": duration})()
        self.flow = self._Flow()


class LearnerNode(GraphNode):
    """Collects state changes, updates and publishes Q, logs the graph to MCAP."""

    def __init__(self, stop: StopFlag) -> None:
        super().__init__(NODE_NAME, stop)
        from turbswim_ros.msg import (Arrivals, ControlAction, ControlObservation, FlowDiagnostics,
                                      FlowSamples, QMatrix, SampleRequest, ShardStatus, StateChanges as
                                      StateChangesMsg, SwimmerStates, VorticitySnapshot)

        self._types = {"Arrivals": Arrivals, "StateChanges": StateChangesMsg, "FlowDiagnostics": FlowDiagnostics}
        self._QMatrix = QMatrix
        self.sections, self.given = declare_sections(self, SECTIONS)
        self.num_shards = declare_node_parameter(self, NUM_SHARDS)
        output_dir = declare_node_parameter(self, OUTPUT_DIR)
        resume = declare_node_parameter(self, RESUME)
        resume_time = declare_node_parameter(self, RESUME_TIME)
        run, graph = self.sections["run"], self.sections["graph"]
        self.timeout_s = graph["timeout_s"]
        self.graph = graph
        self.dim = self.sections["flow"]["dimension"]
        self.state_space = make_state_space(self.dim, **self.sections["states"])
        self.bounds = shard_bounds(self.sections["swimmers"]["num_swimmers"], self.num_shards)

        # Q: fresh with the engine's arbitration stream, or resumed from a checkpoint or an MCAP log.
        space = self.state_space
        if resume and not Path(resume).is_file():
            raise ParameterError(f"parameter 'resume' = {resume!r} is invalid: no such checkpoint or "
                                 "MCAP file")
        if resume_time != math.inf and not (resume and _is_mcap(resume)):
            raise ParameterError(f"parameter 'resume_time' = {resume_time!r} is invalid: it applies only "
                                 "with resume:=<an MCAP log>")
        if resume and _is_mcap(resume):
            self.learner = self._learner_from_log(resume, resume_time, run["seed"])
        elif resume:
            self.learner = Learner.restore(resume)
            if self.learner.q.shape != (space.num_states, space.num_actions):
                raise ParameterError(f"parameter 'resume' = {resume!r} is invalid: its Q is "
                                     f"{self.learner.q.shape}, this state space needs "
                                     f"{(space.num_states, space.num_actions)}")
        else:
            self.learner = Learner(space.num_states, space.num_actions, self.given["learning"],
                                   rng=split_seeds(run["seed"])["arbitration"])
        self.view = _RunView(run["duration"])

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
        self.logger = McapLogger(self.folder / MCAP_NAME, compression=graph["mcap_compression"],
                                 chunk_size=graph["mcap_chunk_size"],
                                 flush_interval=graph["mcap_flush_interval"])
        self.start_ns = 0
        self._closed = False

        lockstep, latched = lockstep_qos(), latched_qos()
        self.q_publisher = self.create_publisher(QMatrix, topics.Q_MATRIX, q_qos())
        self.logger.register_topic(topics.Q_MATRIX, topics.type_of(topics.Q_MATRIX), q_qos())
        self.parameters_publisher = self.create_publisher(String, topics.PARAMETERS, latched)
        self._subscribe(topics.STATE_CHANGES, StateChangesMsg, lockstep, self.on_state_changes)
        self._subscribe(topics.ARRIVALS, Arrivals, lockstep, self.on_arrivals)
        self._subscribe(topics.FLOW_REFERENCE, FlowDiagnostics, latched, self.on_reference)
        self._subscribe(topics.PARAMETERS, String, latched_qos(depth=100), self.on_parameters)
        self._subscribe(topics.FLOW_DIAGNOSTICS, FlowDiagnostics, lockstep, self.on_diagnostics)
        self._subscribe(topics.CLOCK, Clock, lockstep, self.on_clock)
        for topic, msg_type in ((topics.VORTICITY_SNAPSHOT, VorticitySnapshot),
                                (topics.SWIMMER_STATES, SwimmerStates),
                                (topics.SHARD_STATUS, ShardStatus)):
            self._subscribe(topic, msg_type, lockstep, self._log_raw(topic))
        if graph["log_samples_interval"]:
            traffic = [(topics.SAMPLE_REQUESTS, SampleRequest)]
            traffic += [(topics.flow_samples(k), FlowSamples) for k in range(self.num_shards)]
            if self.sections["swimmers"]["controller"] == "external":
                traffic += [(topics.control_observation(k), ControlObservation) for k in range(self.num_shards)]
                traffic += [(topics.control_action(k), ControlAction) for k in range(self.num_shards)]
            for topic, msg_type in traffic:
                self._subscribe(topic, msg_type, lockstep, self._log_decimated(topic))

        self.step = 0
        self.changes: dict[int, tuple[StateChanges, Any, bytes]] = {}   # shard -> (changes, msg, raw)
        self.expected_arrivals: dict[int, dict[int, int]] = {}          # step -> shard -> count
        self.pending_arrivals: dict[int, dict[int, tuple[Any, bytes]]] = {}
        self.flushed_step = -1                 # arrivals of steps <= this are in the ArrivalLog
        self.processed_final = False
        self.clock_count = 0
        self.clock_time = None
        self.node_parameters: dict[str, dict[str, Any]] = {}
        self.printer = None
        self.last_checkpoint_version = None

        self.parameters_publisher.publish(fill(String(), parameters_record(
            self.get_name(), {**self.sections, "num_shards": self.num_shards,
                              "output_dir": str(self.folder), "resume": resume,
                              "resume_time": resume_time})))
        self.v0 = self.learner.version
        self.initial_q = self._publish_q(0, None, time=0.0, log=False)
        self.get_logger().info(f"Q {space.num_states}×{space.num_actions} version {self.v0}; "
                               f"logging to {self.folder / MCAP_NAME}")

    def _learner_from_log(self, path: str, resume_time: float, seed: int) -> Learner:
        """A learner holding the Q, version and step logged at ``resume_time`` in an MCAP log.

        The log has no arbitration generator state: it is seeded from the run
        seed exactly as a fresh learner's (:func:`split_seeds`), which the node
        logs. The learning parameters are this run's; the history starts at the
        resumed version (the earlier updates stay in the earlier log).
        """
        from ..core.learner import UpdateHistory
        from ..io.mcap_read import McapError
        from ..io.q_from_log import q_at_time

        space = self.state_space
        try:
            recorded = q_at_time(path, None if math.isinf(resume_time) else resume_time)
        except McapError as exc:
            raise ParameterError(f"parameter 'resume' = {path!r} is invalid: {exc}") from None
        except ValueError as exc:
            raise ParameterError(f"parameter 'resume_time' = {resume_time!r} is invalid: {exc}") from None
        if recorded.q.shape != (space.num_states, space.num_actions):
            raise ParameterError(f"parameter 'resume' = {path!r} is invalid: its Q is {recorded.q.shape}, "
                                 f"this state space needs {(space.num_states, space.num_actions)}")
        learner = Learner(space.num_states, space.num_actions, self.given["learning"],
                          rng=split_seeds(seed)["arbitration"])
        learner.resume_from(recorded.q, recorded.version)
        learner.history = UpdateHistory()
        learner.history.snapshot(recorded.version, recorded.step, recorded.q)
        log = self.get_logger()
        log.info(f"resumed from {path} at t = {recorded.time:.9g} s (resume_time {resume_time:g}): Q "
                 f"version {recorded.version}, step {recorded.step}; {recorded.recovery}")
        if not recorded.complete:
            log.warning(f"{path} is damaged: Q taken from its readable part ({recorded.recovery})")
        log.warning("a log holds no arbitration generator state: arbitration is seeded from "
                    f"run.seed = {seed} like a fresh learner's, not continued from the earlier run")
        return learner

    # -- subscriptions -----------------------------------------------------------
    def _subscribe(self, topic: str, msg_type: Any, qos: Any, callback: Any) -> None:
        self.logger.register_topic(topic, topics.type_of(topic), qos)
        self.create_subscription(msg_type, topic, callback, qos, raw=True)

    def _write(self, topic: str, data: bytes, stamp_ns: int | None = None) -> None:
        if self.logger.finished:
            return
        stamp = cdr_stamp_ns(data) if stamp_ns is None else stamp_ns
        with self.timed("log"):            # (inside "wait" when called from a callback)
            self.logger.write(topic, topics.type_of(topic), data, self.start_ns if stamp is None else stamp)

    def _log_raw(self, topic: str):
        def callback(data: bytes) -> None:
            self._write(topic, data)
        return callback

    def _log_decimated(self, topic: str):
        interval = self.graph["log_samples_interval"]

        def callback(data: bytes) -> None:
            step = cdr_step(data)
            if step is not None and step % interval == 0:
                self._write(topic, data)
        return callback

    def on_clock(self, data: bytes) -> None:
        stamp = cdr_stamp_ns(data)
        if stamp is not None:
            self.clock_time = max(self.clock_time or 0.0, stamp / 1e9)
        if self.clock_count % self.graph["log_clock_interval"] == 0:
            self._write(topics.CLOCK, data)
        self.clock_count += 1

    def on_reference(self, data: bytes) -> None:
        msg = deserialize_message(data, self._types["FlowDiagnostics"])
        if not (np.isfinite(msg.omega_rms) and msg.omega_rms > 0 and np.isfinite(msg.u_rms)):
            self.drop("reference statistics", f"omega_rms={msg.omega_rms}, u_rms={msg.u_rms}")
            return
        view = self.view
        view.u_rms, view.omega_rms = float(msg.u_rms), float(msg.omega_rms)
        view.tau_omega = 1.0 / view.omega_rms
        view.start_time = view.flow.time = float(msg.time)
        view.reference = _diagnostics_dict(msg)
        self.start_ns = nanoseconds_from_time(view.start_time)
        self._write(topics.FLOW_REFERENCE, data)

    def on_parameters(self, data: bytes) -> None:
        msg = deserialize_message(data, String)
        try:
            self.node_parameters.update(parameters_from_record(msg.data))
        except (ValueError, yaml.YAMLError) as exc:
            self.drop("parameters", str(exc))
            return
        self._write(topics.PARAMETERS, data, self.start_ns)

    def on_diagnostics(self, data: bytes) -> None:
        msg = deserialize_message(data, self._types["FlowDiagnostics"])
        self.view.flow_diagnostics.append({"step": int(msg.step), **_diagnostics_dict(msg)})
        self._write(topics.FLOW_DIAGNOSTICS, data)

    def on_state_changes(self, data: bytes) -> None:
        msg = deserialize_message(data, self._types["StateChanges"])
        what = f"StateChanges(step {msg.step}, shard {msg.shard_id})"
        try:
            changes = state_changes_from_message(msg, num_shards=self.num_shards, bounds=self.bounds,
                                                 num_states=self.state_space.num_states,
                                                 num_actions=self.state_space.num_actions)
            if self.processed_final:
                raise Rejected("the run is over")
            check_step(int(msg.step), self.step)
            if int(msg.shard_id) in self.changes:
                raise Rejected("a second message of this shard for this step")
        except Rejected as exc:
            self.drop(what, str(exc))
            return
        self.changes[int(msg.shard_id)] = (changes, msg, data)
        self._write(topics.STATE_CHANGES, data)

    def on_arrivals(self, data: bytes) -> None:
        msg = deserialize_message(data, self._types["Arrivals"])
        step, shard = int(msg.step), int(msg.shard_id)
        what = f"Arrivals(step {step}, shard {shard})"
        try:
            batch = arrivals_from_message(msg, num_shards=self.num_shards, bounds=self.bounds)
            if step <= self.flushed_step or step > self.step + 1:
                raise Rejected(f"{'stale' if step <= self.flushed_step else 'future'} step {step}; "
                               f"expecting steps {self.flushed_step + 1} to {self.step + 1}")
            if not len(batch):
                raise Rejected("no arrivals (a shard sends Arrivals only when it has some)")
            if shard in self.pending_arrivals.get(step, {}):
                raise Rejected("a second message of this shard for this step")
            expected = self.expected_arrivals.get(step, {}).get(shard)
            if expected is not None and expected != len(batch):
                raise Rejected(f"{len(batch)} arrivals, the shard reported {expected}")
        except Rejected as exc:
            self.drop(what, str(exc))
            return
        self.pending_arrivals.setdefault(step, {})[shard] = (batch, data)
        self._flush_arrivals()

    def _flush_arrivals(self) -> None:
        """Append, in step order, every step whose arrivals are all in (engine order within a step)."""
        while (step := self.flushed_step + 1) in self.expected_arrivals:
            expected = self.expected_arrivals[step]
            pending = self.pending_arrivals.get(step, {})
            if any(count and shard not in pending for shard, count in expected.items()):
                return
            batches = []
            for shard in sorted(pending):
                batch, data = pending[shard]
                if expected.get(shard, 0) != len(batch):       # sent by no shard of ours
                    self.drop(f"Arrivals(step {step}, shard {shard})", "count differs from the report")
                    continue
                batches.append(batch)
                self._write(topics.ARRIVALS, data)
            merged = concatenate_arrivals(batches)
            if len(merged):
                self.view.arrivals.append(merged.swimmer_id, merged.population, merged.release_time,
                                          merged.arrival_time)
            self.pending_arrivals.pop(step, None)
            del self.expected_arrivals[step]
            self.flushed_step = step

    # -- Q -----------------------------------------------------------------------
    def _publish_q(self, step: int, applied: Any, *, time: float, log: bool) -> Any:
        space = self.state_space
        record = q_matrix_record(self.learner, step, applied, space.state_labels, space.action_labels,
                                 time=time)
        msg = fill(self._QMatrix(), record)
        self.q_publisher.publish(msg)
        if log:
            self._write(topics.Q_MATRIX, serialize_message(msg), nanoseconds_from_time(time))
        return msg

    # -- the lockstep ------------------------------------------------------------
    def run(self) -> None:
        graph = self.graph
        from ..cli.train import ProgressPrinter

        self.printer = ProgressPrinter(stream=sys.stdout)
        while True:
            n = self.step
            if n == 1:
                self.reset_timings()             # the closing line covers iterations 1 ... end
            missing = lambda: sorted(set(range(self.num_shards)) - set(self.changes))  # noqa: E731
            self.spin_until(lambda: len(self.changes) == self.num_shards,
                            lambda: f"StateChanges(step {n}) from every shard (missing {missing()})")
            parts = [self.changes[k] for k in range(self.num_shards)]
            self.changes = {}
            batch = StateChanges.concatenate([p[0] for p in parts], step=n)
            time = float(parts[0][1].time)
            final = any(bool(p[1].final) for p in parts)
            if n == 0:                           # the initial Q, logged at t_0 (known from now on)
                set_stamp(self.initial_q, time)
                self._write(topics.Q_MATRIX, serialize_message(self.initial_q), nanoseconds_from_time(time))
            with self.timed("learn"):
                applied = self.learner.process(batch)
            self.processed_final = final
            self.step = n + 1
            version = self.learner.version
            with self.timed("publish"):
                self._publish_q(n, applied, time=time,
                                log=bool(len(applied)) or final or version % graph["log_q_interval"] == 0)
            self.expected_arrivals[n] = {k: int(p[1].num_arrivals) for k, p in enumerate(parts)}
            self._flush_arrivals()
            self.view.step_index = n + 1
            self.view.flow.time = time
            self._progress(n + 1, final)
            if graph["checkpoint_interval"] and (n + 1) % graph["checkpoint_interval"] == 0:
                self._checkpoint()
            if final:
                break
        self.spin_until(lambda: self.flushed_step >= n, lambda: "the arrivals of the last steps "
                        f"(reported but not received: steps > {self.flushed_step})",
                        timeout=min(self.timeout_s, 10.0))
        self.spin_for(0.3)                    # the last status, states and clock messages
        if self.clock_time is not None:
            self.view.flow.time = max(self.view.flow.time, self.clock_time)
        self.get_logger().info(f"done: {n + 1} steps, Q version {self.learner.version}, "
                               f"{len(self.view.arrivals)} arrivals, {self.dropped} message(s) dropped; "
                               f"{self.timings()}")

    def _progress(self, steps: int, final: bool) -> None:
        interval = self.graph["progress_interval"]
        if not interval or not (steps % interval == 0 or final) or not np.isfinite(self.view.tau_omega):
            return
        self.printer(self.view)

    def _checkpoint(self) -> None:
        if self.last_checkpoint_version == self.learner.version:
            return
        final_path = self.folder / CHECKPOINT_NAME
        temporary = self.folder / ("." + CHECKPOINT_NAME)
        self.learner.checkpoint(temporary)
        os.replace(temporary, final_path)
        self.last_checkpoint_version = self.learner.version

    # -- the end -------------------------------------------------------------------
    def close(self) -> None:
        """Finish the MCAP file, checkpoint Q, write the summary (idempotent; runs on signals too)."""
        if self._closed:
            return
        self._closed = True
        try:
            if not self.logger.finished:
                self._log_parameters()
        finally:
            self.logger.finish()
        self._checkpoint()
        self._write_outputs()

    def _log_parameters(self) -> None:
        """Every node's parameters as Metadata; per section and the reference statistics also as
        ``/turbswim/parameters`` messages, the records the engine's log holds (the report reads them)."""
        for node, values in sorted(self.node_parameters.items()):
            self.logger.write_parameters(node, _flatten(values))
        records = {}
        for section, values in self.sections.items():
            if section == "flow":                 # the flow solver's view (run.flow_state resolved)
                values = self.node_parameters.get("flow_solver", {}).get("flow", values)
            records[section] = values
        view = self.view
        if np.isfinite(view.omega_rms):
            records[REFERENCE_NODE] = {"u_rms": view.u_rms, "omega_rms": view.omega_rms,
                                       "tau_omega": view.tau_omega, "dimension": self.dim,
                                       "start_time": view.start_time}
        for node, values in records.items():
            self.logger.write_parameters(node, values)
            msg = fill(String(), parameters_record(node, values))
            self._write(topics.PARAMETERS, serialize_message(msg), self.start_ns)

    def _write_outputs(self) -> None:
        """Arrays beside the log, and the summary made from the MCAP log alone (the train CLI's report)."""
        from ..cli.train import write_report

        view, folder = self.view, self.folder
        view.arrivals.save(folder / "arrivals.csv")
        np.savez_compressed(folder / "q_history.npz", q=self.learner.q, **self.learner.history.to_arrays())
        run_folder.write_table(folder / "flow_diagnostics.csv", view.flow_diagnostics)
        try:
            write_report(folder / MCAP_NAME, folder, figures=False)
        except Exception as exc:               # a summary must never cost the log or the checkpoint
            self.get_logger().error(f"no summary written: {type(exc).__name__}: {exc}")


def _is_mcap(path: str) -> bool:
    """True when ``path`` is a file starting with the MCAP magic bytes (else: a checkpoint)."""
    from ..io.mcap_read import MAGIC

    try:
        with open(path, "rb") as handle:
            return handle.read(len(MAGIC)) == MAGIC
    except OSError:
        return False


def _diagnostics_dict(msg: Any) -> dict[str, float]:
    names = ("time", "dt", "energy", "enstrophy", "u_rms", "omega_rms", "tau_omega", "taylor_microscale",
             "reynolds_lambda", "kmax_eta", "injection_rate")
    return {name: float(getattr(msg, name)) for name in names}


def _flatten(values: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in values.items():
        if isinstance(value, dict):
            out.update(_flatten(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of the ``learner`` executable; returns the exit status (docs/protocol.md)."""
    return node_main(NODE_NAME, __doc__, LearnerNode, args)


if __name__ == "__main__":
    sys.exit(main())
