"""Messages <-> arrays for the node graph: QoS, fast fills, decoding with validation.

Filling. Every message of the graph is filled from the dict that
:mod:`turbswim_ros.io.records` builds from a core object (the same dicts the
in-process engine's MCAP log encodes), so nodes and engine log cannot drift
apart. :func:`fill` copies a record into an rclpy message: numeric arrays
through ``array.array.frombytes`` (one memcpy, :func:`turbswim_ros.nodes.array_field`),
``bool[]`` as a list, nested records recursively.

Decoding. Messages arriving from outside a node are checked before use
(:class:`Rejected` says why): array lengths against the shard's swimmer count,
finite values, known swimmer ids, state and action ranges. Received arrays
are read with ``np.frombuffer`` (no copy, :func:`turbswim_ros.nodes.ndarray_from_field`).

QoS (``docs/protocol.md``): every topic is reliable; the lockstep topics keep
the last :data:`LOCKSTEP_DEPTH` messages (the protocol never has more than two
in flight per publisher, so nothing is ever dropped for lack of history); the
reference statistics, the Q matrix and the parameters are ``transient_local``,
so a node that starts late still receives them.

No rclpy import at module level: the QoS helpers import it when called, so
the pure helpers here can be tested without ROS.
"""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from ..core.qlearning import StateChanges
from ..core.shard import Arrivals
from ..core.statistics import MASTER, NAIVE
from ..io.records import NO_STATE, header
from . import array_field, ndarray_from_field

LOCKSTEP_DEPTH = 1000
"""History depth of the lockstep topics (KEEP_LAST; at most two messages are ever in flight)."""
LATCHED_DEPTH = 1
"""History depth of the transient_local topics holding one current value (reference, parameters)."""
Q_DEPTH = 1000
"""History depth of the Q matrix topic (transient_local: a late shard still gets the current version)."""


class Rejected(ValueError):
    """A message from outside that a node drops (the text says why)."""


# ---------------------------------------------------------------------------- QoS
def lockstep_qos() -> Any:
    """Reliable, volatile, KEEP_LAST(:data:`LOCKSTEP_DEPTH`): the per-step topics."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=LOCKSTEP_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


def latched_qos(depth: int = LATCHED_DEPTH) -> Any:
    """Reliable, transient_local, KEEP_LAST(``depth``): values a late joiner must still get."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def q_qos() -> Any:
    """QoS of the Q matrix topic: reliable, transient_local, KEEP_LAST(:data:`Q_DEPTH`)."""
    return latched_qos(Q_DEPTH)


# ---------------------------------------------------------------------------- filling
def publish_when_matched(publisher: Any, msg: Any, timeout: float = 10.0, poll: float = 0.01) -> bool:
    """Publish ``msg`` once ``publisher`` has matched a subscriber (bounded by ``timeout`` s).

    Discovery is two-sided: a shard may already see this publisher (and send its
    first observation) while this side has not yet matched the shard's reader, and a
    reliable volatile sample written before that is never delivered. The match count
    is kept by the middleware's own threads, so waiting here needs no spinning (a
    controller may call it from its subscription callback). Returns whether it was matched.
    """
    import time as wallclock

    deadline = wallclock.monotonic() + timeout
    while publisher.get_subscription_count() < 1 and wallclock.monotonic() < deadline:
        wallclock.sleep(poll)
    publisher.publish(msg)
    return publisher.get_subscription_count() >= 1


def fill(msg: Any, record: Mapping[str, Any]) -> Any:
    """Copy a :mod:`turbswim_ros.io.records` dict into the rclpy message ``msg``; return ``msg``."""
    for key, value in record.items():
        if isinstance(value, Mapping):
            fill(getattr(msg, key), value)
        elif isinstance(value, np.ndarray):
            if value.dtype == np.bool_:
                setattr(msg, key, value.tolist())
            else:
                setattr(msg, key, array_field(value, value.dtype))
        else:
            setattr(msg, key, value)
    return msg


def set_stamp(msg: Any, time: float) -> None:
    """``msg.header.stamp`` = simulation time ``time`` (records' convention)."""
    from ..io.records import stamp_from_time

    stamp = stamp_from_time(time)
    msg.header.stamp.sec, msg.header.stamp.nanosec = stamp["sec"], stamp["nanosec"]


# ---------------------------------------------------------------------------- records
# The per-step traffic of the graph, which the engine's log does not hold (it has no
# messages between flow and shards); same conventions as turbswim_ros.io.records.
def field_names(dim: int, gradient: bool = False) -> list[str]:
    """Columns of a sample: ``u_x, u_y(, u_z), omega_z`` (2D) or ``omega_x, omega_y, omega_z`` (3D),
    then with ``gradient`` ``du_x/dx, du_x/dy, ...`` (row-major ∂u_i/∂x_j, :func:`~..core.shard.sample_width`)."""
    axes = "xyz"[:dim]
    names = [f"u_{a}" for a in axes] + (["omega_z"] if dim == 2 else [f"omega_{a}" for a in "xyz"])
    return names + ([f"du_{i}/d{j}" for i in axes for j in axes] if gradient else [])


def sample_request_record(step: int, time: float, shard_id: int, positions: np.ndarray) -> dict[str, Any]:
    """``SampleRequest``: where shard ``shard_id`` needs the flow at iteration ``step``."""
    positions = np.ascontiguousarray(positions, dtype=np.float64)
    return {"header": header(time), "step": int(step), "shard_id": int(shard_id),
            "dimension": int(positions.shape[1]), "positions": positions.reshape(-1)}


def flow_samples_record(step: int, time: float, dt: float, shard_id: int, samples: np.ndarray,
                        u_rms: float, omega_rms: float, final: bool, dim: int) -> dict[str, Any]:
    """``FlowSamples``: the flow at a shard's positions (``dim``-D; with the velocity gradient when
    the samples have its columns); ``u_rms``/``omega_rms`` are the reference statistics that scale
    V_s, B and ω₀ (the same for every step of a run)."""
    samples = np.ascontiguousarray(samples, dtype=np.float64)
    num_fields = samples.shape[1]
    gradient = num_fields > dim + (1 if dim == 2 else 3)
    return {"header": header(time), "step": int(step), "time": float(time), "dt": float(dt),
            "shard_id": int(shard_id), "dimension": dim, "num_fields": int(num_fields),
            "field_names": field_names(dim, gradient), "values": samples.reshape(-1),
            "u_rms": float(u_rms), "omega_rms": float(omega_rms), "final": bool(final)}


def control_observation_record(observation: Any, shard_id: int) -> dict[str, Any]:
    """``ControlObservation`` from a :class:`~turbswim_ros.core.shard.Observation`: the masters'
    arrays (the velocity gradient row-major, empty when not sampled), then the scales."""
    flat = lambda a: np.ascontiguousarray(a, dtype=np.float64).reshape(-1)   # noqa: E731
    state = np.asarray(observation.state, dtype=np.int64)
    gradient = observation.velocity_gradient
    return {"header": header(observation.time), "step": int(observation.step),
            "time": float(observation.time), "shard_id": int(shard_id),
            "dimension": int(observation.position.shape[1]),
            "swimmer_id": np.ascontiguousarray(observation.swimmer_id, dtype=np.uint64),
            "position": flat(observation.position), "direction": flat(observation.direction),
            "target_direction": flat(observation.target_direction),
            "velocity": flat(observation.velocity), "vorticity": flat(observation.vorticity),
            "state": np.where(state < 0, NO_STATE, state).astype(np.uint16),
            "velocity_gradient": flat(np.zeros(0) if gradient is None else gradient),
            "target_distance": flat(observation.target_distance),
            **{name: float(value) for name, value in vars(observation.scales).items()}}


# ---------------------------------------------------------------------------- checks
def _finite(name: str, values: np.ndarray) -> None:
    if values.size and not np.isfinite(values).all():
        raise Rejected(f"{name} holds non-finite values")


def _length(name: str, values: Any, expected: int) -> None:
    if len(values) != expected:
        raise Rejected(f"{name} has {len(values)} entries, expected {expected}")


def _shard_rows(name: str, values: Any, count: int, columns: int) -> None:
    """``values`` must hold the rows of some shard block of ``count`` pairs: ``2·count ≤ rows ≤ 3·count``
    (masters, the slaves apart from their master, naive; ``core/twins.py``) of ``columns`` each."""
    size = len(values)
    if not (size % columns == 0 and 2 * count * columns <= size <= 3 * count * columns):
        raise Rejected(f"{name} has {size} entries, expected rows × {columns} with {2 * count} ≤ rows ≤ "
                       f"{3 * count} (masters, the slaves apart from their master, naive)")


def check_step(step: int, expected: int) -> None:
    """A message's iteration must be the one the node is at (checked after its contents)."""
    if step != expected:
        raise Rejected(f"{'stale' if step < expected else 'future'} step {step}; the node is at "
                       f"step {expected}")


def positions_from_request(msg: Any, *, num_shards: int, dim: int, counts: np.ndarray,
                           length: float) -> np.ndarray:
    """The ``(rows, dim)`` positions of a SampleRequest, checked against the shard layout.

    A shard of ``count`` swimmer pairs asks for ``2·count ≤ rows ≤ 3·count``
    positions: its masters and naive swimmers, and the slaves apart from their
    master (a slave that is its master's copy takes the master's sample,
    ``core/twins.py``).
    """
    shard = int(msg.shard_id)
    if not 0 <= shard < num_shards:
        raise Rejected(f"shard_id {shard} outside [0, {num_shards - 1}]")
    if int(msg.dimension) != dim:
        raise Rejected(f"dimension {msg.dimension}, the flow has {dim}")
    _shard_rows("positions", msg.positions, int(counts[shard]), dim)
    positions = ndarray_from_field(msg.positions, np.float64, columns=dim)
    _finite("positions", positions)
    if positions.size and (positions.min() < -length or positions.max() > 2 * length):
        raise Rejected("positions far outside the periodic box")
    return positions


def samples_from_message(msg: Any, *, shard_id: int, step: int, count: int, rows: int,
                         num_fields: int, dim: int) -> np.ndarray:
    """The ``(rows, num_fields)`` samples of a FlowSamples addressed to this ``dim``-D shard of ``count``
    pairs at ``step`` (``rows``: the positions of the shard's SampleRequest of that step).

    The contents are checked first against any step's layout (``2·count ≤ rows ≤ 3·count``), then
    the step, then the rows against this step's request: a stale message is told as stale."""
    if int(msg.shard_id) != shard_id:
        raise Rejected(f"shard_id {msg.shard_id}, this shard is {shard_id}")
    if int(msg.num_fields) != num_fields:
        raise Rejected(f"num_fields {msg.num_fields}, expected {num_fields}")
    if int(msg.dimension) != dim:
        raise Rejected(f"dimension {msg.dimension}, but this is a {dim}D flow's shard")
    if not (math.isfinite(msg.dt) and msg.dt > 0 and math.isfinite(msg.time)):
        raise Rejected(f"time {msg.time} / dt {msg.dt} not finite and positive")
    _shard_rows("values", msg.values, count, num_fields)
    samples = ndarray_from_field(msg.values, np.float64, columns=num_fields)
    _finite("values", samples)
    check_step(int(msg.step), step)
    if len(samples) != rows:
        raise Rejected(f"values has {len(samples)} rows, the SampleRequest of step {step} asked for {rows}")
    return samples


def q_from_message(msg: Any, *, num_states: int, num_actions: int) -> np.ndarray:
    """The ``(S, A)`` Q matrix of a QMatrix message (checked shape, finite values), a copy."""
    if int(msg.num_states) != num_states or int(msg.num_actions) != num_actions:
        raise Rejected(f"Q is {msg.num_states}×{msg.num_actions}, expected {num_states}×{num_actions}")
    _length("values", msg.values, num_states * num_actions)
    q = ndarray_from_field(msg.values, np.float64, columns=num_actions).copy()
    _finite("values", q)
    return q


def control_from_message(msg: Any, *, shard_id: int, step: int, ids: np.ndarray, dim: int,
                         num_actions: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(rows, directions, actions) of a ControlAction: which masters it steers and how.

    ``rows`` index the shard's masters (``ids``, sorted); ``directions`` are
    ``(len(rows), dim)`` unit vectors; ``actions`` are discrete actions
    (``-1`` where the direction is used). Unknown or repeated ids, non-unit
    directions and actions out of range reject the whole message.
    """
    if int(msg.shard_id) != shard_id:
        raise Rejected(f"shard_id {msg.shard_id}, this shard is {shard_id}")
    swimmer = ndarray_from_field(msg.swimmer_id, np.uint64)
    count = swimmer.size
    action = (ndarray_from_field(msg.action, np.int16).astype(np.int64) if len(msg.action)
              else np.full(count, -1, np.int64))
    _length("action", action, count)
    if len(msg.control_direction) == 0 and count and (action >= 0).all():
        directions = np.zeros((count, dim))         # all-discrete answer: no directions needed
    else:
        _length("control_direction", msg.control_direction, count * dim)
        directions = ndarray_from_field(msg.control_direction, np.float64, columns=dim)
    rows = np.searchsorted(ids, swimmer)
    known = (rows < ids.size) & (ids[np.minimum(rows, ids.size - 1)] == swimmer) if ids.size else \
        np.zeros(count, bool)
    if not known.all():
        raise Rejected(f"{int((~known).sum())} swimmer id(s) not owned by shard {shard_id}")
    if np.unique(rows).size != rows.size:
        raise Rejected("a swimmer id appears twice")
    if (action >= num_actions).any() or (action < -1).any():
        raise Rejected(f"action outside [-1, {num_actions - 1}]")
    use_direction = action < 0
    chosen = directions[use_direction]
    _finite("control_direction", chosen)
    if chosen.size and np.abs(np.einsum("ij,ij->i", chosen, chosen) - 1.0).max() > 1e-6:
        raise Rejected("control_direction rows are not unit vectors")
    check_step(int(msg.step), step)
    return rows, directions, action


def state_changes_from_message(msg: Any, *, num_shards: int, bounds: np.ndarray,
                               num_states: int, num_actions: int) -> StateChanges:
    """A core :class:`StateChanges` from a StateChanges message, checked (ids, ranges, finite)."""
    shard = int(msg.shard_id)
    if not 0 <= shard < num_shards:
        raise Rejected(f"shard_id {shard} outside [0, {num_shards - 1}]")
    ids = ndarray_from_field(msg.swimmer_id, np.uint64)
    count = ids.size
    for name in ("previous_state", "action", "next_state", "reward", "terminal"):
        _length(name, getattr(msg, name), count)
    if count and (ids.min() < bounds[shard] or ids.max() >= bounds[shard + 1]):
        raise Rejected(f"swimmer id(s) outside shard {shard}'s [{bounds[shard]}, {bounds[shard + 1]})")
    if np.unique(ids).size != count:
        raise Rejected("a swimmer has more than one state change")
    terminal = np.asarray(msg.terminal, dtype=np.bool_).reshape(-1)
    previous = ndarray_from_field(msg.previous_state, np.uint16).astype(np.int64)
    action = ndarray_from_field(msg.action, np.uint16).astype(np.int64)
    following = ndarray_from_field(msg.next_state, np.uint16).astype(np.int64)
    reward = ndarray_from_field(msg.reward, np.float64)
    _finite("reward", reward)
    if count and previous.max() >= num_states:
        raise Rejected(f"previous_state outside [0, {num_states})")
    if count and action.max() >= num_actions:
        raise Rejected(f"action outside [0, {num_actions})")
    live = ~terminal
    if live.any() and following[live].max() >= num_states:
        raise Rejected(f"next_state outside [0, {num_states})")
    following = np.where(terminal, -1, following)   # records write NO_STATE; shards hold -1
    return StateChanges(int(msg.step), swimmer_id=ids.copy(), previous_state=previous, action=action,
                        next_state=following, reward=reward.copy(), terminal=terminal)


def arrivals_from_message(msg: Any, *, num_shards: int, bounds: np.ndarray) -> Arrivals:
    """A core :class:`Arrivals` batch from an Arrivals message, checked."""
    shard = int(msg.shard_id)
    if not 0 <= shard < num_shards:
        raise Rejected(f"shard_id {shard} outside [0, {num_shards - 1}]")
    ids = ndarray_from_field(msg.swimmer_id, np.uint64)
    count = ids.size
    for name in ("population", "release_time", "arrival_time"):
        _length(name, getattr(msg, name), count)
    if count and (ids.min() < bounds[shard] or ids.max() >= bounds[shard + 1]):
        raise Rejected(f"swimmer id(s) outside shard {shard}'s [{bounds[shard]}, {bounds[shard + 1]})")
    population = ndarray_from_field(msg.population, np.uint8)
    if not np.isin(population, (MASTER, NAIVE)).all():
        raise Rejected(f"population must be {MASTER} (smart) or {NAIVE} (naive)")
    if count and np.unique(np.stack([ids, population.astype(np.uint64)]), axis=1).shape[1] != count:
        raise Rejected("a swimmer arrives twice in one message (same population and id)")
    release = ndarray_from_field(msg.release_time, np.float64)
    arrival = ndarray_from_field(msg.arrival_time, np.float64)
    _finite("release_time", release)
    _finite("arrival_time", arrival)
    if (arrival < release).any():
        raise Rejected("an arrival precedes its release")
    return Arrivals(ids.copy(), population.copy(), release.copy(), arrival.copy())


_DIAGNOSTIC_NAMES = ("time", "dt", "energy", "enstrophy", "u_rms", "omega_rms", "tau_omega",
                     "taylor_microscale", "reynolds_lambda", "kmax_eta", "injection_rate")


def diagnostics_from_message(msg: Any) -> tuple[int, dict[str, float]]:
    """(step, scalars) of a FlowDiagnostics message, checked finite."""
    values = {name: float(getattr(msg, name)) for name in _DIAGNOSTIC_NAMES}
    if not all(math.isfinite(v) for v in values.values()):
        raise Rejected("flow diagnostics hold non-finite values")
    return int(msg.step), values


__all__ = [
    "LATCHED_DEPTH", "LOCKSTEP_DEPTH", "NO_STATE", "Q_DEPTH", "Rejected", "arrivals_from_message",
    "check_step", "control_from_message", "control_observation_record", "diagnostics_from_message",
    "field_names", "fill", "flow_samples_record", "latched_qos", "lockstep_qos",
    "positions_from_request", "q_from_message", "q_qos", "sample_request_record",
    "samples_from_message", "set_stamp", "state_changes_from_message",
]
