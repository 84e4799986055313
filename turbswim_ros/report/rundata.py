"""A run read back from its MCAP log alone: the arrays the figures and the summary need.

:func:`load_run` walks the file once with :class:`turbswim_ros.io.mcap_read.McapLog`
in file order, decoding CDR with :class:`~turbswim_ros.io.mcap_read.NumpyCdrDecoder`
(built from the schemas stored in the file; arrays come back as numpy), and
gathers, per topic of :mod:`turbswim_ros.topics`:

* arrivals (``/turbswim/arrivals``) into a :class:`~turbswim_ros.core.statistics.ArrivalLog`;
* Q matrices (``/turbswim/q_matrix``): versions, steps, times, the ``(n, S, A)``
  stack and the state/action labels, hence the control map over time;
* flow diagnostics (``/turbswim/flow/diagnostics``): scalar time series and the
  ``(n, K)`` spectra E(k);
* vorticity snapshots, swimmer states (shards of one step merged), parameters
  (``/turbswim/parameters``, completed from the ``parameters/<node>`` Metadata
  records) and the ``/clock``.

τ_Ω is taken from the parameters (node ``reference_statistics``, or any node
with a ``tau_omega``), else the mean of the logged diagnostics' ``tau_omega``.

Damaged files. A truncated or corrupted log is read up to its last intact
chunk, skipping damaged ones (:mod:`turbswim_ros.io.mcap_read`); the
:class:`RunData` then has ``complete = False`` and a ``recovery_message``
saying how many messages were recovered, the last good time and what was lost.
A file that is not MCAP, or an MCAP not written by turbswim_ros, raises
:class:`RefusedFile` with the reason.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from .. import topics
from ..core.statistics import MASTER, NAIVE, ArrivalLog, control_map_history
from ..core.survival import Trips, fleet_trips
from ..io.mcap_read import McapDecodeError, McapError, McapLog, RecoveryReport, metadata_values
from ..io.engine_log import REFERENCE_NODE
from ..io.records import parameters_from_record, time_from_stamp

_DIAGNOSTIC_SCALARS = ("step", "time", "dt", "energy", "enstrophy", "u_rms", "omega_rms", "tau_omega",
                       "taylor_microscale", "reynolds_lambda", "kmax_eta", "injection_rate")


class RefusedFile(Exception):
    """The file cannot be reported on: not MCAP, not a turbswim_ros log, or unreadable from the start."""


@dataclass
class VorticityField:
    """One logged vorticity snapshot: ``data[i, j]`` at ``x = i·h``, ``y = j·h``, ``h = decimation·L/n``."""

    step: int
    time: float
    dimension: int
    data: np.ndarray
    decimation: int
    slice: str
    box_size: tuple[float, float, float]

    @property
    def spacing(self) -> tuple[float, float]:
        """Grid spacing of the stored points along x and y."""
        return self.box_size[0] / self.data.shape[0], self.box_size[1] / self.data.shape[1]


@dataclass
class SwimmerSnapshot:
    """Every logged swimmer at one iteration (all shards merged), rows as in ``SwimmerStates``."""

    step: int
    time: float
    dimension: int
    swimmer_id: np.ndarray
    population: np.ndarray
    position: np.ndarray
    direction: np.ndarray
    target: np.ndarray
    state: np.ndarray
    action: np.ndarray


@dataclass
class RunData:
    """What a run's MCAP file holds, as arrays (see the module docstring)."""

    path: str
    recovery: RecoveryReport
    recovery_message: str
    complete: bool
    parameters: dict[str, dict[str, Any]] = field(default_factory=dict)
    topic_counts: dict[str, int] = field(default_factory=dict)
    start_time: float = math.nan
    end_time: float = math.nan
    clock: np.ndarray = field(default_factory=lambda: np.zeros(0))
    arrivals: ArrivalLog = field(default_factory=ArrivalLog)
    arrival_steps: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    q_versions: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    q_steps: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    q_times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    q_values: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 0)))
    state_labels: list[str] = field(default_factory=list)
    action_labels: list[str] = field(default_factory=list)
    q_updates: int | None = 0          # None at graph.log_level study (Q is decimated)
    state_changes: int | None = 0      # at study: from the shards' last ShardStatus
    shard_status: dict[int, Any] = field(default_factory=dict)   # shard -> its last ShardStatus
    diagnostics: dict[str, np.ndarray] = field(default_factory=dict)
    wavenumber: np.ndarray = field(default_factory=lambda: np.zeros(0))
    spectra: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    vorticity: list[VorticityField] = field(default_factory=list)
    swimmer_states: list[SwimmerSnapshot] = field(default_factory=list)
    decode_error: str = ""

    # ------------------------------------------------------------------ derived
    @property
    def dimension(self) -> int | None:
        """2 or 3, from the parameters or any logged message that says; ``None`` if unknown."""
        for node in (REFERENCE_NODE, "flow"):
            value = self.parameters.get(node, {}).get("dimension")
            if value in (2, 3):
                return int(value)
        for items in (self.vorticity, self.swimmer_states):
            if items:
                return int(items[0].dimension)
        if self.q_values.size:
            return 2 if self.q_values.shape[1] == 12 else 3
        return None

    @property
    def tau_omega(self) -> float:
        """τ_Ω = 1/ω_rms of the run (see :attr:`tau_omega_source`); NaN if nothing gives it."""
        return self._tau()[0]

    @property
    def tau_omega_source(self) -> str:
        return self._tau()[1]

    def _tau(self) -> tuple[float, str]:
        candidates = [REFERENCE_NODE] + sorted(set(self.parameters) - {REFERENCE_NODE})
        for node in candidates:
            value = self.parameters.get(node, {}).get("tau_omega")
            if isinstance(value, (int, float)) and value > 0 and math.isfinite(value):
                return float(value), f"parameters of {node}"
        tau = self.diagnostics.get("tau_omega")
        if tau is not None and tau.size and np.all(np.isfinite(tau)):
            return float(np.mean(tau)), "mean of the logged flow diagnostics"
        return math.nan, "unknown"

    @property
    def length(self) -> float:
        """Box side L."""
        value = self.parameters.get("flow", {}).get("length")
        if isinstance(value, (int, float)):
            return float(value)
        if self.vorticity:
            return float(self.vorticity[0].box_size[0])
        return 2.0 * math.pi

    def population(self, code: int) -> tuple[np.ndarray, np.ndarray]:
        """(arrival time, T) of population ``code`` (0 smart, 2 naive), sorted by arrival time."""
        times, T = self.arrivals.of_population(code)
        order = np.argsort(times, kind="stable")
        return times[order], T[order]

    @property
    def num_swimmers(self) -> int | None:
        """Swimmers per population (``swimmers.num_swimmers``); ``None`` if the parameters do not say."""
        value = self.parameters.get("swimmers", {}).get("num_swimmers")
        return int(value) if isinstance(value, (int, float)) and value >= 1 else None

    def trips(self, code: int) -> Trips:
        """Every trip of population ``code``: its arrivals, and one trip per swimmer in flight at the end.

        Swimmers are released at :attr:`start_time` (a run resumed from a Q
        checkpoint or log releases them afresh too) and re-released one step
        after each arrival; the in-flight trips are censored at
        :attr:`end_time`, the file's last time (t_N of the final ``/clock``, or
        the last good time of a damaged file, where arrivals lost in damaged
        chunks make some censored trips look older than they are).
        """
        if self.num_swimmers is None:
            raise ValueError("the log's parameters do not give swimmers.num_swimmers: "
                             "the trips in flight at the end are unknown")
        mask = self.arrivals.population == code
        return fleet_trips(self.arrivals.swimmer_id[mask], self.arrivals.release_time[mask],
                           self.arrivals.arrival_time[mask], self.num_swimmers, self.start_time,
                           self.end_time)

    @property
    def smart(self) -> tuple[np.ndarray, np.ndarray]:
        return self.population(MASTER)

    @property
    def naive(self) -> tuple[np.ndarray, np.ndarray]:
        return self.population(NAIVE)

    def control_maps(self) -> tuple[np.ndarray, np.ndarray]:
        """(times, maps (n, S)): the greedy action per state of every logged Q matrix."""
        if not self.q_values.size:
            return np.zeros(0), np.zeros((0, 0), np.int64)
        _, maps = control_map_history(self.q_steps, self.q_values)
        return self.q_times, maps

    def steady_state_start(self, fraction: float) -> float:
        """The time from which arrivals count for ⟨T⟩: ``start + fraction·(end − start)``."""
        if not 0.0 <= fraction < 1.0:
            raise ValueError(f"the steady-state fraction must lie in [0, 1), got {fraction!r}")
        return self.start_time + fraction * (self.end_time - self.start_time)


# ---------------------------------------------------------------------------- decoding helpers
def _array(value: Any, dtype: Any) -> np.ndarray:
    """A decoded sequence field (``bytes`` for ``uint8[]``, else a list) as a numpy array."""
    if isinstance(value, (bytes, bytearray, memoryview)):
        return np.frombuffer(bytes(value), dtype=np.uint8).astype(dtype)
    return np.asarray(value, dtype=dtype)


class _Collector:
    """Accumulates the decoded messages of each topic."""

    def __init__(self) -> None:
        self.parameters: dict[str, dict[str, Any]] = {}
        self.clock: list[float] = []
        self.arrivals: dict[str, list[np.ndarray]] = {k: [] for k in
                                                      ("swimmer_id", "population", "release_time",
                                                       "arrival_time", "step")}
        self.q: dict[str, list[Any]] = {"version": [], "step": [], "time": [], "values": []}
        self.labels: tuple[list[str], list[str]] | None = None
        self.q_updates = 0
        self.state_changes = 0
        self.shard_status: dict[int, Any] = {}      # shard -> its last ShardStatus
        self.diagnostics: dict[str, list[float]] = {k: [] for k in _DIAGNOSTIC_SCALARS}
        self.wavenumber: np.ndarray | None = None
        self.spectra: list[np.ndarray] = []
        self.vorticity: list[VorticityField] = []
        self.swimmers: dict[int, list[Any]] = {}
        self.first_ns: int | None = None
        self.last_ns: int | None = None
        self.counts: dict[str, int] = {}

    def add(self, topic: str, log_time_ns: int, msg: Any) -> None:
        self.counts[topic] = self.counts.get(topic, 0) + 1
        self.first_ns = log_time_ns if self.first_ns is None else min(self.first_ns, log_time_ns)
        self.last_ns = log_time_ns if self.last_ns is None else max(self.last_ns, log_time_ns)
        handler = _HANDLERS.get(topic)
        if handler is not None:
            handler(self, msg)

    def _parameters(self, msg: Any) -> None:
        for node, values in parameters_from_record(msg.data).items():
            self.parameters.setdefault(node, {}).update(values)

    def _clock(self, msg: Any) -> None:
        self.clock.append(time_from_stamp(msg.clock))

    def _arrivals(self, msg: Any) -> None:
        a = self.arrivals
        a["swimmer_id"].append(_array(msg.swimmer_id, np.uint64))
        a["population"].append(_array(msg.population, np.int64))
        a["release_time"].append(_array(msg.release_time, np.float64))
        a["arrival_time"].append(_array(msg.arrival_time, np.float64))
        a["step"].append(np.full(len(a["swimmer_id"][-1]), int(msg.step), np.int64))

    def _q_matrix(self, msg: Any) -> None:
        shape = (int(msg.num_states), int(msg.num_actions))
        values = _array(msg.values, np.float64)
        if values.size != shape[0] * shape[1]:
            return
        if self.labels is None:
            self.labels = (list(msg.state_labels), list(msg.action_labels))
        elif self.q["values"] and self.q["values"][-1].shape != shape:
            return                                   # a second learner shape: keep the first
        self.q["version"].append(int(msg.version))
        self.q["step"].append(int(msg.step))
        self.q["time"].append(time_from_stamp(msg.header.stamp))
        self.q["values"].append(values.reshape(shape))
        self.q_updates += len(msg.updated_swimmer)

    def _state_changes(self, msg: Any) -> None:
        self.state_changes += len(msg.swimmer_id)

    def _shard_status(self, msg: Any) -> None:
        last = self.shard_status.get(int(msg.shard_id))
        if last is None or int(msg.step) >= int(last.step):
            self.shard_status[int(msg.shard_id)] = msg

    def _diagnostics(self, msg: Any) -> None:
        k = _array(msg.wavenumber, np.float64)
        E = _array(msg.energy_spectrum, np.float64)
        for name in _DIAGNOSTIC_SCALARS:
            self.diagnostics[name].append(float(getattr(msg, name)))
        if self.wavenumber is None or self.wavenumber.shape == k.shape:
            self.wavenumber = k
            self.spectra.append(E)
        else:
            self.spectra.append(np.full(self.wavenumber.shape, np.nan))

    def _vorticity(self, msg: Any) -> None:
        shape = tuple(int(s) for s in msg.shape)
        data = _array(msg.data, np.float32)
        if len(shape) != 2 or data.size != shape[0] * shape[1]:
            return
        box = msg.box_size
        self.vorticity.append(VorticityField(int(msg.step), float(msg.time), int(msg.dimension),
                                             data.reshape(shape), int(msg.decimation), str(msg.slice),
                                             (float(box.x), float(box.y), float(box.z))))

    def _swimmers(self, msg: Any) -> None:
        self.swimmers.setdefault(int(msg.step), []).append(msg)


_HANDLERS = {
    topics.PARAMETERS: _Collector._parameters,
    topics.CLOCK: _Collector._clock,
    topics.ARRIVALS: _Collector._arrivals,
    topics.Q_MATRIX: _Collector._q_matrix,
    topics.STATE_CHANGES: _Collector._state_changes,
    topics.FLOW_DIAGNOSTICS: _Collector._diagnostics,
    topics.VORTICITY_SNAPSHOT: _Collector._vorticity,
    topics.SWIMMER_STATES: _Collector._swimmers,
    topics.SHARD_STATUS: _Collector._shard_status,
}
REPORT_TOPICS: tuple[str, ...] = tuple(_HANDLERS)
_ALWAYS_READ = (topics.PARAMETERS, topics.CLOCK)   # what the run's parameters and times rest on


def _merge_swimmer_states(step: int, messages: list[Any]) -> SwimmerSnapshot:
    messages = sorted(messages, key=lambda m: int(m.shard_id))
    dim = int(messages[0].dimension)

    def column(name: str, dtype: Any, width: int | None = None) -> np.ndarray:
        values = np.concatenate([_array(getattr(m, name), dtype) for m in messages])
        return values.reshape(-1, width) if width else values

    return SwimmerSnapshot(step, float(messages[0].time), dim, column("swimmer_id", np.uint64),
                           column("population", np.int64), column("position", np.float64, dim),
                           column("direction", np.float64, dim), column("target", np.float64, dim),
                           column("state", np.int64), column("action", np.int64))


def _describe(report: RecoveryReport, decode_error: str) -> str:
    text = report.message()
    if decode_error:
        text += f"; reading stopped at an undecodable message: {decode_error}"
    return text


def log_level(parameters: dict[str, dict[str, Any]]) -> str:
    """``graph.log_level`` of the run (an engine log names it under node ``graph``, a graph log under
    each node as ``graph.log_level``); ``full`` for logs written before it existed."""
    for node, values in parameters.items():
        level = values.get("log_level") if node == "graph" else values.get("graph.log_level")
        if isinstance(level, str):
            return level
    return "full"


def load_run(path: str | os.PathLike[str], topics: Iterable[str] | None = None) -> RunData:
    """Read a run's MCAP log (see the module docstring); :class:`RefusedFile` if it is not one.

    ``topics`` (default :data:`REPORT_TOPICS`) limits what is decoded, e.g. without
    the swimmer states when only arrivals are needed; the parameters and the ``/clock``
    (start and end times) are always read.
    """
    path = str(path)
    wanted = REPORT_TOPICS if topics is None else tuple(dict.fromkeys((*topics, *_ALWAYS_READ)))
    if not Path(path).is_file():
        raise RefusedFile(f"{path}: no such file")
    try:
        log = McapLog(path)
    except McapError as exc:            # not MCAP, foreign, or cut inside its header
        raise RefusedFile(str(exc)) from exc
    collector = _Collector()
    decode_error = ""
    with log:
        try:
            for message in log.messages(wanted, decode="numpy"):
                collector.add(message.topic, message.log_time_ns, message.decoded)
        except McapDecodeError as exc:
            decode_error = str(exc)
        report = log.report
        if not report.scanned:          # the walk ended early (decode error): finish counting
            report = log.scan()
        missing_parameters = not collector.parameters or not report.ok
        metadata = log.summary().metadata if missing_parameters else {}
    for name, values in metadata.items():
        if name.startswith("parameters/"):
            node = name.removeprefix("parameters/")
            for key, value in metadata_values(values).items():
                collector.parameters.setdefault(node, {}).setdefault(key, value)
    return _assemble(path, collector, report, decode_error)


def _assemble(path: str, c: _Collector, report: RecoveryReport, decode_error: str) -> RunData:
    run = RunData(path=path, recovery=report, recovery_message=_describe(report, decode_error),
                  complete=report.ok and not decode_error, parameters=c.parameters,
                  decode_error=decode_error, topic_counts=dict(c.counts))
    start = c.parameters.get(REFERENCE_NODE, {}).get("start_time")
    if c.first_ns is not None:
        # The run starts when the swimmers are released (the reference statistics say when),
        # not at the first logged message: messages without a header (parameters) carry time 0
        # and a spun-up flow's clock does not start at 0.
        run.start_time = float(start) if isinstance(start, (int, float)) else c.first_ns / 1e9
        run.end_time = c.last_ns / 1e9
    run.clock = np.asarray(c.clock, dtype=np.float64)
    if c.arrivals["swimmer_id"]:
        columns = {name: np.concatenate(parts) for name, parts in c.arrivals.items()}
        valid = np.isin(columns["population"], (MASTER, NAIVE)) & \
            (columns["arrival_time"] >= columns["release_time"])
        run.arrivals = ArrivalLog.from_arrays({k: v[valid] for k, v in columns.items() if k != "step"})
        run.arrival_steps = columns["step"][valid]
    if c.q["values"]:
        run.q_versions = np.asarray(c.q["version"], np.int64)
        run.q_steps = np.asarray(c.q["step"], np.int64)
        run.q_times = np.asarray(c.q["time"], np.float64)
        run.q_values = np.stack(c.q["values"])
        run.state_labels, run.action_labels = c.labels
    run.q_updates, run.state_changes = c.q_updates, c.state_changes
    run.shard_status = dict(c.shard_status)
    if log_level(c.parameters) == "study":     # no StateChanges logged; Q only every log_q_interval
        run.state_changes = (sum(int(s.state_changes) for s in c.shard_status.values())
                             if c.shard_status else None)
        run.q_updates = None
    if c.diagnostics["time"]:
        run.diagnostics = {k: np.asarray(v, dtype=np.float64) for k, v in c.diagnostics.items()}
        run.wavenumber = c.wavenumber
        run.spectra = np.stack(c.spectra)
    run.vorticity = c.vorticity
    run.swimmer_states = [_merge_swimmer_states(step, msgs) for step, msgs in sorted(c.swimmers.items())]
    return run


__all__ = ["REPORT_TOPICS", "RefusedFile", "RunData", "SwimmerSnapshot", "VorticityField", "load_run"]
