"""The in-process engine writes the same MCAP log as the ROS 2 node graph.

:class:`EngineRecorder` follows an :class:`~turbswim_ros.core.engine.Engine`
run and writes, on the topics of :mod:`turbswim_ros.topics` and with their
types, what the graph's learner logs: the parameters, every state change,
arrival and Q-matrix update, and at chosen intervals the flow diagnostics with
E(k), vorticity snapshots, the swimmers' states and ``/clock``. Messages are
built by :mod:`.records`, CDR-encoded by :class:`.cdr.NumpyCdrEncoder` (the
bytes of ``mcap-ros2-support``'s serializer, array by array) from the
``ros2msg`` schema text of :mod:`.msg_schema`, and stored by
:class:`~turbswim_ros.io.mcap_log.McapLogger`, so profile (``ros2``), schema
encoding (``ros2msg``), message encoding (``cdr``), channel metadata and crash
safety are those of the graph's logs. A run's MCAP file is then the single
source of its report (:mod:`turbswim_ros.report`) whichever way it ran.

Time axis. Both MCAP timestamps of a message, ``log_time`` and
``publish_time``, are its *simulation* time in integer nanoseconds (equal to
its ``header.stamp``; parameters carry the start time). The file's time axis is
therefore simulation time, as a graph run on ``/clock`` records it: a replay
(``ros2 bag play``, Foxglove, the replay node) paces by simulated seconds, and
the report reads times without a wall-clock offset.

When things are written, for iteration ``n`` (``docs/architecture.md``):

* at construction, at the engine's current iteration: the parameters (as
  Metadata ``parameters/<node>`` and on ``/turbswim/parameters``), the Q
  matrix as it stands (version 0 for a fresh learner), and the periodic
  records below;
* :meth:`EngineRecorder.record`, after each ``Engine.step()``: the state
  changes (one message per shard that has state changes or arrivals, with
  ``num_arrivals``; every shard on the final iteration, ``final = True``),
  the arrivals (one message per shard that has any), all stamped ``t_n``, and,
  if the learner applied an update, the Q matrix (``version`` = iterations
  processed, ``step`` = ``n``); then, for the state reached (iteration
  ``n + 1`` at ``t_{n+1}``), ``/clock`` and flow diagnostics every
  ``diagnostics_interval`` iterations, a vorticity snapshot every
  ``snapshot_interval`` and the swimmer states every
  ``swimmer_state_interval``;
* :meth:`EngineRecorder.close`: a last ``/clock`` at the end time, then the
  file is finished.

Recording reads the engine and never changes it (a test checks that a
recorded run equals an unrecorded one bitwise).
"""

from __future__ import annotations

import os
from typing import Any, Callable, Mapping

import numpy as np

from .. import topics
from .cdr import NumpyCdrEncoder
from .mcap_log import McapLogger
from .msg_schema import schema_text, type_name_from_short
from .records import (arrivals_record, clock_record, flow_diagnostics_record,
                      nanoseconds_from_time, parameters_record, q_matrix_record,
                      state_changes_record, swimmer_states_record, vorticity_snapshot_record)

#: Topics an engine run writes (all fixed topics of :mod:`turbswim_ros.topics` that it produces).
ENGINE_TOPICS: tuple[str, ...] = (
    topics.CLOCK, topics.PARAMETERS, topics.STATE_CHANGES, topics.ARRIVALS, topics.Q_MATRIX,
    topics.FLOW_DIAGNOSTICS, topics.VORTICITY_SNAPSHOT, topics.SWIMMER_STATES,
)

REFERENCE_NODE = "reference_statistics"
"""Parameter node holding the flow statistics that set V_s, B and ω₀ (u_rms, omega_rms, tau_omega)."""


class CdrEncoder:
    """CDR encoders of message types built from their ``ros2msg`` schema text (cached per type)."""

    def __init__(self) -> None:
        self._encoders: dict[str, NumpyCdrEncoder] = {}

    def encode(self, type_name: str, record: Mapping[str, Any]) -> bytes:
        """The CDR bytes of ``record`` (a :mod:`.records` dict) as message type ``type_name``."""
        full = type_name_from_short(type_name)
        encoder = self._encoders.get(full)
        if encoder is None:
            encoder = NumpyCdrEncoder(full, schema_text(full))
            self._encoders[full] = encoder
        data = encoder(record)
        # DDS sends CDR payloads padded with zeros to a multiple of 4 bytes, and the learner logs
        # what it receives; padding here makes the engine's logs byte-identical to the graph's.
        return data + bytes(-len(data) % 4)


def resolved_parameters(engine: Any) -> dict[str, dict[str, Any]]:
    """Every resolved parameter of an engine run, by section, plus its reference flow statistics.

    Sections ``run``, ``flow``, ``swimmers``, ``states``, ``learning`` with
    defaults filled in (what ``params.yaml`` of a run folder holds), and
    :data:`REFERENCE_NODE` with the u_rms, ω_rms and τ_Ω = 1/ω_rms the
    swimmers and the report use.
    """
    from ..core import engine as engine_module
    from ..core import learner as learner_module
    from ..core import shard as shard_module
    from ..core.params import resolve
    from ..core.states import parameters as state_parameters

    sections = engine_module.validate_config(engine.config)
    return {
        "run": engine.run_params.as_dict(),
        "flow": dict(engine.flow.params),
        "swimmers": resolve(shard_module.PARAMETERS, sections["swimmers"]).as_dict(),
        "states": resolve(state_parameters(engine.flow.dim), sections["states"]).as_dict(),
        "learning": resolve(learner_module.PARAMETERS, sections["learning"]).as_dict(),
        REFERENCE_NODE: {"u_rms": float(engine.u_rms), "omega_rms": float(engine.omega_rms),
                         "tau_omega": float(engine.tau_omega), "dimension": int(engine.flow.dim),
                         "start_time": float(engine.start_time)},
    }


def _interval(value: int | None, default: int, name: str) -> int:
    value = default if value is None else value
    if isinstance(value, bool) or int(value) != value or int(value) < 1:
        raise ValueError(f"{name} must be a positive number of iterations, got {value!r}")
    return int(value)


class EngineRecorder:
    """Writes an engine run to an MCAP file in the ROS 2 profile (see the module docstring).

    ``swimmer_state_interval``, ``snapshot_interval`` and ``diagnostics_interval``
    are in iterations; by default diagnostics (and ``/clock``) and swimmer
    states follow ``run.diagnostics_interval`` and snapshots come every fifth
    diagnostics. ``decimation`` of the vorticity snapshots defaults to keeping
    at most 128 points per side. ``parameters`` replaces
    :func:`resolved_parameters`; other keyword arguments go to
    :class:`~turbswim_ros.io.mcap_log.McapLogger` (``chunk_size``,
    ``compression``, ``flush_interval``, ``overwrite``...).

    Use as a context manager, or call :meth:`close` (idempotent).
    """

    def __init__(self, path: str | os.PathLike[str], engine: Any, *,
                 swimmer_state_interval: int | None = None, snapshot_interval: int | None = None,
                 diagnostics_interval: int | None = None, decimation: int | None = None,
                 parameters: Mapping[str, Mapping[str, Any]] | None = None,
                 **logger_options: Any) -> None:
        base = int(engine.run_params.diagnostics_interval)
        self.diagnostics_interval = _interval(diagnostics_interval, base, "diagnostics_interval")
        self.snapshot_interval = _interval(snapshot_interval, 5 * base, "snapshot_interval")
        self.swimmer_state_interval = _interval(swimmer_state_interval, base, "swimmer_state_interval")
        self.decimation = _interval(decimation, max(1, engine.flow.n // 128), "decimation")
        self.engine = engine
        self.path = path
        self._encoder = CdrEncoder()
        self._last_clock_ns: int | None = None
        self.logger = McapLogger(path, **logger_options)
        try:
            for topic in ENGINE_TOPICS:
                self.logger.register_topic(topic, topics.type_of(topic))
            start_ns = nanoseconds_from_time(engine.flow.time)
            params = resolved_parameters(engine) if parameters is None else parameters
            for node, values in params.items():
                self.logger.write_parameters(node, values)
                self._write(topics.PARAMETERS, parameters_record(node, values), start_ns)
            learner, space = engine.learner, engine.state_space
            self._write(topics.Q_MATRIX, q_matrix_record(
                learner, engine.step_index, None, space.state_labels, space.action_labels,
                time=engine.flow.time))
            self._record_state()
        except BaseException:
            self.logger.finish()
            raise

    # ------------------------------------------------------------------ context
    def __enter__(self) -> EngineRecorder:
        return self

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

    def _clock(self, time: float) -> None:
        time_ns = nanoseconds_from_time(time)
        if self._last_clock_ns is None or time_ns > self._last_clock_ns:
            self._write(topics.CLOCK, clock_record(time), time_ns)
            self._last_clock_ns = time_ns

    def _by_shard(self, swimmer_id: np.ndarray) -> list[tuple[int, np.ndarray]]:
        """``(shard id, row indices)`` of the rows each shard owns, for shards that own any."""
        out = []
        for shard in self.engine.shards:
            ids = shard.master.ids                    # a contiguous range of global ids
            if not ids.size or not swimmer_id.size:
                continue
            rows = np.flatnonzero((swimmer_id >= ids[0]) & (swimmer_id <= ids[-1]))
            if rows.size:
                out.append((shard.shard_id, rows))
        return out

    def record(self, step_record: Any, *, final: bool = False) -> None:
        """Write what iteration ``step_record.step`` produced, then the periodic records of the new state.

        ``final`` marks the run's last iteration (``StateChanges.final``).
        """
        if self.closed:
            raise RuntimeError(f"{self.path}: recorder already closed")
        engine = self.engine
        step, time = int(step_record.step), float(step_record.time)
        changes, arrivals = step_record.state_changes, step_record.arrivals
        change_rows = dict(self._by_shard(changes.swimmer_id))
        arrival_rows = dict(self._by_shard(arrivals.swimmer_id))
        for shard in engine.shards:
            # a shard reports when it has state changes or arrivals, and every shard on the last iteration
            k = shard.shard_id
            if k not in change_rows and k not in arrival_rows and not final:
                continue
            rows = change_rows.get(k, np.zeros(0, np.int64))
            self._write(topics.STATE_CHANGES, state_changes_record(
                changes.take(rows), time, shard_id=k, num_arrivals=len(arrival_rows.get(k, ())),
                final=final))
        for shard_id, rows in arrival_rows.items():
            part = type(arrivals)(*(getattr(arrivals, name)[rows] for name in
                                    ("swimmer_id", "population", "release_time", "arrival_time")))
            self._write(topics.ARRIVALS, arrivals_record(part, step, time, shard_id))
        if step_record.applied is not None and len(step_record.applied):
            space = engine.state_space
            self._write(topics.Q_MATRIX, q_matrix_record(
                engine.learner, step, step_record.applied, space.state_labels, space.action_labels,
                time=time))
        self._record_state()

    def _record_state(self) -> None:
        """The periodic records of the engine's current state (iteration ``step_index`` at ``flow.time``)."""
        engine, flow = self.engine, self.engine.flow
        n, time = engine.step_index, flow.time
        if n % self.diagnostics_interval == 0:
            self._clock(time)
            diag = {**flow.diagnostics(), "time": time, "dt": flow.cfl_dt()}
            k, E = flow.spectrum()
            self._write(topics.FLOW_DIAGNOSTICS, flow_diagnostics_record(diag, k, E, n))
        if n % self.snapshot_interval == 0:
            self._write(topics.VORTICITY_SNAPSHOT, vorticity_snapshot_record(flow, n, self.decimation))
        if n % self.swimmer_state_interval == 0:
            for shard in engine.shards:
                if shard.num_local:
                    self._write(topics.SWIMMER_STATES, swimmer_states_record(shard, n, time))

    def run(self, *, steps: int | None = None, progress_every: int = 500) -> None:
        """:meth:`Engine.run` with every iteration recorded: ``steps`` iterations or ``run.duration``."""
        engine, done = self.engine, 0

        def more() -> bool:
            return (done < steps) if steps is not None else (engine.flow.time < engine.end_time)

        while more():
            record = engine.step()
            done += 1
            self.record(record, final=not more())
            if engine.progress is not None and done % progress_every == 0:
                engine.progress(engine)

    def close(self) -> None:
        """Write a last ``/clock`` at the engine's current time and finish the file (idempotent)."""
        if self.closed:
            return
        try:
            self._clock(self.engine.flow.time)
        finally:
            self.logger.finish()


__all__ = ["CdrEncoder", "ENGINE_TOPICS", "EngineRecorder", "REFERENCE_NODE", "resolved_parameters"]
