"""Core objects as message dicts: one function per logged message type, no ROS import.

Each ``*_record`` function returns a ``dict`` whose keys are exactly the field
names of one ``msg/*.msg`` interface (nested types as nested dicts), with
numeric sequences as flat, C-ordered numpy arrays of the field's dtype
(``uint64[]`` → ``np.uint64``, ``float32[]`` → ``np.float32``, ...). The same
dicts feed two writers:

* :mod:`turbswim_ros.io.engine_log` CDR-encodes them (:class:`.cdr.NumpyCdrEncoder`)
  for the in-process engine's MCAP log;
* the rclpy nodes can fill their messages from them field by field
  (``msg.values = array_field(record["values"], np.float64)``), so the node
  graph and the engine log the same contents.

Conventions shared by every record:

* ``header.stamp`` is the *simulation* time (``/clock``), split as
  ``sec = floor(t)``, ``nanosec = round((t - sec)·1e9)`` clipped to
  ``[0, 1e9 - 1]`` (:func:`stamp_from_time`); ``header.frame_id`` is ``""``.
* State indices are ``uint16``; a swimmer without a sensed state (a master
  just released, a slave, a naive swimmer) and the ``next_state`` of a
  terminal state change (an arrival, shards use ``-1``) are written as
  :data:`NO_STATE` = 65535.
* Populations: 0 master (smart), 1 slave, 2 naive (``docs/architecture.md``).
"""

from __future__ import annotations

import math
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from ..core.statistics import MASTER, NAIVE, SLAVE

NO_STATE = 65535
"""``uint16`` written where a state index does not exist (shards hold ``-1`` there)."""

_NANOSECONDS_PER_SECOND = 1_000_000_000


# ---------------------------------------------------------------------------- time
def stamp_from_time(time: float) -> dict[str, int]:
    """``builtin_interfaces/Time`` of a simulation time ``t >= 0``: ``{sec, nanosec}``.

    ``sec = floor(t)``, ``nanosec = round((t - sec)·1e9)`` clipped to
    ``[0, 999 999 999]`` (so ``t = 1.9999999999`` gives ``1 s 999999999 ns``,
    never ``1 s 1e9 ns``).
    """
    t = float(time)
    if not (math.isfinite(t) and t >= 0.0):
        raise ValueError(f"simulation time must be finite and >= 0 to be a ROS stamp, got {time!r}")
    sec = math.floor(t)
    nanosec = min(max(round((t - sec) * 1e9), 0), _NANOSECONDS_PER_SECOND - 1)
    return {"sec": int(sec), "nanosec": int(nanosec)}


def nanoseconds_from_stamp(stamp: Mapping[str, int] | Any) -> int:
    """Integer nanoseconds of a ``{sec, nanosec}`` stamp (dict or decoded message)."""
    sec = stamp["sec"] if isinstance(stamp, Mapping) else stamp.sec
    nanosec = stamp["nanosec"] if isinstance(stamp, Mapping) else stamp.nanosec
    return int(sec) * _NANOSECONDS_PER_SECOND + int(nanosec)


def nanoseconds_from_time(time: float) -> int:
    """The MCAP timestamp (integer ns) of a simulation time, equal to its header stamp."""
    return nanoseconds_from_stamp(stamp_from_time(time))


def time_from_stamp(stamp: Mapping[str, int] | Any) -> float:
    """Simulation time in seconds of a stamp (to 1 ns)."""
    return nanoseconds_from_stamp(stamp) / 1e9


def header(time: float) -> dict[str, Any]:
    """``std_msgs/Header`` at simulation time ``time`` with an empty ``frame_id``."""
    return {"stamp": stamp_from_time(time), "frame_id": ""}


# ---------------------------------------------------------------------------- helpers
def _state_indices(states: np.ndarray) -> np.ndarray:
    """State indices as ``uint16``, with negative (absent) states mapped to :data:`NO_STATE`."""
    states = np.asarray(states, dtype=np.int64).ravel()
    if states.size and states.max() >= NO_STATE:
        raise ValueError(f"state index {int(states.max())} does not fit uint16 below NO_STATE = {NO_STATE}")
    return np.where(states < 0, NO_STATE, states).astype(np.uint16)


def _flat(values: Any, dtype: Any) -> np.ndarray:
    return np.ascontiguousarray(values, dtype=dtype).reshape(-1)


# ---------------------------------------------------------------------------- records
def state_changes_record(changes: Any, time: float, *, shard_id: int = 0, num_arrivals: int = 0,
                         final: bool = False) -> dict[str, Any]:
    """``StateChanges`` of one shard from a :class:`~turbswim_ros.core.qlearning.StateChanges`.

    ``num_arrivals``: the entries of the shard's ``Arrivals`` message of the
    same iteration (0: none sent); ``final``: the run's last iteration.
    """
    return {
        "header": header(time),
        "step": int(changes.step),
        "time": float(time),
        "shard_id": int(shard_id),
        "swimmer_id": _flat(changes.swimmer_id, np.uint64),
        "previous_state": _state_indices(changes.previous_state),
        "action": _flat(changes.action, np.uint16),
        "next_state": _state_indices(changes.next_state),
        "reward": _flat(changes.reward, np.float64),
        "terminal": _flat(changes.terminal, np.bool_),
        "num_arrivals": int(num_arrivals),
        "final": bool(final),
    }


def arrivals_record(arrivals: Any, step: int, time: float, shard_id: int = 0) -> dict[str, Any]:
    """``Arrivals`` of one shard from a :class:`~turbswim_ros.core.shard.Arrivals` batch."""
    return {
        "header": header(time),
        "step": int(step),
        "time": float(time),
        "shard_id": int(shard_id),
        "swimmer_id": _flat(arrivals.swimmer_id, np.uint64),
        "population": _flat(arrivals.population, np.uint8),
        "release_time": _flat(arrivals.release_time, np.float64),
        "arrival_time": _flat(arrivals.arrival_time, np.float64),
    }


def q_matrix_record(learner: Any, step: int, applied: Any, state_labels: Sequence[str],
                    action_labels: Sequence[str], *, time: float) -> dict[str, Any]:
    """``QMatrix``: the learner's current Q and version, with the updates ``applied`` at ``step``.

    ``applied`` is the :class:`~turbswim_ros.core.learner.AppliedUpdates` of
    that iteration, or ``None`` (the initial matrix, version 0, no update).
    ``time`` is the simulation time of iteration ``step`` (the stamp).
    """
    q = np.asarray(learner.q, dtype=np.float64)
    num_states, num_actions = q.shape
    if len(state_labels) != num_states or len(action_labels) != num_actions:
        raise ValueError(f"Q is {num_states}×{num_actions} but there are {len(state_labels)} state "
                         f"and {len(action_labels)} action labels")
    if applied is None:
        swimmer = state = action = reward = ()
    else:
        swimmer, state, action, reward = applied.swimmer_id, applied.state, applied.action, applied.reward
    return {
        "header": header(time),
        "version": int(learner.version),
        "step": int(step),
        "num_states": int(num_states),
        "num_actions": int(num_actions),
        "values": _flat(q, np.float64),
        "state_labels": [str(s) for s in state_labels],
        "action_labels": [str(a) for a in action_labels],
        "updated_swimmer": _flat(swimmer, np.uint64),
        "updated_state": _state_indices(state),
        "updated_action": _flat(action, np.uint16),
        "updated_reward": _flat(reward, np.float64),
    }


_DIAGNOSTIC_FIELDS = ("energy", "enstrophy", "u_rms", "omega_rms", "tau_omega", "taylor_microscale",
                      "reynolds_lambda", "kmax_eta", "injection_rate")


def flow_diagnostics_record(diag: Mapping[str, float], k: np.ndarray, E: np.ndarray,
                            step: int) -> dict[str, Any]:
    """``FlowDiagnostics`` from :meth:`Flow.diagnostics` (``time``, ``dt`` and the scalars) and ``E(k)``.

    ``diag["dt"]`` must be the step the flow takes *next* (the message's
    meaning); a missing scalar is an error, so a renamed diagnostic cannot
    silently log zeros.
    """
    missing = [name for name in ("time", "dt") + _DIAGNOSTIC_FIELDS if name not in diag]
    if missing:
        raise KeyError(f"flow diagnostics lack {', '.join(missing)}")
    k, E = _flat(k, np.float64), _flat(E, np.float64)
    if k.shape != E.shape:
        raise ValueError(f"wavenumber and energy_spectrum differ in length: {k.size} vs {E.size}")
    out: dict[str, Any] = {"header": header(diag["time"]), "step": int(step),
                           "time": float(diag["time"]), "dt": float(diag["dt"])}
    out.update({name: float(diag[name]) for name in _DIAGNOSTIC_FIELDS})
    out["wavenumber"] = k
    out["energy_spectrum"] = E
    return out


def reference_record(flow: Any, reference: Mapping[str, float], tau_omega: float) -> dict[str, Any]:
    """``FlowDiagnostics`` of the reference statistics that set V_s, B and ω₀ (step 0, at the run's
    start time ``flow.time``, with the flow's next CFL step and its E(k) there)."""
    k, E = flow.spectrum()
    diag = {**reference, "time": flow.time, "dt": flow.cfl_dt(), "tau_omega": tau_omega}
    return flow_diagnostics_record(diag, k, E, 0)


def shard_status_record(step: int, time: float, shard_id: int, num_shards: int, num_swimmers: int,
                        state_changes: int, arrivals: int, dropped: int = 0,
                        rejected: Iterable[tuple[str, str, int]] = (), control_fallbacks: int = 0,
                        controller_nodes: Iterable[str] = ()) -> dict[str, Any]:
    """``ShardStatus``: cumulative counters of one shard up to iteration ``step``.

    ``rejected``: ``(topic, reason, count)`` of the messages the shard refused
    (``Rejections.rows()`` of :mod:`turbswim_ros.nodes.input_checks`; the engine has none).
    ``control_fallbacks``: iterations steered naive for want of an external controller's
    answer; ``controller_nodes``: the nodes last seen publishing its ControlAction (the engine:
    0 and none).
    """
    rows = list(rejected)
    return {"header": header(time), "step": int(step), "shard_id": int(shard_id),
            "num_shards": int(num_shards), "num_swimmers": int(num_swimmers),
            "state_changes": int(state_changes), "arrivals": int(arrivals),
            "dropped_messages": int(dropped),
            "rejected_topic": [str(row[0]) for row in rows], "rejected_reason": [str(row[1]) for row in rows],
            "rejected_count": np.array([int(row[2]) for row in rows], dtype=np.uint64),
            "control_fallbacks": int(control_fallbacks),
            "controller_nodes": [str(name) for name in controller_nodes]}


SLICE_FULL = "full"
"""2D: the whole ω_z field."""
SLICE_Z0_OMEGA_Z = "z=0 omega_z"
"""3D: the plane z = 0 of the component ω_z (signed, like the 2D field, so one diverging colour map fits both)."""


def vorticity_snapshot_record(flow: Any, step: int, decimation: int = 1) -> dict[str, Any]:
    """``VorticitySnapshot`` of a :class:`~turbswim_ros.core.flow.Flow` at its current time.

    2D: the full field ω_z (``slice = "full"``). 3D: the plane ``z = 0``
    (grid index 0) of the component ω_z (``slice = "z=0 omega_z"``): signed,
    so it reads like the 2D figure; |ω| would hide the sense of rotation. Both
    keep every ``decimation``-th point along x and y, as float32.
    """
    decimation = int(decimation)
    if decimation < 1:
        raise ValueError(f"decimation must be >= 1, got {decimation}")
    vorticity = flow.vorticity()
    if flow.dim == 2:
        plane, which = vorticity[::decimation, ::decimation], SLICE_FULL
    else:
        plane, which = vorticity[2, ::decimation, ::decimation, 0], SLICE_Z0_OMEGA_Z
    plane = np.ascontiguousarray(plane, dtype=np.float32)
    length = float(flow.length)
    return {
        "header": header(flow.time),
        "step": int(step),
        "time": float(flow.time),
        "dimension": int(flow.dim),
        "shape": np.asarray(plane.shape, dtype=np.uint32),
        "box_size": {"x": length, "y": length, "z": length if flow.dim == 3 else 0.0},
        "decimation": decimation,
        "slice": which,
        "data": plane.reshape(-1),
    }


def swimmer_states_record(shard: Any, step: int, time: float) -> dict[str, Any]:
    """``SwimmerStates`` of a :class:`~turbswim_ros.core.shard.SwimmerShard`: masters, slaves, naive.

    Rows are the masters (population 0), then their slaves (1), then the naive
    swimmers (2), each in global-id order. Masters carry their sensed state
    (:data:`NO_STATE` before the first sensing after a release) and held
    action; slaves and naive swimmers sense no state (:data:`NO_STATE`) and
    swim along T̂ (action 0).
    """
    count, dim = shard.num_local, shard.dim
    populations = shard.populations
    zeros = np.zeros(count, dtype=np.int64)
    return {
        "header": header(time),
        "step": int(step),
        "time": float(time),
        "shard_id": int(shard.shard_id),
        "dimension": int(dim),
        "swimmer_id": _flat(np.concatenate([p.ids for p in populations]), np.uint64),
        "population": np.repeat(np.array([MASTER, SLAVE, NAIVE], dtype=np.uint8), count),
        "position": _flat(np.concatenate([p.position for p in populations]), np.float64),
        "direction": _flat(np.concatenate([p.direction for p in populations]), np.float64),
        "target": _flat(np.concatenate([p.target for p in populations]), np.float64),
        "state": _state_indices(np.concatenate([shard.state, zeros - 1, zeros - 1])),
        "action": _flat(np.concatenate([shard.action, zeros, zeros]), np.uint16),
    }


def clock_record(time: float) -> dict[str, Any]:
    """``rosgraph_msgs/Clock`` at simulation time ``time``."""
    return {"clock": stamp_from_time(time)}


def plain(value: Any) -> Any:
    """numpy scalars/arrays and tuples as plain Python values (for YAML and JSON)."""
    if isinstance(value, Mapping):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


def parameters_record(node_name: str, params_dict: Mapping[str, Any]) -> dict[str, Any]:
    """``std_msgs/String`` whose ``data`` is the ROS 2 parameter-file YAML of one node.

    ``data`` reads ``<node_name>: {ros__parameters: {...}}``, the layout of a
    ``--params-file``, so a logged run's parameters can be fed back to the nodes.
    """
    import yaml

    document = {str(node_name): {"ros__parameters": plain(dict(params_dict))}}
    return {"data": yaml.safe_dump(document, sort_keys=False, allow_unicode=True)}


def parameters_from_record(data: str) -> dict[str, dict[str, Any]]:
    """Inverse of :func:`parameters_record`: ``{node_name: {parameter: value}}``."""
    import yaml

    document = yaml.safe_load(data) or {}
    if not isinstance(document, dict):
        raise ValueError("a parameters message must hold a YAML mapping of node names")
    out: dict[str, dict[str, Any]] = {}
    for node, body in document.items():
        values = body.get("ros__parameters", body) if isinstance(body, dict) else {}
        out[str(node)] = dict(values or {})
    return out


__all__ = [
    "NO_STATE", "SLICE_FULL", "SLICE_Z0_OMEGA_Z", "arrivals_record", "clock_record",
    "flow_diagnostics_record", "header", "nanoseconds_from_stamp", "nanoseconds_from_time",
    "parameters_from_record", "parameters_record", "plain", "q_matrix_record", "stamp_from_time",
    "state_changes_record", "swimmer_states_record", "time_from_stamp", "vorticity_snapshot_record",
]
