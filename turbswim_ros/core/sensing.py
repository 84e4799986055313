"""The per-swimmer pass of :meth:`~.shard.SwimmerShard.sense`: the population arrays and the kernel.

:class:`Population` holds one population's rows (masters, slaves or naive
swimmers of a shard); :class:`PopulationArrays` is the same arrays as one named
bundle for the numba kernels; :func:`sense_kernel` computes everything a sense
step needs per master (T̂, arrival, state, flags, adversarial reward, slave
re-initialisation, the new ε-greedy action) and per naive swimmer in one pass; :func:`copy_rows`
writes slaves' rows from their masters' (:mod:`.twins`). Split from :mod:`.shard`, which owns
the protocol (what a shard does per iteration, releases, actions, control).
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from . import swimmers
from .geometry import dimension_tag, separation_one
from .qlearning import choose_action
from .random_streams import draw_state, uniform_at
from .row_threads import RowKernel
from .states import control_row, state_row

__all__ = ["ARRIVED", "CHANGED", "CHOOSE", "TERMINAL", "FIXED_ACTION", "EPSILON_GREEDY", "EPSILON_GREEDY_RANDOM_TIE",
           "Policy", "Population", "PopulationArrays", "SenseConstants", "SenseOutput", "copy_row", "copy_rows",
           "SENSE", "sense_kernel"]

# Per-master flags of one sense pass (:func:`sense_kernel`).
ARRIVED, CHANGED, TERMINAL, CHOOSE = 1, 2, 4, 8
# How a master entering a state picks its action (:attr:`Policy.mode`): action 0 (T̂; the controllers
# other than adversarial_q, whose ô comes later), or ε-greedy on Q with ties to the lowest index or drawn.
FIXED_ACTION, EPSILON_GREEDY, EPSILON_GREEDY_RANDOM_TIE = 0, 1, 2


class PopulationArrays(NamedTuple):
    """The arrays of one population, one row per swimmer, as the shard's kernels take them.

    A named bundle (a tuple to numba: free to pass, fields by name); built
    from :class:`Population` at each call, since ``control``, ``velocity``
    and ``vorticity`` are replaced between calls.
    """

    position: np.ndarray
    direction: np.ndarray
    target: np.ndarray
    release_time: np.ndarray
    previous_sample: np.ndarray  # u, ω, ô of the previous step (swimmers.PREVIOUS_SAMPLE_WIDTH columns)
    has_history: np.ndarray
    frozen: np.ndarray
    control: np.ndarray
    velocity: np.ndarray
    vorticity: np.ndarray


class SenseConstants(NamedTuple):
    """The scalars of a sense pass: :meth:`.StateSpace.sensing_constants`, the box, the arrival rules."""

    omega0: float
    omega1: float
    tolerance: float
    length: float
    target_radius: float
    terminal_update: bool


class Policy(NamedTuple):
    """The action rule of a sense pass for the masters that enter a state (flag :data:`CHOOSE`).

    ``q``: the shared Q matrix as it stood before this iteration's update;
    ``prefix``, ``step_key``: the exploration stream's hash state and the
    iteration (:func:`.random_streams.stream_prefix`, :func:`.random_streams.step_word`),
    so master ``id`` draws ``uniform_at(draw_state(prefix, id, step_key), k)``
    for k = 0 (explore?), 1 (which action), 2 (which maximum, random ties);
    ``mode``: :data:`FIXED_ACTION`, :data:`EPSILON_GREEDY` or
    :data:`EPSILON_GREEDY_RANDOM_TIE`.
    """

    q: np.ndarray
    prefix: np.uint64
    step_key: np.uint64
    epsilon: float
    mode: int


class SenseOutput(NamedTuple):
    """Per-master results of a sense pass (written by :func:`sense_kernel`), and the naive arrivals."""

    target_direction: np.ndarray
    next_state: np.ndarray
    reward: np.ndarray
    flags: np.ndarray
    naive_arrived: np.ndarray
    observed_position: np.ndarray
    observed_direction: np.ndarray
    observed_velocity: np.ndarray
    observed_vorticity: np.ndarray
    distance: np.ndarray          # |X − X_T| (minimum image) at sensing
    previous_action: np.ndarray   # the action each master held before this pass (what a transition records)

    @classmethod
    def empty(cls, count: int, dim: int, n_omega: int) -> "SenseOutput":
        vector = (count, dim)
        return cls(np.empty(vector), np.empty(count, dtype=np.int64), np.empty(count),
                   np.empty(count, dtype=np.uint8), np.empty(count, dtype=np.bool_), np.empty(vector),
                   np.empty(vector), np.empty(vector), np.empty((count, n_omega)), np.empty(count),
                   np.empty(count, dtype=np.int64))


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
def copy_row(to: PopulationArrays, source: PopulationArrays, i: int, dims: tuple) -> None:
    """Row i of ``to`` := row i of ``source``: position, p̂, target, clock, history, frozen flag.

    The slave := master re-initialisation, written once: where a pair of
    twins parts (:func:`.twins.part_pairs`; a state change or a release makes
    the pair twins) and where the twins' rows are written for a reader
    (:func:`.twins.write_twins`). The slave continues the master's path, so
    it takes the master's previous sample (u, ω, ô at ``X_{n−1}``) for the
    multistep extrapolation of :func:`.swimmers.advance_population`. Its own
    ô (its T̂) continues the master's previous ô where the master swam along
    T̂; with the internal controllers it is 90° or more away from it
    otherwise, and is then held for one step (:data:`.swimmers.CONTROL_CONTINUITY`).
    """
    for k in range(len(dims)):
        to.position[i, k] = source.position[i, k]
        to.direction[i, k] = source.direction[i, k]
        to.target[i, k] = source.target[i, k]
    for k in range(source.previous_sample.shape[1]):
        to.previous_sample[i, k] = source.previous_sample[i, k]
    to.release_time[i] = source.release_time[i]
    to.has_history[i] = source.has_history[i]
    to.frozen[i] = source.frozen[i]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def copy_rows(to: PopulationArrays, source: PopulationArrays, rows: np.ndarray, dims: tuple) -> None:
    for i in rows:
        copy_row(to, source, i, dims)


@numba.njit(cache=True, error_model="numpy", inline="always")
def _new_action(q, prefix, step_key, epsilon, mode, swimmer_id, state):
    """The action of a master entering ``state`` (:class:`Policy`): its draws of this iteration, ε-greedy."""
    if mode == FIXED_ACTION:
        return 0
    draws = draw_state(prefix, swimmer_id, step_key)
    random_tie = mode == EPSILON_GREEDY_RANDOM_TIE
    return choose_action(q, state, uniform_at(draws, 0), uniform_at(draws, 1),
                         uniform_at(draws, 2) if random_tie else 0.0, epsilon, random_tie)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def sense_kernel(master, slave, naive, samples, slave_rows, twin, state, action, ids, policy, constants, out,
                 dims):
    """Everything :meth:`SwimmerShard.sense` computes per swimmer, in one pass over the shard.

    ``master``, ``slave``, ``naive``: :class:`PopulationArrays`, the masters'
    and naive swimmers' ``velocity``/``vorticity`` being their samples;
    ``samples``: the shard's sample block, slave ``i``'s sample in row
    ``slave_rows[i]`` (:func:`.twins.sample_layout`); ``twin``: the pairs
    whose slave is its master's copy (:mod:`.twins`: its row is not read, its
    reward is 0); ``constants``: :class:`SenseConstants`; ``out``:
    :class:`SenseOutput`.
    Per master: the minimum-image T̂ and distance, the arrival test, the state,
    the flags (arrived, state change, terminal change, new action needed),
    the next state (−1 once arrived), the adversarial reward from the slave's
    distance, ô of the held action, and a snapshot for the observation. A
    state change re-initialises the slave to its master: the pair becomes
    twins (:mod:`.twins`; the slave sits at ``X`` and takes ``u(X)``, ``ω(X)``,
    not the samples of the position it left). A slave apart from its master
    swims naively along its own T̂, with its own samples. Per naive swimmer:
    T̂ (its ô) and the arrival test. Each swimmer's numbers depend on its own
    row only (so its rows may run on numba's threads: :data:`SENSE`).
    """
    dim = len(dims)  # compile-time constants (geometry.dimension_tag)
    n_omega = 1 if dim == 2 else 3
    omega0, omega1, tolerance, length, target_radius, terminal_update = constants
    # Arrays out of the bundles once, here: taken from a tuple inside the loop, each
    # costs a reference-count update per row (measured 1.6x slower). By attribute, not by
    # unpacking: numba 0.68's parallel compilation (row_threads) drops the stores to arrays
    # unpacked from a tuple argument.
    master_position, master_direction, master_target = master.position, master.direction, master.target
    master_frozen, master_control = master.frozen, master.control
    master_velocity, master_vorticity = master.velocity, master.vorticity
    slave_position, slave_target, slave_control = slave.position, slave.target, slave.control
    slave_velocity, slave_vorticity = slave.velocity, slave.vorticity
    naive_position, naive_target, naive_frozen, naive_control = naive.position, naive.target, naive.frozen, \
        naive.control
    target_direction, next_state, reward, flags = out.target_direction, out.next_state, out.reward, out.flags
    naive_arrived, previous_action, observed_distance = out.naive_arrived, out.previous_action, out.distance
    observed_position, observed_direction = out.observed_position, out.observed_direction
    observed_velocity, observed_vorticity = out.observed_velocity, out.observed_vorticity
    q, prefix, step_key, epsilon, mode = policy.q, policy.prefix, policy.step_key, policy.epsilon, policy.mode
    for i in numba.prange(master_position.shape[0]):
        for k in range(dim):
            observed_position[i, k] = master_position[i, k]
            observed_direction[i, k] = master_direction[i, k]
            observed_velocity[i, k] = master_velocity[i, k]
        for k in range(n_omega):
            observed_vorticity[i, k] = master_vorticity[i, k]

        d0, d1, d2, distance = separation_one(master_position, master_target, i, length, dims)
        _store_direction(d0, d1, d2, distance, target_direction, i, dims)
        observed_distance[i] = distance
        arrived = distance < target_radius and not master_frozen[i]
        new_state = state_row(master_vorticity, master_direction, target_direction, i,
                              omega0, omega1, tolerance, dims)
        previous = state[i]
        changed = (not arrived) and previous >= 0 and new_state != previous
        terminal = arrived and previous >= 0 and terminal_update
        choose = (not arrived) and (changed or previous < 0)
        next_state[i] = -1 if arrived else new_state
        flags[i] = ((ARRIVED if arrived else 0) | (CHANGED if changed else 0)
                    | (TERMINAL if terminal else 0) | (CHOOSE if choose else 0))

        if twin[i]:  # the slave is its master: the same distance, to the last bit
            reward[i] = distance - distance
        else:
            s0, s1, s2, slave_distance = separation_one(slave_position, slave_target, i, length, dims)
            reward[i] = slave_distance - distance
            if not changed:
                _store_direction(s0, s1, s2, slave_distance, slave_control, i, dims)
                row = slave_rows[i]
                for k in range(dim):
                    slave_velocity[i, k] = samples[row, k]
                for k in range(n_omega):
                    slave_vorticity[i, k] = samples[row, dim + k]
        if changed:  # the slave restarts from its master: the pair are twins
            twin[i] = True
        previous_action[i] = action[i]
        if choose:
            action[i] = _new_action(q, prefix, step_key, epsilon, mode, ids[i], new_state)
        control_row(action[i], target_direction, master_vorticity, i, tolerance, master_control, i, dims)

        n0, n1, n2, naive_distance = separation_one(naive_position, naive_target, i, length, dims)
        _store_direction(n0, n1, n2, naive_distance, naive_control, i, dims)
        naive_arrived[i] = naive_distance < target_radius and not naive_frozen[i]


SENSE = RowKernel(sense_kernel)  # sense_kernel serially or on numba's threads (:mod:`.row_threads`)


class Population:
    """Kinematic arrays of one population of the shard (positions, directions, history)."""

    def __init__(self, ids: np.ndarray, dim: int) -> None:
        count = len(ids)
        self.ids, self.dims = ids, dimension_tag(dim)
        self.position, self.direction, self.target = (np.zeros((count, dim)) for _ in range(3))
        self.direction[:, 0] = 1.0
        self.release_time = np.zeros(count)
        self.previous_sample = np.zeros((count, swimmers.PREVIOUS_SAMPLE_WIDTH[dim]))
        self.has_history, self.frozen = np.zeros(count, dtype=bool), np.zeros(count, dtype=bool)
        self.control, self.velocity = np.zeros((count, dim)), np.zeros((count, dim))
        self.vorticity = np.zeros((count, 1 if dim == 2 else 3))

    @property
    def arrays(self) -> PopulationArrays:
        """The current arrays as one named bundle for the kernels."""
        return PopulationArrays(self.position, self.direction, self.target, self.release_time,
                                self.previous_sample, self.has_history, self.frozen, self.control,
                                self.velocity, self.vorticity)
