"""The in-process engine's MCAP log: the messages the node graph's learner logs, by the same policy.

:class:`EngineRecorder` follows an :class:`~turbswim_ros.core.engine.Engine`
run and writes, on the topics of :mod:`turbswim_ros.topics` and with their
types, what the graph's learner logs of the same run: what to log and when is
decided by one :class:`~.log_policy.LoggingPolicy`, which the graph's nodes
ask too, so both logs hold the same topics, the same number of messages per
topic and the same decoded contents (``docs/mcap.md`` lists the documented
differences: the graph adds each node's own parameter record and, on request,
the sample traffic; its ``ShardStatus`` counts dropped messages). Messages
are built by :mod:`.records`, CDR-encoded by :class:`.cdr.MessageEncoder` and
stored by :class:`~turbswim_ros.io.mcap_log.McapLogger` (ROS 2 profile,
``ros2msg`` schemas, ``cdr`` messages, crash safety as the graph's logs).

Time axis. Both MCAP timestamps of a message, ``log_time`` and
``publish_time``, are its *simulation* time in integer nanoseconds (its
``header.stamp``; parameters carry the start time), as a graph run on
``/clock`` records it.

When things are written, for iteration ``n`` at ``t_n``:

* at construction: the parameters of every section (Metadata
  ``parameters/<section>`` and ``/turbswim/parameters``), the reference
  statistics, the Q matrix as it stands (version ``v_0``), and the records
  that open the current iteration (:meth:`EngineRecorder.begin`);
* :meth:`EngineRecorder.record`, after each ``Engine.step()``: the state
  changes of every shard, its arrivals, the Q matrix and the shard status
  where the policy says so; then, unless it was the last iteration, the
  records opening the next one: ``/clock``, flow diagnostics, vorticity
  snapshot, swimmer states — each where the policy says so.

Recording reads the engine and never changes it (a test checks that a
recorded run equals an unrecorded one bitwise).
"""

from __future__ import annotations

import contextlib
import os
from typing import Any, Mapping

from .. import topics
from .cdr import MessageEncoder
from .log_policy import LoggingPolicy
from .mcap_log import McapLogger
from .records import (arrivals_record, clock_record, flow_diagnostics_record, nanoseconds_from_time,
                      parameters_record, q_matrix_record, reference_record, shard_status_record,
                      state_changes_record, swimmer_states_record, vorticity_snapshot_record)

#: Topics an engine run writes (every fixed topic of :mod:`turbswim_ros.topics` that it produces).
ENGINE_TOPICS: tuple[str, ...] = (
    topics.CLOCK, topics.PARAMETERS, topics.FLOW_REFERENCE, topics.STATE_CHANGES, topics.ARRIVALS,
    topics.Q_MATRIX, topics.FLOW_DIAGNOSTICS, topics.VORTICITY_SNAPSHOT, topics.SWIMMER_STATES,
    topics.SHARD_STATUS,
)

REFERENCE_NODE = "reference_statistics"
"""Parameter node holding the flow statistics that set V_s, B and ω₀ (u_rms, omega_rms, tau_omega)."""


def reference_parameters(u_rms: float, omega_rms: float, tau_omega: float, dimension: int,
                         start_time: float) -> dict[str, Any]:
    """The :data:`REFERENCE_NODE` record: the scales of a run and where it starts."""
    return {"u_rms": float(u_rms), "omega_rms": float(omega_rms), "tau_omega": float(tau_omega),
            "dimension": int(dimension), "start_time": float(start_time)}


def resolved_parameters(engine: Any) -> dict[str, dict[str, Any]]:
    """Every resolved parameter of an engine run, by section, plus its reference flow statistics.

    The engine's resolved sections (what ``params.yaml`` of a run folder
    holds) and :data:`REFERENCE_NODE` with the u_rms, ω_rms and τ_Ω = 1/ω_rms
    the swimmers and the report use.
    """
    out = {section: dict(values) for section, values in engine.sections.items()}
    out["flow"] = dict(engine.flow.params)
    out[REFERENCE_NODE] = reference_parameters(engine.u_rms, engine.omega_rms, engine.tau_omega,
                                               engine.flow.dim, engine.start_time)
    return out


class EngineRecorder(contextlib.AbstractContextManager):
    """Writes an engine run to an MCAP file in the ROS 2 profile (see the module docstring).

    ``policy`` defaults to the engine's (:attr:`Engine.logging_policy`, from
    its ``run`` and ``graph`` sections); ``parameters`` replaces
    :func:`resolved_parameters`; other keyword arguments go to
    :class:`~turbswim_ros.io.mcap_log.McapLogger` (``chunk_size``,
    ``compression``, ``flush_interval``, ``overwrite``...).

    Use as a context manager, or call :meth:`close` (idempotent).
    """

    def __init__(self, path: str | os.PathLike[str], engine: Any, *,
                 policy: LoggingPolicy | None = None,
                 parameters: Mapping[str, Mapping[str, Any]] | None = None,
                 **logger_options: Any) -> None:
        self.policy = LoggingPolicy.for_engine(engine) if policy is None else policy
        self.engine = engine
        self.path = path
        self._encoder = MessageEncoder()
        self._status = {s.shard_id: [0, 0] for s in engine.shards}   # cumulative changes, arrivals
        self.logger = McapLogger(path, **logger_options)
        try:
            for topic in ENGINE_TOPICS:
                self.logger.register_topic(topic, topics.type_of(topic))
            start_ns = nanoseconds_from_time(engine.flow.time)
            params = resolved_parameters(engine) if parameters is None else parameters
            for node, values in params.items():
                self.logger.write_parameters(node, values)
                self._write(topics.PARAMETERS, parameters_record(node, values), start_ns)
            self._write(topics.FLOW_REFERENCE, reference_record(
                engine.flow, engine.flow.reference_statistics, engine.tau_omega))
            learner, space = engine.learner, engine.state_space
            self._write(topics.Q_MATRIX, q_matrix_record(
                learner, engine.step_index, None, space.state_labels, space.action_labels,
                time=engine.flow.time))
            self.begin()
        except BaseException:
            self.logger.finish()
            raise

    # ------------------------------------------------------------------ context
    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def closed(self) -> bool:
        return self.logger.finished

    @property
    def counts(self) -> dict[str, int]:
        """Messages written per topic so far."""
        return self.logger.counts

    # ------------------------------------------------------------------ writing
    def _write(self, topic: str, record: Mapping[str, Any], time_ns: int | None = None) -> None:
        if time_ns is None:
            stamp = record["header"]["stamp"] if "header" in record else record["clock"]
            time_ns = int(stamp["sec"]) * 1_000_000_000 + int(stamp["nanosec"])
        data = self._encoder.encode(topics.type_of(topic), record)
        self.logger.write(topic, topics.type_of(topic), data, time_ns, time_ns)

    def begin(self) -> None:
        """The records that open the engine's current iteration ``n`` (at ``t_n``), per the policy."""
        engine, flow, policy = self.engine, self.engine.flow, self.policy
        n, time = engine.step_index, flow.time
        if policy.clock(n):
            self._write(topics.CLOCK, clock_record(time))
        if policy.diagnostics(n):
            k, E = flow.spectrum()
            diag = {**flow.diagnostics(), "time": time, "dt": flow.cfl_dt()}
            self._write(topics.FLOW_DIAGNOSTICS, flow_diagnostics_record(diag, k, E, n))
        if policy.snapshot(n):
            self._write(topics.VORTICITY_SNAPSHOT,
                        vorticity_snapshot_record(flow, n, policy.decimation(flow.n)))
        if policy.swimmer_states(n):
            for shard in engine.shards:
                self._write(topics.SWIMMER_STATES, swimmer_states_record(shard, n, time))

    def record(self, step_record: Any, *, final: bool | None = None) -> None:
        """Write what iteration ``step_record.step`` produced, then open the next iteration.

        ``final`` (default: ``step_record.final``) marks the run's last iteration.
        """
        if self.closed:
            raise RuntimeError(f"{self.path}: recorder already closed")
        engine, policy = self.engine, self.policy
        final = bool(step_record.final) if final is None else bool(final)
        step, time = int(step_record.step), float(step_record.time)
        for report, batch in zip(step_record.reports, step_record.shard_arrivals, strict=True):
            k = report.shard_id
            if policy.state_changes():
                self._write(topics.STATE_CHANGES, state_changes_record(
                    report.changes, time, shard_id=k, num_arrivals=report.num_arrivals, final=final))
            if report.num_arrivals:
                self._write(topics.ARRIVALS, arrivals_record(batch, step, time, k))
            counters = self._status[k]
            counters[0] += len(report.changes)
            counters[1] += report.num_arrivals
        applied = step_record.applied
        updates = 0 if applied is None else len(applied)
        if policy.q(engine.learner.version, updates, final):
            space = engine.state_space
            self._write(topics.Q_MATRIX, q_matrix_record(
                engine.learner, step, applied, space.state_labels, space.action_labels, time=time))
        if policy.status(step, final):
            for shard in engine.shards:
                changes, arrived = self._status[shard.shard_id]
                self._write(topics.SHARD_STATUS, shard_status_record(
                    step, time, shard.shard_id, len(engine.shards), 3 * shard.num_local, changes,
                    arrived, 0, control_fallbacks=0))
        if final:           # the end of the run, t_N: the file's last time
            self._write(topics.CLOCK, clock_record(engine.flow.time))
        else:
            self.begin()

    def run(self, *, steps: int | None = None, progress_every: int = 500) -> None:
        """:meth:`Engine.run` with every iteration recorded: ``steps`` iterations or ``run.duration``."""
        self.engine.run(steps=steps, progress_every=progress_every, on_step=self.record)

    def close(self) -> None:
        """Finish the file (idempotent)."""
        self.logger.finish()


__all__ = ["ENGINE_TOPICS", "EngineRecorder", "REFERENCE_NODE", "reference_parameters",
           "resolved_parameters"]
