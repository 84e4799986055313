"""A shard of swimmers: masters (smart), their slaves, and naive swimmers.

One :class:`SwimmerShard` owns the swimmers whose global ids fall in its
slice of ``[0, num_swimmers)``, for both the smart population (master–slave
pairs) and the naive population. It is the unit that the in-process engine
runs once and the ``swimmer`` node runs per process, so both execute exactly
the same code. Per iteration ``n`` (see ``docs/architecture.md``):

1. :meth:`sample_positions` — where the flow must be sampled (masters, slaves,
   naive, in that order);
2. :meth:`sense` — from the samples at ``X_n``: arrivals (recorded, swimmers
   re-released), states, the masters' state changes with their adversarial
   rewards ``R^AD = |X^Sl − X^T| − |X − X^T|``, slave re-initialisation, and
   new actions from the Q matrix as it stood before this iteration's update;
3. optionally :meth:`set_control_directions` (external controller);
4. :meth:`advance` — integrate eqs. (3)–(4) over the flow's step ``dt``.

Randomness is drawn from counter-based streams keyed by (seed, stream,
swimmer id, step), so a swimmer's history never depends on the shard layout.

Conventions. A swimmer re-released at step ``n`` (after an arrival) does not
move during step ``n``: its new position is first sampled at step ``n + 1``,
and its clock starts then (``release_time = t_{n+1}``). With ``terminal_update``
(the default) an arrival of a master is a terminal state change (reward at the
moment of arrival, no bootstrap); without it an arrival reports no state change.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, NamedTuple

import numba
import numpy as np

from . import random_streams, swimmers
from .geometry import dimension_tag, separation_one
from .params import Parameter, ParameterError, ParameterSet
from .qlearning import StateChanges, epsilon_greedy
from .states import StateSpace, control_row, state_row
from .statistics import MASTER, NAIVE

CONTROLLERS = ("adversarial_q", "naive", "external")

# Streams of the counter-based generator: one purpose for one population each.
STREAM_MASTER_RELEASE = random_streams.stream_key(random_streams.RELEASE, MASTER)
STREAM_NAIVE_RELEASE = random_streams.stream_key(random_streams.RELEASE, NAIVE)
STREAM_EXPLORATION = random_streams.stream_key(random_streams.EXPLORATION, MASTER)
INITIAL_STEP = -1  # the key of the draws made before the first iteration

# Per-master flags of one sense pass (:func:`_sense_kernel`).
_ARRIVED, _CHANGED, _TERMINAL, _CHOOSE = 1, 2, 4, 8

PARAMETERS = (
    Parameter("num_swimmers", 1000, "smart (master–slave pairs) swimmers in the whole run; "
              "the same number of naive swimmers runs beside them", kind="int", low=1),
    Parameter("swim_speed_ratio", 1.0, "Ṽ_s = V_s/u_rms, the dimensionless swimming speed",
              low=0.0),
    Parameter("reorientation_ratio", 0.5, "B̃ = B ω_rms, the dimensionless reorientation time "
              "(0: p̂ = ô at once)", low=0.0, allow_inf=True),
    Parameter("release_distance", 1.0 / 3.0, "r_0/L, the distance from the target at release",
              low=0.0, high=0.5, low_open=True),
    Parameter("target_radius", 1.0 / 50.0, "r/L, arrival when closer than this to the target",
              low=0.0, high=0.5, low_open=True),
    Parameter("controller", "adversarial_q", "how masters choose ô: adversarial_q (ε-greedy on the "
              "shared Q), naive (ô = T̂), external (ô from an external controller)",
              kind="str", choices=CONTROLLERS),
    Parameter("terminal_update", True, "report an arrival of a master as a terminal state change "
              "(Bellman update without bootstrap)", kind="bool"),
)


@dataclass
class Arrivals:
    """Swimmers that reached their targets in one iteration."""

    swimmer_id: np.ndarray
    population: np.ndarray
    release_time: np.ndarray
    arrival_time: np.ndarray

    def __len__(self) -> int:
        return len(self.swimmer_id)


@dataclass
class Observation:
    """What an external controller sees of the masters at one iteration."""

    step: int
    time: float
    swimmer_id: np.ndarray
    position: np.ndarray
    direction: np.ndarray
    target_direction: np.ndarray
    velocity: np.ndarray
    vorticity: np.ndarray
    state: np.ndarray


@dataclass
class SenseResult:
    """Everything one shard reports for one iteration."""

    state_changes: StateChanges
    arrivals: Arrivals
    observation: Observation


def shard_bounds(num_swimmers: int, num_shards: int) -> np.ndarray:
    """First global id of each shard and the end, ``(num_shards + 1,)`` int64.

    The split of ``[0, num_swimmers)`` into ``num_shards`` slices of near-equal
    size that every shard, the flow solver and the learner use.
    """
    return np.linspace(0, num_swimmers, num_shards + 1).round().astype(np.int64)


class PopulationArrays(NamedTuple):
    """The arrays of one population, one row per swimmer, as the shard's kernels take them.

    A named bundle (a tuple to numba: free to pass, fields by name); built
    from :class:`_Population` at each call, since ``control``, ``velocity``
    and ``vorticity`` are replaced between calls.
    """

    position: np.ndarray
    direction: np.ndarray
    target: np.ndarray
    release_time: np.ndarray
    previous_velocity: np.ndarray
    has_history: np.ndarray
    frozen: np.ndarray
    control: np.ndarray
    velocity: np.ndarray
    vorticity: np.ndarray


class _SenseConstants(NamedTuple):
    """The scalars of a sense pass: :meth:`.StateSpace.sensing_constants`, the box, the arrival rules."""

    omega0: float
    omega1: float
    tolerance: float
    length: float
    target_radius: float
    terminal_update: bool


class _SenseOutput(NamedTuple):
    """Per-master results of a sense pass (written by :func:`_sense_kernel`), and the naive arrivals."""

    target_direction: np.ndarray
    next_state: np.ndarray
    reward: np.ndarray
    flags: np.ndarray
    naive_arrived: np.ndarray
    observed_position: np.ndarray
    observed_direction: np.ndarray
    observed_velocity: np.ndarray
    observed_vorticity: np.ndarray

    @classmethod
    def empty(cls, count: int, dim: int, n_omega: int) -> "_SenseOutput":
        vector = (count, dim)
        return cls(np.empty(vector), np.empty(count, dtype=np.int64), np.empty(count),
                   np.empty(count, dtype=np.uint8), np.empty(count, dtype=np.bool_), np.empty(vector),
                   np.empty(vector), np.empty(vector), np.empty((count, n_omega)))


@numba.njit(cache=True, error_model="numpy", inline="always")
def _store_direction(d0: float, d1: float, d2: float, distance: float, out: np.ndarray, i: int,
                     dims: tuple) -> None:
    """``T̂ = d/|d|`` into ``out[i]``; a zero separation stays zero (as :func:`.geometry.unit`)."""
    inverse = 1.0 / (distance + 1.0 * (distance == 0.0))  # branch-free: 1/1 where d = 0
    out[i, 0] = d0 * inverse
    out[i, 1] = d1 * inverse
    if len(dims) == 3:
        out[i, 2] = d2 * inverse


@numba.njit(cache=True, error_model="numpy", inline="always")
def _copy_row(to: PopulationArrays, source: PopulationArrays, i: int, dims: tuple) -> None:
    """Row i of ``to`` := row i of ``source``: position, p̂, target, clock, AB2 history, frozen flag.

    The slave := master re-initialisation, written once: after a state change
    (:func:`_sense_kernel`) and at a release (:meth:`_Population.copy_from`).
    """
    for k in range(len(dims)):
        to.position[i, k] = source.position[i, k]
        to.direction[i, k] = source.direction[i, k]
        to.target[i, k] = source.target[i, k]
        to.previous_velocity[i, k] = source.previous_velocity[i, k]
    to.release_time[i] = source.release_time[i]
    to.has_history[i] = source.has_history[i]
    to.frozen[i] = source.frozen[i]


@numba.njit(cache=True, error_model="numpy")
def _copy_rows(to: PopulationArrays, source: PopulationArrays, rows: np.ndarray, dims: tuple) -> None:
    for i in rows:
        _copy_row(to, source, i, dims)


@numba.njit(cache=True, error_model="numpy")
def _sense_kernel(master, slave, naive, slave_sampled_velocity, slave_sampled_vorticity, state, action,
                  constants, out, dims):
    """Everything :meth:`SwimmerShard.sense` computes per swimmer, in one pass over the shard.

    ``master``, ``slave``, ``naive``: :class:`PopulationArrays`, the masters'
    and naive swimmers' ``velocity``/``vorticity`` being their samples;
    ``constants``: :class:`_SenseConstants`; ``out``: :class:`_SenseOutput`.
    Per master: the minimum-image T̂ and distance, the arrival test, the state,
    the flags (arrived, state change, terminal change, new action needed),
    the next state (−1 once arrived), the adversarial reward from the slave's
    distance, ô of the held action, and a snapshot for the observation. A
    state change re-initialises the slave to its master (:func:`_copy_row`,
    after the pass: the pass reads a slave row only before) together with the
    flow samples: the slave now sits at ``X`` and must be advanced with
    ``u(X)``, ``ω(X)``, not with the samples of the position it left. The
    slave swims naively along its own T̂. Per naive swimmer: T̂ (its ô) and
    the arrival test. Each swimmer's numbers depend on its own row only.
    """
    dim = len(dims)  # compile-time constants (geometry.dimension_tag)
    n_omega = 1 if dim == 2 else 3
    omega0, omega1, tolerance, length, target_radius, terminal_update = constants
    # Arrays out of the bundles once, here: taken from a tuple inside the loop, each
    # costs a reference-count update per row (measured 1.6x slower).
    (master_position, master_direction, master_target, _, _, _, master_frozen, master_control,
     master_velocity, master_vorticity) = master
    slave_position, _, slave_target, _, _, _, _, slave_control, slave_velocity, slave_vorticity = slave
    naive_position, _, naive_target, _, _, _, naive_frozen, naive_control, _, _ = naive
    (target_direction, next_state, reward, flags, naive_arrived, observed_position, observed_direction,
     observed_velocity, observed_vorticity) = out
    for i in range(master_position.shape[0]):
        for k in range(dim):
            observed_position[i, k] = master_position[i, k]
            observed_direction[i, k] = master_direction[i, k]
            observed_velocity[i, k] = master_velocity[i, k]
        for k in range(n_omega):
            observed_vorticity[i, k] = master_vorticity[i, k]

        d0, d1, d2, distance = separation_one(master_position, master_target, i, length, dims)
        _store_direction(d0, d1, d2, distance, target_direction, i, dims)
        arrived = distance < target_radius and not master_frozen[i]
        new_state = state_row(master_vorticity, master_direction, target_direction, i,
                              omega0, omega1, tolerance, dims)
        previous = state[i]
        changed = (not arrived) and previous >= 0 and new_state != previous
        terminal = arrived and previous >= 0 and terminal_update
        choose = (not arrived) and (changed or previous < 0)
        next_state[i] = -1 if arrived else new_state
        flags[i] = ((_ARRIVED if arrived else 0) | (_CHANGED if changed else 0)
                    | (_TERMINAL if terminal else 0) | (_CHOOSE if choose else 0))

        s0, s1, s2, slave_distance = separation_one(slave_position, slave_target, i, length, dims)
        reward[i] = slave_distance - distance
        if changed:  # the slave restarts from its master (kinematics copied after the pass)
            for k in range(dim):
                slave_control[i, k] = target_direction[i, k]
                slave_velocity[i, k] = master_velocity[i, k]
            for k in range(n_omega):
                slave_vorticity[i, k] = master_vorticity[i, k]
        else:
            _store_direction(s0, s1, s2, slave_distance, slave_control, i, dims)
            for k in range(dim):
                slave_velocity[i, k] = slave_sampled_velocity[i, k]
            for k in range(n_omega):
                slave_vorticity[i, k] = slave_sampled_vorticity[i, k]
        control_row(action[i], target_direction, master_vorticity, i, tolerance, master_control, i, dims)

        n0, n1, n2, naive_distance = separation_one(naive_position, naive_target, i, length, dims)
        _store_direction(n0, n1, n2, naive_distance, naive_control, i, dims)
        naive_arrived[i] = naive_distance < target_radius and not naive_frozen[i]
    _copy_rows(slave, master, np.flatnonzero(flags & _CHANGED), dims)


@numba.njit(cache=True, error_model="numpy")
def _control_of_rows(rows, action, target_direction, vorticity, tolerance, control, dims):
    """ô of the (new) actions of the given rows, in place."""
    for r in rows:
        control_row(action[r], target_direction, vorticity, r, tolerance, control, r, dims)


class _Population:
    """Kinematic arrays of one population of the shard (positions, directions, history)."""

    def __init__(self, ids: np.ndarray, dim: int) -> None:
        count = len(ids)
        self.ids, self.dims = ids, dimension_tag(dim)
        self.position, self.direction, self.target = (np.zeros((count, dim)) for _ in range(3))
        self.direction[:, 0] = 1.0
        self.release_time = np.zeros(count)
        self.previous_velocity = np.zeros((count, dim))
        self.has_history, self.frozen = np.zeros(count, dtype=bool), np.zeros(count, dtype=bool)
        self.control, self.velocity = np.zeros((count, dim)), np.zeros((count, dim))
        self.vorticity = np.zeros((count, 1 if dim == 2 else 3))

    @property
    def arrays(self) -> PopulationArrays:
        """The current arrays as one named bundle for the kernels."""
        return PopulationArrays(self.position, self.direction, self.target, self.release_time,
                                self.previous_velocity, self.has_history, self.frozen, self.control,
                                self.velocity, self.vorticity)

    def copy_from(self, other: "_Population", mask: np.ndarray) -> None:
        """Re-initialise the selected swimmers (boolean mask or row indices) to ``other``'s (slave := master)."""
        mask = np.asarray(mask)
        rows = np.flatnonzero(mask) if mask.dtype == np.bool_ else mask.astype(np.int64, copy=False)
        _copy_rows(self.arrays, other.arrays, rows, self.dims)


def _with_defaults(params: Mapping[str, Any] | ParameterSet | None) -> ParameterSet:
    """The swimmers section as given (already resolved), with the defaults of :data:`PARAMETERS` filled in."""
    given = params.as_dict() if hasattr(params, "as_dict") else dict(params or {})
    return ParameterSet(PARAMETERS, {p.name: given.get(p.name, p.default) for p in PARAMETERS})


class SwimmerShard:
    """The swimmers of global ids ``[first, last)`` of both populations.

    ``params``: the swimmers section (:data:`PARAMETERS`), resolved where the
    configuration is loaded (:func:`.params.resolve`), as a mapping or a
    resolved set; missing keys take their defaults, values are not checked
    again. ``state_space`` gives states and actions; ``seed`` keys the
    counter-based streams; the flow statistics ``u_rms``, ``omega_rms`` turn
    the dimensionless controls into V_s, B and ω₀; ``epsilon`` and
    ``tie_break`` are the learning section's ε-greedy settings (resolved,
    :mod:`.qlearning`).
    """

    def __init__(self, params: Mapping[str, Any] | ParameterSet | None, state_space: StateSpace, *,
                 dim: int, length: float, seed: int, u_rms: float, omega_rms: float, epsilon: float,
                 shard_id: int = 0, num_shards: int = 1, time: float = 0.0,
                 tie_break: str = "random") -> None:
        self.params = _with_defaults(params)
        if not 0 <= shard_id < num_shards:
            raise ParameterError(f"parameter 'shard_id' = {shard_id!r} is invalid: allowed an integer "
                                 f"in [0, {num_shards - 1}] (num_shards = {num_shards})")
        self.state_space = state_space
        self.dim, self.length, self.seed = dim, float(length), int(seed)
        self.shard_id, self.num_shards = shard_id, num_shards
        self.epsilon = float(epsilon)
        self.tie_break = tie_break
        self.omega_rms = float(omega_rms)
        self.swim_speed, self.reorientation_time = swimmers.physical_controls(
            self.params.swim_speed_ratio, self.params.reorientation_ratio, u_rms, omega_rms)
        self.release_distance = self.params.release_distance * self.length
        self.target_radius = self.params.target_radius * self.length
        self.controller = self.params.controller
        self._constants = _SenseConstants(*state_space.sensing_constants(self.omega_rms), self.length,
                                          self.target_radius, bool(self.params.terminal_update))
        self._dims = dimension_tag(dim)

        bounds = shard_bounds(self.params.num_swimmers, num_shards)
        ids = np.arange(bounds[shard_id], bounds[shard_id + 1], dtype=np.uint64)
        self.master = _Population(ids, dim)
        self.slave = _Population(ids, dim)
        self.naive = _Population(ids.copy(), dim)
        self.state = np.full(len(ids), -1, dtype=np.int64)
        self.action = np.zeros(len(ids), dtype=np.int64)
        self.previous_dt = 0.0

        everyone = np.ones(len(ids), dtype=bool)
        self._release(self.master, everyone, STREAM_MASTER_RELEASE, INITIAL_STEP, time)
        self._release(self.naive, everyone, STREAM_NAIVE_RELEASE, INITIAL_STEP, time)
        self.slave.copy_from(self.master, everyone)
        self.master.frozen[:] = self.slave.frozen[:] = self.naive.frozen[:] = False

    # -- public protocol -------------------------------------------------
    @property
    def populations(self) -> tuple[_Population, _Population, _Population]:
        return self.master, self.slave, self.naive

    @property
    def num_local(self) -> int:
        return len(self.master.ids)

    def sample_positions(self) -> np.ndarray:
        """Positions (3·count, dim) at which the flow must be sampled: masters, slaves, naive."""
        return np.concatenate([p.position for p in self.populations])

    def sense(self, samples: np.ndarray, step: int, time: float, dt: float,
              q: np.ndarray | None) -> SenseResult:
        """Process the flow samples of iteration ``step`` at time ``time``.

        ``samples`` has the rows of :meth:`sample_positions` and columns
        ``[u (dim), ω (1 or 3)]``; ``q`` is the shared Q matrix before this
        iteration's update (``None`` unless the controller is adversarial_q);
        ``dt`` is the step the flow is about to take (re-released swimmers
        start their clock at ``time + dt``). ``samples`` is only read.
        """
        count, dim = self.num_local, self.dim
        width = dim + self.master.vorticity.shape[1]
        samples = np.asarray(samples, dtype=np.float64)
        if samples.shape != (3 * count, width):
            raise ValueError(f"samples must have shape {(3 * count, width)}, got {samples.shape}")
        master, slave, naive = self.populations
        master.velocity, master.vorticity = samples[:count, :dim], samples[:count, dim:]
        naive.velocity, naive.vorticity = samples[2 * count:, :dim], samples[2 * count:, dim:]
        slave_rows = samples[count:2 * count]

        out = _SenseOutput.empty(count, dim, master.vorticity.shape[1])
        _sense_kernel(master.arrays, slave.arrays, naive.arrays, slave_rows[:, :dim], slave_rows[:, dim:],
                      self.state, self.action, self._constants, out, self._dims)
        target_direction, next_state, reward, flags, naive_arrived = out[:5]

        arrived_master = np.flatnonzero(flags & _ARRIVED)
        arrived_naive = np.flatnonzero(naive_arrived)
        arrivals = self._arrivals(time, arrived_master, arrived_naive)
        reported = np.flatnonzero(flags & (_CHANGED | _TERMINAL))
        state_changes = StateChanges(step=step, swimmer_id=master.ids[reported],
                                     previous_state=self.state[reported], action=self.action[reported],
                                     next_state=next_state[reported], reward=reward[reported],
                                     terminal=(flags[reported] & _TERMINAL) != 0)
        self.state = next_state
        # New actions on a state change and for masters sensed for the first time.
        choose = np.flatnonzero(flags & _CHOOSE)
        if choose.size:
            self.action[choose] = self._choose_actions(next_state[choose], master.ids[choose], step, q)
            _control_of_rows(choose, self.action, target_direction, master.vorticity,
                             self._constants.tolerance, master.control, self._dims)
        observation = Observation(step, time, master.ids, out.observed_position, out.observed_direction,
                                  target_direction, out.observed_velocity, out.observed_vorticity,
                                  next_state.copy())

        # Re-release arrived swimmers; they sit still this step (sampled first at step + 1).
        if arrived_master.size:
            self._release(master, arrived_master, STREAM_MASTER_RELEASE, step, time + dt)
            slave.copy_from(master, arrived_master)
            self.action[arrived_master] = 0
        if arrived_naive.size:
            self._release(naive, arrived_naive, STREAM_NAIVE_RELEASE, step, time + dt)
        return SenseResult(state_changes, arrivals, observation)

    def set_control_directions(self, directions: np.ndarray) -> None:
        """Impose the masters' control directions ô (external controller), (count, dim) unit vectors.

        The directions are used as given (validated by the caller), so an
        external naive controller reproduces the internal one bitwise.
        """
        directions = np.asarray(directions, dtype=np.float64)
        if directions.shape != self.master.control.shape:
            raise ValueError(f"control directions must have shape {self.master.control.shape}, "
                             f"got {directions.shape}")
        self.master.control = directions.copy()

    def advance(self, dt: float) -> None:
        """Integrate eqs. (3)–(4) of every swimmer over ``dt`` with the samples of :meth:`sense`.

        One in-place pass per population (:func:`.swimmers.advance_population`:
        AB2 on the sampled u, midpoint swimming with p̂ from two Strang half
        steps; its module docstring says how accurate that is).
        """
        for pop in self.populations:
            swimmers.advance_population(pop.position, pop.direction, pop.previous_velocity,
                                        pop.has_history, pop.frozen, pop.velocity, pop.vorticity,
                                        pop.control, dt, self.previous_dt, self.swim_speed,
                                        self.reorientation_time, self.length)
        self.previous_dt = dt

    # -- helpers ----------------------------------------------------------
    def _arrivals(self, time: float, arrived_master: np.ndarray, arrived_naive: np.ndarray) -> Arrivals:
        ids = np.concatenate([self.master.ids[arrived_master], self.naive.ids[arrived_naive]])
        population = np.concatenate([np.full(len(arrived_master), MASTER, dtype=np.uint8),
                                     np.full(len(arrived_naive), NAIVE, dtype=np.uint8)])
        release = np.concatenate([self.master.release_time[arrived_master],
                                  self.naive.release_time[arrived_naive]])
        return Arrivals(ids, population, release, np.full(len(ids), float(time)))

    def _choose_actions(self, states: np.ndarray, ids: np.ndarray, step: int,
                        q: np.ndarray | None) -> np.ndarray:
        if self.controller != "adversarial_q":
            return np.zeros(len(states), dtype=np.int64)
        if q is None:
            raise ValueError("the adversarial_q controller needs the shared Q matrix")
        tie = self.tie_break == "random"
        u = random_streams.uniforms(self.seed, STREAM_EXPLORATION, ids, step, 3 if tie else 2)
        return epsilon_greedy(q, states, u[:, 0], u[:, 1], self.epsilon, u[:, 2] if tie else None)

    def _release(self, pop: _Population, mask: np.ndarray, stream: int, step: int,
                 release_time: float) -> None:
        """New targets, positions and p̂ for the swimmers selected by ``mask`` (boolean or indices)."""
        ids = pop.ids[mask]
        target, position, direction = swimmers.release(
            random_streams.uniforms(self.seed, stream, ids, step, swimmers.RELEASE_UNIFORMS[self.dim]),
            self.dim, self.length, self.release_distance)
        pop.target[mask] = target
        pop.position[mask] = position
        pop.direction[mask] = direction
        pop.release_time[mask] = release_time
        pop.previous_velocity[mask] = 0.0
        pop.has_history[mask] = False
        pop.frozen[mask] = True
        if pop is self.master:
            self.state[mask] = -1
