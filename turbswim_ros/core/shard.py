"""A shard of swimmers: masters (smart), their slaves, and naive swimmers.

One :class:`SwimmerShard` owns the swimmers whose global ids fall in its
slice of ``[0, num_swimmers)``, for both the smart population (master–slave
pairs) and the naive population. It is the unit that the in-process engine
runs once and the ``swimmer`` node runs per process, so both execute exactly
the same code. Per iteration ``n`` (see ``docs/architecture.md``):

1. :meth:`sample_positions` — where the flow must be sampled (masters, the
   slaves apart from their master, naive, in that order: a slave that is its
   master's copy takes its master's sample, :mod:`.twins`);
2. :meth:`sense` — from the samples at ``X_n``: arrivals (recorded, swimmers
   re-released), states, the masters' state changes with their adversarial
   rewards ``R^AD = |X^Sl − X^T| − |X − X^T|``, slave re-initialisation, and
   new actions from the Q matrix as it stood before this iteration's update;
3. optionally :meth:`apply_control` (an external controller's ô or actions);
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
from typing import Any, Mapping

import numpy as np

from . import random_streams, swimmers, twins
from .geometry import dimension_tag
from .params import Parameter, ParameterError, ParameterSet
from .qlearning import StateChanges
from .states import StateSpace
from .sensing import (ARRIVED, CHANGED, CHOOSE, EPSILON_GREEDY, EPSILON_GREEDY_RANDOM_TIE, FIXED_ACTION,
                      SENSE, TERMINAL, Policy, Population, SenseConstants, SenseOutput)
from .statistics import MASTER, NAIVE
from .compensation import compensating_directions
from .row_threads import check_threads
from .surfing import surfing_directions

CONTROLLERS = ("adversarial_q", "naive", "surfing", "compensating", "external")
#: Controllers that always need the velocity gradient ∂u_i/∂x_j sampled at the swimmers (extra sample
#: columns); ``external`` samples it when ``observe_velocity_gradient`` asks (:func:`needs_velocity_gradient`).
GRADIENT_CONTROLLERS = ("surfing",)

# Streams of the counter-based generator: one purpose for one population each.
STREAM_MASTER_RELEASE = random_streams.stream_key(random_streams.RELEASE, MASTER)
STREAM_NAIVE_RELEASE = random_streams.stream_key(random_streams.RELEASE, NAIVE)
STREAM_EXPLORATION = random_streams.stream_key(random_streams.EXPLORATION, MASTER)
INITIAL_STEP = -1  # the key of the draws made before the first iteration
_NO_Q = np.zeros((1, 1))  # the Q of a sense pass whose controller does not read one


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
              "shared Q), naive (ô = T̂), surfing (ô ∝ exp(τ∇u)ᵀT̂, Monthiller et al. 2022), "
              "compensating (ô cancels the vorticity's turn of p̂ = T̂), external (ô from an "
              "external controller)", kind="str", choices=CONTROLLERS),
    Parameter("surfing_time", 1.0, "horizon τ of the surfing strategy, in units of τ_Ω (0: naive)",
              unit="tau_omega", low=0.0),
    Parameter("compensation_gain", 1.0, "gain g of the compensating controller: ô_⊥ = −g B ω × T̂ "
              "(1: the vorticity's turn of p̂ = T̂ cancelled; 0: naive)", low=0.0),
    Parameter("observe_velocity_gradient", False, "with controller external: sample ∂u_i/∂x_j at the "
              "swimmers and send it in ControlObservation.velocity_gradient (surfing always samples "
              "it)", kind="bool"),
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


@dataclass(frozen=True)
class Scales:
    """The scales a controller needs to read an observation (``ControlObservation``'s scalars)."""

    u_rms: float                # reference u_rms [m/s]
    omega_rms: float            # reference ω_rms [1/s]
    tau_omega: float            # τ_Ω = 1/ω_rms [s]
    dt: float                   # the step dt_n the swimmers are about to take [s]
    swim_speed: float           # V_s = Ṽ_s u_rms [m/s]
    reorientation_time: float   # B = B̃ τ_Ω [s] (0: p̂ = ô at once; may be inf)
    box_length: float           # L [m]


@dataclass
class Observation:
    """What an external controller sees of the masters at one iteration (``ControlObservation``).

    Arrays are one row per master, in id order: X, p̂, T̂ and u of shape
    ``(count, dim)``, ω ``(count, 1 or 3)``, the state (−1 before the first
    sense), the minimum-image distance |X − X_T| ``(count,)``, and
    ∂u_i/∂x_j ``(count, dim, dim)`` when sampled (:func:`needs_velocity_gradient`).
    """

    step: int
    time: float
    swimmer_id: np.ndarray
    position: np.ndarray
    direction: np.ndarray
    target_direction: np.ndarray
    velocity: np.ndarray
    vorticity: np.ndarray
    state: np.ndarray
    target_distance: np.ndarray
    scales: Scales
    velocity_gradient: np.ndarray | None = None     # (count, dim, dim), ∂u_i/∂x_j, when sampled


def needs_velocity_gradient(swimmers_section: Mapping[str, Any] | ParameterSet) -> bool:
    """Whether the flow must sample ∂u_i/∂x_j at the swimmers of this (resolved) swimmers section:
    for the controllers of :data:`GRADIENT_CONTROLLERS`, and for ``external`` when
    ``observe_velocity_gradient`` is set. The engine, the flow solver and the swimmer node all ask here."""
    params = _with_defaults(swimmers_section)
    return params.controller in GRADIENT_CONTROLLERS or (
        params.controller == "external" and bool(params.observe_velocity_gradient))


def sample_width(dim: int, swimmers: Mapping[str, Any] | ParameterSet | str) -> int:
    """Columns of a swimmer's flow sample: u (dim), ω (1 or 3), and ∂u_i/∂x_j (dim², row-major) where
    :func:`needs_velocity_gradient` says so; ``swimmers`` is the swimmers section or a controller name."""
    section = {"controller": swimmers} if isinstance(swimmers, str) else swimmers
    return dim + (1 if dim == 2 else 3) + (dim * dim if needs_velocity_gradient(section) else 0)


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
    :mod:`.qlearning`); ``threads``: numba threads of its sense and advance kernels
    (``run.swimmer_threads``, :mod:`.row_threads`: the same numbers for any number).
    """

    def __init__(self, params: Mapping[str, Any] | ParameterSet | None, state_space: StateSpace, *,
                 dim: int, length: float, seed: int, u_rms: float, omega_rms: float, epsilon: float,
                 shard_id: int = 0, num_shards: int = 1, time: float = 0.0,
                 tie_break: str = "random", threads: int = 1) -> None:
        self.params = _with_defaults(params)
        if not 0 <= shard_id < num_shards:
            raise ParameterError(f"parameter 'shard_id' = {shard_id!r} is invalid: allowed an integer "
                                 f"in [0, {num_shards - 1}] (num_shards = {num_shards})")
        self.state_space = state_space
        self.dim, self.length, self.seed = dim, float(length), int(seed)
        self.shard_id, self.num_shards = shard_id, num_shards
        self.epsilon = float(epsilon)
        self.tie_break = tie_break
        self.threads = check_threads(threads)
        self.u_rms, self.omega_rms = float(u_rms), float(omega_rms)
        self.swim_speed, self.reorientation_time = swimmers.physical_controls(
            self.params.swim_speed_ratio, self.params.reorientation_ratio, u_rms, omega_rms)
        self.release_distance = self.params.release_distance * self.length
        self.target_radius = self.params.target_radius * self.length
        self.controller = self.params.controller
        self.sample_width = sample_width(dim, self.params)
        self.surfing_horizon = self.params.surfing_time / self.omega_rms     # τ in time units
        self._constants = SenseConstants(*state_space.sensing_constants(self.omega_rms), self.length,
                                          self.target_radius, bool(self.params.terminal_update))
        self._dims = dimension_tag(dim)
        self._exploration_prefix = random_streams.stream_prefix(self.seed, STREAM_EXPLORATION)

        bounds = shard_bounds(self.params.num_swimmers, num_shards)
        ids = np.arange(bounds[shard_id], bounds[shard_id + 1], dtype=np.uint64)
        self.master = Population(ids, dim)
        self._slave = Population(ids, dim)         # a twin's row is its master's (read it via .slave)
        self.naive = Population(ids.copy(), dim)
        self.state = np.full(len(ids), -1, dtype=np.int64)
        self.action = np.zeros(len(ids), dtype=np.int64)
        self.previous_dt = 0.0
        self._entered = np.zeros(0, dtype=np.int64)                  # masters that entered a state at sense
        self._last_target_direction = np.zeros((len(ids), dim))      # T̂ of the masters at sense
        self._slave_rows: np.ndarray | None = None                   # the last sample layout (twins)
        #: Per pair: the slave is its master's bitwise copy (:mod:`.twins`), neither sampled nor integrated
        #: nor written; every slave starts as one.
        self.twin = np.ones(len(ids), dtype=bool)
        #: Compute every slave (no twin survives to a sampling or a step): the reference for the tests.
        self.every_slave = False
        #: Slaves computed so far, of the ``count`` a call: [sampled, integrated] (the rest were twins).
        self.slaves_computed = np.zeros(2, dtype=np.int64)

        everyone = np.ones(len(ids), dtype=bool)
        self._release(self.master, everyone, STREAM_MASTER_RELEASE, INITIAL_STEP, time)
        self._release(self.naive, everyone, STREAM_NAIVE_RELEASE, INITIAL_STEP, time)
        self.master.frozen[:] = self.naive.frozen[:] = False

    # -- public protocol -------------------------------------------------
    @property
    def slave(self) -> Population:
        """The slaves, every row current: a twin's row is written from its master's first (:mod:`.twins`)."""
        twins.write_twins(self.master.arrays, self._slave.arrays, self.twin, self._dims)
        return self._slave

    @property
    def populations(self) -> tuple[Population, Population, Population]:
        """Masters, slaves (every row current, :attr:`slave`) and naive swimmers."""
        return self.master, self.slave, self.naive

    @property
    def num_local(self) -> int:
        return len(self.master.ids)

    def scales(self, dt: float) -> Scales:
        """The run's scales as an observation of iteration with step ``dt`` carries them."""
        return Scales(self.u_rms, self.omega_rms, 1.0 / self.omega_rms, float(dt), self.swim_speed,
                      self.reorientation_time, self.length)

    def sample_positions(self) -> np.ndarray:
        """Positions at which the flow must be sampled: the masters, the slaves apart from their
        master, the naive swimmers (``(2·count + apart, dim)``, each block in id order).

        A slave that is its master's copy (a twin, :mod:`.twins`) takes its master's sample;
        :meth:`sense` accepts this block, or the full ``3·count`` rows (every slave sampled at its
        own position: the same numbers). :attr:`sample_rows` is this block's length.
        """
        master, slave, naive = self.master, self._slave, self.naive
        if self.every_slave:
            twins.part_pairs(master.arrays, slave.arrays, self._last_target_direction, self.twin, self._dims,
                             every=True)
        self._slave_rows, apart = twins.sample_layout(self.twin)
        self.slaves_computed[0] += np.count_nonzero(apart)
        return np.concatenate([master.position, slave.position[apart], naive.position])

    @property
    def sample_rows(self) -> int:
        """Rows of the sample block that :meth:`sense` expects next: those of the last
        :meth:`sample_positions`, or ``3·count`` when it has not been called since the last sense."""
        count = self.num_local
        rows = self._slave_rows
        return 3 * count if rows is None else 2 * count + int(np.count_nonzero(rows >= count))

    def sense(self, samples: np.ndarray, step: int, time: float, dt: float,
              q: np.ndarray | None) -> SenseResult:
        """Process the flow samples of iteration ``step`` at time ``time``.

        ``samples`` has the rows of :meth:`sample_positions` (or all ``3·count``:
        masters, slaves, naive) and the :attr:`sample_width` columns
        ``[u (dim), ω (1 or 3)(, ∂u_i/∂x_j (dim²))]``; ``q`` is the shared Q matrix before this
        iteration's update (``None`` unless the controller is adversarial_q);
        ``dt`` is the step the flow is about to take (re-released swimmers
        start their clock at ``time + dt``). ``samples`` is only read.
        """
        count, dim = self.num_local, self.dim
        n_omega = 1 if dim == 2 else 3
        end, width = dim + n_omega, self.sample_width
        samples = np.asarray(samples, dtype=np.float64)
        rows, layout = self.sample_rows, self._slave_rows
        if samples.shape == (3 * count, width):       # every slave sampled at its own position
            layout = np.arange(count, 2 * count, dtype=np.int64)
        elif samples.shape != (rows, width):
            raise ValueError(f"samples must have shape {(rows, width)} (the rows of sample_positions) "
                             f"or {(3 * count, width)}, got {samples.shape}")
        self._slave_rows = None                        # the layout holds for this sense only
        master, slave, naive = self.master, self._slave, self.naive
        first_naive = samples.shape[0] - count
        master.velocity, master.vorticity = samples[:count, :dim], samples[:count, dim:end]
        naive.velocity, naive.vorticity = samples[first_naive:, :dim], samples[first_naive:, dim:end]

        out = SenseOutput.empty(count, dim, n_omega)
        SENSE(self.threads, master.arrays, slave.arrays, naive.arrays, samples, layout, self.twin, self.state,
              self.action, master.ids, self._policy(q, step), self._constants, out, self._dims)
        target_direction, next_state, reward, flags, naive_arrived = out[:5]

        arrived_master = np.flatnonzero(flags & ARRIVED)
        arrived_naive = np.flatnonzero(naive_arrived)
        arrivals = self._arrivals(time, arrived_master, arrived_naive)
        reported = np.flatnonzero(flags & (CHANGED | TERMINAL))
        state_changes = StateChanges(step=step, swimmer_id=master.ids[reported],
                                     previous_state=self.state[reported], action=out.previous_action[reported],
                                     next_state=next_state[reported], reward=reward[reported],
                                     terminal=(flags[reported] & TERMINAL) != 0)
        self.state = next_state
        # Masters that entered a state (a change, or sensed first after a release) have their new
        # action from the kernel; an external controller's action is recorded for these.
        self._entered = np.flatnonzero(flags & CHOOSE)
        self._last_target_direction = target_direction
        gradient = samples[:count, end:].reshape(count, dim, dim) if width > end else None
        observation = Observation(step, time, master.ids, out.observed_position, out.observed_direction,
                                  target_direction, out.observed_velocity, out.observed_vorticity,
                                  next_state.copy(), out.distance, self.scales(dt), gradient)
        if self.controller == "surfing":          # ô from the local gradient, every iteration
            rows = np.arange(count)
            self.apply_control(rows, np.full(count, -1), surfing_directions(
                gradient, target_direction, self.surfing_horizon))
        elif self.controller == "compensating":   # ô from the local vorticity, every iteration
            rows = np.arange(count)
            self.apply_control(rows, np.full(count, -1), compensating_directions(
                master.vorticity, target_direction, self.reorientation_time, self.params.compensation_gain))

        # Re-release arrived swimmers; they sit still this step (sampled first at step + 1).
        if arrived_master.size:
            self.release_masters(arrived_master, step, time + dt)
        if arrived_naive.size:
            self._release(naive, arrived_naive, STREAM_NAIVE_RELEASE, step, time + dt)
        return SenseResult(state_changes, arrivals, observation)

    def release_masters(self, rows: np.ndarray, step: int, release_time: float) -> None:
        """Re-release the masters ``rows`` (new targets, X and p̂ from the release stream keyed by
        ``step``) and re-initialise their slaves; their clocks restart at ``release_time``. What
        :meth:`sense` does to an arrived master, and what an environment does at a truncation."""
        self._release(self.master, rows, STREAM_MASTER_RELEASE, step, release_time)
        self.twin[rows] = True                     # the slave := its master (:mod:`.twins`)
        self.action[rows] = 0

    def apply_control(self, rows: np.ndarray, actions: np.ndarray,
                      directions: np.ndarray | None = None) -> np.ndarray:
        """Impose an external controller's answer for this iteration; return the masters' actions.

        ``rows`` index the masters steered (others keep ô = T̂, the naive
        fallback); ``actions[j]`` is a discrete action of the state space, or
        ``-1`` where ``directions[j]`` (a unit vector) is ô itself. The action
        a transition records is the one in force when its master entered the
        state (as with the internal controller, which chooses on entry): for
        a master that entered a new state at this iteration it is the
        controller's discrete action, or for a continuous ô the nearest
        discrete action (largest ô·ô_a, :meth:`nearest_actions`). Validated by
        the caller (``graph_io.control_from_message``); ô is used as given, so
        an external naive controller reproduces the internal one bitwise.
        """
        rows = np.asarray(rows, dtype=np.int64)
        actions = np.asarray(actions, dtype=np.int64)
        obs_t, obs_w = self._last_target_direction, self.master.vorticity
        control = self.master.control.copy()
        by_action = actions >= 0
        if (~by_action).any():
            if directions is None:
                raise ValueError("actions of -1 need control directions")
            control[rows[~by_action]] = np.asarray(directions, dtype=np.float64)[~by_action]
        if by_action.any():
            chosen = rows[by_action]
            control[chosen] = self.state_space.control_direction(actions[by_action], obs_t[chosen],
                                                                 obs_w[chosen])
        effective = np.zeros(self.num_local, dtype=np.int64)        # 0 = T̂ where not steered
        effective[rows] = actions
        continuous = rows[~by_action]
        if continuous.size:
            effective[continuous] = self.nearest_actions(control[continuous], obs_t[continuous],
                                                         obs_w[continuous])
        entered = self._entered
        self.action[entered] = effective[entered]
        self.master.control = control
        return effective

    def nearest_actions(self, directions: np.ndarray, target_direction: np.ndarray,
                        vorticity: np.ndarray) -> np.ndarray:
        """The discrete action whose ô_a is closest to each direction (largest ô·ô_a; ties: lowest a)."""
        count = len(directions)
        dots = np.stack([np.einsum("ij,ij->i", directions, self.state_space.control_direction(
            np.full(count, a), target_direction, vorticity)) for a in range(self.state_space.num_actions)])
        return np.argmax(dots, axis=0).astype(np.int64) if count else np.zeros(0, np.int64)

    def advance(self, dt: float) -> None:
        """Integrate eqs. (3)–(4) of every swimmer over ``dt`` with the samples of :meth:`sense`.

        One in-place pass per population (:func:`.swimmers.advance_population`:
        u, ω and ô extrapolated to mid-step from this and the previous
        iteration's samples, AB2 on u, midpoint swimming with p̂ from two
        Strang half steps; second order in ``dt`` for X and p̂, first order on
        a swimmer's first step after a release; its module docstring says
        why). This iteration's samples become each swimmer's history. A slave
        that is its master's copy (a twin, :mod:`.twins`) is not integrated: it
        is its master; where the master's ô leaves T̂ the pair parts first.
        """
        master, slave, naive = self.master, self._slave, self.naive
        twins.part_pairs(master.arrays, slave.arrays, self._last_target_direction, self.twin, self._dims,
                         every=self.every_slave)
        self.slaves_computed[1] += len(self.twin) - np.count_nonzero(self.twin)
        for pop, skip in ((master, None), (slave, self.twin), (naive, None)):
            swimmers.advance_population(pop.position, pop.direction, pop.previous_sample,
                                        pop.has_history, pop.frozen, pop.velocity, pop.vorticity,
                                        pop.control, dt, self.previous_dt, self.swim_speed,
                                        self.reorientation_time, self.length, skip, self.threads)
        self.previous_dt = dt

    def warm_up(self) -> None:
        """Compile this shard's sense and advance kernels (serial or threaded, :mod:`.row_threads`)
        by running them once on a copy of the shard with zero samples; the shard is untouched.

        A node calls it before it joins the lockstep: a cold threaded compilation takes about a
        minute a kernel, longer than the lockstep's waits (``graph.timeout_s``), and numba caches it
        for the next start."""
        import copy

        twin = copy.deepcopy(self)
        rows = len(twin.sample_positions())
        q = np.zeros((self.state_space.num_states, self.state_space.num_actions))
        twin.sense(np.zeros((rows, self.sample_width)), 0, 0.0, 1e-3,
                   q if self.controller == "adversarial_q" else None)
        twin.advance(1e-3)

    # -- helpers ----------------------------------------------------------
    def _arrivals(self, time: float, arrived_master: np.ndarray, arrived_naive: np.ndarray) -> Arrivals:
        ids = np.concatenate([self.master.ids[arrived_master], self.naive.ids[arrived_naive]])
        population = np.concatenate([np.full(len(arrived_master), MASTER, dtype=np.uint8),
                                     np.full(len(arrived_naive), NAIVE, dtype=np.uint8)])
        release = np.concatenate([self.master.release_time[arrived_master],
                                  self.naive.release_time[arrived_naive]])
        return Arrivals(ids, population, release, np.full(len(ids), float(time)))

    def _policy(self, q: np.ndarray | None, step: int) -> Policy:
        """How the sense kernel picks the actions of masters entering a state at ``step``."""
        if self.controller != "adversarial_q":
            return Policy(_NO_Q, np.uint64(0), np.uint64(0), 0.0, FIXED_ACTION)
        if q is None:
            raise ValueError("the adversarial_q controller needs the shared Q matrix")
        q = np.ascontiguousarray(q, dtype=np.float64)
        if q.shape != (self.state_space.num_states, self.state_space.num_actions):
            raise ValueError(f"Q must have shape {(self.state_space.num_states, self.state_space.num_actions)}, "
                             f"got {q.shape}")
        mode = EPSILON_GREEDY_RANDOM_TIE if self.tie_break == "random" else EPSILON_GREEDY
        return Policy(q, self._exploration_prefix, random_streams.step_word(step), self.epsilon, mode)

    def _release(self, pop: Population, mask: np.ndarray, stream: int, step: int,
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
        pop.previous_sample[mask] = 0.0
        pop.has_history[mask] = False
        pop.frozen[mask] = True
        if pop is self.master:
            self.state[mask] = -1
