"""Swimmer shards: master–slave bookkeeping, adversarial reward, shard invariance, arrivals.

The flow here is the steady Taylor–Green cellular flow sampled analytically,
so the shard is tested apart from the DNS.
"""

from __future__ import annotations

import numpy as np
import pytest

from turbswim_ros.core import qlearning
from turbswim_ros.core.params import ParameterError, resolve
from turbswim_ros.core.qlearning import StateChanges
from turbswim_ros.core.shard import MASTER, NAIVE, PARAMETERS, SwimmerShard, shard_bounds
from turbswim_ros.core.states import state_space

L = 2.0 * np.pi


def cellular_samples(positions: np.ndarray, amplitude: float = 1.0) -> np.ndarray:
    """u = A(sin x cos y, −cos x sin y), ω = ∂x u_y − ∂y u_x = 2A sin x sin y."""
    x, y = positions[:, 0], positions[:, 1]
    u = amplitude * np.sin(x) * np.cos(y)
    v = -amplitude * np.cos(x) * np.sin(y)
    w = 2.0 * amplitude * np.sin(x) * np.sin(y)
    return np.stack([u, v, w], axis=1)


def make_shard(shard_id: int = 0, num_shards: int = 1, *, controller: str = "adversarial_q",
               num_swimmers: int = 40, epsilon: float = 0.2, tie_break: str = "lowest",
               **swimmer_params) -> SwimmerShard:
    params = {"num_swimmers": num_swimmers, "controller": controller, "swim_speed_ratio": 1.0,
              "reorientation_ratio": 0.5, **swimmer_params}
    return SwimmerShard(params, state_space(2), dim=2, length=L, seed=1234, u_rms=1.0,
                        omega_rms=1.0, epsilon=epsilon, shard_id=shard_id, num_shards=num_shards,
                        tie_break=tie_break)


def run(shards: list[SwimmerShard], steps: int, q: np.ndarray, dt: float = 0.02,
        sample=cellular_samples) -> list[tuple[StateChanges, np.ndarray]]:
    history = []
    for step in range(steps):
        results = [s.sense(sample(s.sample_positions()), step, step * dt, dt, q) for s in shards]
        changes = StateChanges.concatenate([r.state_changes for r in results], step=step)
        arrivals = np.concatenate([r.arrivals.swimmer_id * 10 + r.arrivals.population
                                   for r in results])
        history.append((changes, np.sort(arrivals)))
        for s in shards:
            s.advance(dt)
    return history


def test_reward_is_zero_when_the_master_acts_naively():
    shard = make_shard(controller="naive")
    history = run([shard], 400, q=None)
    rewards = np.concatenate([c.reward[~c.terminal] for c, _ in history])
    assert rewards.size > 20, "expected state changes in the cellular flow"
    assert np.all(rewards == 0.0), ("adversarial reward R^AD = |X^Sl−X^T| − |X−X^T| must vanish "
                                    f"when the master is naive; max |R| = {np.abs(rewards).max()}")


def test_results_do_not_depend_on_the_number_of_shards():
    rng = np.random.default_rng(5)
    q = rng.normal(size=(12, 4))
    one = run([make_shard()], 300, q)
    three = run([make_shard(k, 3) for k in range(3)], 300, q)
    for (c1, a1), (c3, a3) in zip(one, three):
        for name in ("swimmer_id", "previous_state", "action", "next_state", "reward", "terminal"):
            assert np.array_equal(getattr(c1, name), getattr(c3, name)), (
                f"state change field {name} differs between 1 and 3 shards at step {c1.step}")
        assert np.array_equal(a1, a3), "arrivals differ between 1 and 3 shards"
    assert sum(len(c) for c, _ in one) > 50


def test_slave_restarts_from_master_at_each_state_change():
    q = np.random.default_rng(2).normal(size=(12, 4))
    shard = make_shard()
    dt = 0.02
    for step in range(200):
        result = shard.sense(cellular_samples(shard.sample_positions()), step, step * dt, dt, q)
        changed = np.isin(shard.master.ids, result.state_changes.swimmer_id[~result.state_changes.terminal])
        assert np.array_equal(shard.slave.position[changed], shard.master.position[changed]), (
            "slave position must be re-initialised to the master's at a state change")
        assert np.array_equal(shard.slave.direction[changed], shard.master.direction[changed])
        assert np.array_equal(shard.slave.previous_sample[changed], shard.master.previous_sample[changed]) \
            and np.array_equal(shard.slave.has_history[changed], shard.master.has_history[changed]), (
                "the slave continues the master's path: it takes the master's previous sample "
                "(the history of the multistep step)")
        shard.advance(dt)


def test_naive_swimmer_in_still_fluid_arrives_after_free_flight_time():
    shard = make_shard(controller="naive", num_swimmers=5, reorientation_ratio=0.0, swim_speed_ratio=1.0)
    dt = 1e-3
    expected = (L / 3 - L / 50) / shard.swim_speed
    still = lambda positions: np.zeros((len(positions), 3))  # noqa: E731
    arrival_time = {}
    for step in range(int(1.2 * expected / dt)):
        result = shard.sense(still(shard.sample_positions()), step, step * dt, dt, None)
        a = result.arrivals
        for i, pop, t0, t1 in zip(a.swimmer_id, a.population, a.release_time, a.arrival_time):
            arrival_time.setdefault((int(i), int(pop)), t1 - t0)
        shard.advance(dt)
    assert len(arrival_time) == 10, "every master and naive swimmer must arrive in still fluid"
    for key, T in arrival_time.items():
        assert abs(T - expected) <= dt * (1 + 1e-9), (
            f"swimmer {key}: arrival after {T}, free flight (L/3 − L/50)/V_s = {expected} (one step {dt})")


def test_released_swimmer_starts_at_release_distance_from_a_new_target():
    shard = make_shard(controller="naive", num_swimmers=8, reorientation_ratio=0.0)
    dt = 2e-3
    still = lambda positions: np.zeros((len(positions), 3))  # noqa: E731
    old_target = shard.naive.target.copy()
    for step in range(2000):
        result = shard.sense(still(shard.sample_positions()), step, step * dt, dt, None)
        if len(result.arrivals):
            break
        shard.advance(dt)
    moved = np.any(shard.naive.target != old_target, axis=1)
    assert moved.any(), "an arrived naive swimmer must get a new target"
    assert not shard.naive.has_history[moved].any() and not shard.naive.previous_sample[moved].any(), (
        "a released swimmer has no history: its first step is the first-order start")
    shard.advance(dt)
    assert not shard.naive.has_history[moved].any(), (
        "a swimmer released at this iteration sits still and takes no history from its old position")
    d = np.linalg.norm(((shard.naive.position - shard.naive.target + L / 2) % L) - L / 2, axis=1)
    assert np.allclose(d[moved], L / 3, rtol=0, atol=1e-12), "release must be at distance L/3 (minimum image)"


def test_external_naive_directions_reproduce_the_internal_naive_controller():
    internal = make_shard(controller="naive")
    external = make_shard(controller="external")
    dt = 0.02
    for step in range(300):
        internal.sense(cellular_samples(internal.sample_positions()), step, step * dt, dt, None)
        obs = external.sense(cellular_samples(external.sample_positions()), step, step * dt, dt,
                             None).observation
        rows = np.arange(external.num_local)
        external.apply_control(rows, np.full(rows.size, -1), obs.target_direction)
        internal.advance(dt)
        external.advance(dt)
    for pop_i, pop_e in zip(internal.populations, external.populations):
        assert np.array_equal(pop_i.position, pop_e.position), (
            "external ô = T̂ must give bitwise the trajectories of the internal naive controller")


def test_invalid_parameters_are_rejected_with_name_and_range():
    with pytest.raises(ParameterError, match="swim_speed_ratio"):
        make_shard(swim_speed_ratio=-1.0)
    with pytest.raises(ParameterError, match="shard_id"):
        make_shard(shard_id=3, num_shards=3)


def test_invalid_section_values_are_rejected_where_the_configuration_is_resolved():
    """The shard takes resolved values; the swimmers and learning sections are checked once, by
    :func:`core.params.resolve`, with the parameter's name and range."""
    with pytest.raises(ParameterError, match="controller"):
        resolve(PARAMETERS, {"controller": "clever"}, section="swimmers")
    with pytest.raises(ParameterError, match="epsilon"):
        resolve(qlearning.PARAMETERS, {"epsilon": 1.5}, section="learning")
    with pytest.raises(ParameterError, match="tie_break"):
        resolve(qlearning.PARAMETERS, {"tie_break": "first"}, section="learning")


def test_a_resolved_parameter_set_and_its_plain_mapping_build_the_same_shard():
    """Law: a shard fills in the defaults only, so a resolved set and the bare values it came from
    give bitwise the same swimmers."""
    given = {"num_swimmers": 40, "controller": "adversarial_q", "reorientation_ratio": 0.25}
    shards = [SwimmerShard(p, state_space(2), dim=2, length=L, seed=9, u_rms=1.0, omega_rms=1.0,
                           epsilon=0.2, tie_break="lowest")
              for p in (given, resolve(PARAMETERS, given, section="swimmers"))]
    assert shards[0].params.as_dict() == shards[1].params.as_dict()
    assert shards[0].reorientation_time == 0.25 and shards[0].params.target_radius == 1.0 / 50.0
    q = np.random.default_rng(4).normal(size=(12, 4))
    first, second = run(shards[:1], 50, q), run(shards[1:], 50, q)
    assert all(np.array_equal(a.reward, b.reward) for (a, _), (b, _) in zip(first, second))
    assert np.array_equal(shards[0].master.position, shards[1].master.position)


def test_shard_bounds_split_the_ids_into_near_equal_contiguous_slices():
    bounds = shard_bounds(41, 4)
    assert bounds.tolist() == [0, 10, 20, 31, 41] and bounds.dtype == np.int64
    shards = [make_shard(k, 4, num_swimmers=41) for k in range(4)]
    for k, shard in enumerate(shards):
        assert shard.master.ids.tolist() == list(range(bounds[k], bounds[k + 1])), (
            f"shard {k} must own the global ids [bounds[k], bounds[k+1])")
    assert shard_bounds(5, 5).tolist() == list(range(6)) and shard_bounds(3, 1).tolist() == [0, 3]


def _first_master_arrival(terminal_update: bool) -> StateChanges:
    """Still fluid, B = 0, naive: the masters swim straight at their targets; the iteration of the
    first master arrival."""
    shard = make_shard(controller="naive", num_swimmers=6, reorientation_ratio=0.0,
                       terminal_update=terminal_update)
    dt = 2e-3
    for step in range(2500):
        result = shard.sense(np.zeros((18, 3)), step, step * dt, dt, None)
        if np.any(result.arrivals.population == MASTER):
            return result
        shard.advance(dt)
    raise AssertionError("no master arrived in still fluid")


@pytest.mark.parametrize("terminal_update", [True, False])
def test_terminal_update_decides_whether_an_arrival_is_a_state_change(terminal_update):
    """Law: with terminal_update an arriving master reports a terminal state change (next state −1,
    reward R^AD at arrival); without it the arrival reports no state change at all."""
    result = _first_master_arrival(terminal_update)
    arrived = result.arrivals.swimmer_id[result.arrivals.population == MASTER]
    changes = result.state_changes
    reported = np.isin(changes.swimmer_id, arrived)
    if terminal_update:
        assert reported.sum() == len(arrived), "each arriving master reports one state change"
        assert changes.terminal[reported].all() and np.all(changes.next_state[reported] == -1), (
            "an arrival is a terminal state change (next state −1)")
    else:
        assert not reported.any(), "with terminal_update false an arrival is no state change"
        assert not changes.terminal.any(), "with terminal_update false nothing is terminal"


def test_arrivals_are_labelled_by_population():
    shard = make_shard(controller="naive", num_swimmers=6, reorientation_ratio=0.0)
    dt = 2e-3
    seen = set()
    for step in range(2500):
        result = shard.sense(np.zeros((18, 3)), step, step * dt, dt, None)
        seen.update(result.arrivals.population.tolist())
        shard.advance(dt)
    assert seen == {MASTER, NAIVE}, f"arrivals must come from masters (0) and naive (2), got {seen}"


def test_sensing_does_not_depend_on_the_shard_layout():
    """Observations and control directions of each swimmer are bitwise those of a single shard."""
    q = np.random.default_rng(7).normal(size=(12, 4))
    one, four = make_shard(num_swimmers=41), [make_shard(k, 4, num_swimmers=41) for k in range(4)]
    dt = 0.02
    for step in range(120):
        whole = one.sense(cellular_samples(one.sample_positions()), step, step * dt, dt, q).observation
        parts = [s.sense(cellular_samples(s.sample_positions()), step, step * dt, dt, q).observation
                 for s in four]
        for name in ("position", "direction", "target_direction", "velocity", "vorticity", "state"):
            assert np.array_equal(getattr(whole, name), np.concatenate([getattr(o, name) for o in parts])), \
                f"observation field {name} depends on the shard layout at step {step}"
        for k in range(3):
            assert np.array_equal(one.populations[k].control,
                                  np.concatenate([s.populations[k].control for s in four])), \
                f"control directions of population {k} depend on the shard layout"
        one.advance(dt)
        for s in four:
            s.advance(dt)


def test_restarted_slave_is_advanced_with_the_flow_at_its_new_position():
    """A slave re-initialised to its master at a state change sits at X, so it feels u(X), ω(X):
    when the master then acts naively too, master and slave advance identically."""
    q = np.zeros((12, 4))
    q[::2, 2] = 1.0  # even states: greedy T̂⊥ (master and slave diverge); odd states: naive
    shard = make_shard(epsilon=0.0, num_swimmers=60)
    dt, checked = 0.02, 0
    for step in range(300):
        result = shard.sense(cellular_samples(shard.sample_positions()), step, step * dt, dt, q)
        c = result.state_changes
        rows = np.flatnonzero(np.isin(shard.master.ids, c.swimmer_id[~c.terminal]))
        naive_now = rows[shard.action[rows] == 0]
        shard.advance(dt)
        assert np.array_equal(shard.slave.position[naive_now], shard.master.position[naive_now]), (
            "a slave restarted from its master must be advanced with the samples at the master's "
            "position: with both acting naively their positions must stay equal")
        checked += len(naive_now)
    assert checked > 20, "expected state changes into naive states"


@pytest.mark.parametrize("tie_break", ["lowest", "random"])
def test_tie_break_decides_how_smart_swimmers_start_from_a_flat_q(tie_break):
    """Law: with Q = 0 everywhere, 'lowest' starts every master naive (action 0, reward 0);
    'random' draws the actions uniformly, and the draws do not depend on the sharding."""
    q = np.zeros((12, 4))
    whole = make_shard(num_swimmers=4000, epsilon=0.0, tie_break=tie_break)
    whole.sense(cellular_samples(whole.sample_positions()), 0, 0.0, 0.02, q)
    counts = np.bincount(whole.action, minlength=4)
    if tie_break == "lowest":
        assert counts.tolist() == [4000, 0, 0, 0]
    else:
        assert np.all(np.abs(counts - 1000) < 5 * np.sqrt(1000)), f"actions not uniform: {counts}"
    parts = [make_shard(k, 3, num_swimmers=4000, epsilon=0.0, tie_break=tie_break) for k in range(3)]
    for part in parts:
        part.sense(cellular_samples(part.sample_positions()), 0, 0.0, 0.02, q)
    assert np.array_equal(np.concatenate([p.action for p in parts]), whole.action)


@pytest.mark.parametrize("tie_break", ["lowest", "random"])
def test_a_master_entering_a_state_takes_the_epsilon_greedy_action_of_its_own_draws(tie_break):
    """The sense kernel's choice is qlearning.epsilon_greedy on the master's counter-based draws of
    that step (stream EXPLORATION, keyed by id and step): checked row by row at every state entry,
    with Q rows that tie, ε large enough that exploration is exercised, and the new action's ô."""
    from turbswim_ros.core import random_streams
    from turbswim_ros.core.shard import STREAM_EXPLORATION

    rng = np.random.default_rng(3)
    q = rng.integers(0, 3, size=(12, 4)).astype(float)       # many ties between maxima
    shard = make_shard(num_swimmers=300, epsilon=0.3, tie_break=tie_break)
    dt, entries = 0.02, 0
    for step in range(80):
        shard.sense(cellular_samples(shard.sample_positions()), step, step * dt, dt, q)
        entered = shard._entered
        ids = shard.master.ids[entered]
        u = random_streams.uniforms(shard.seed, STREAM_EXPLORATION, ids, step, 3)
        expected = qlearning.epsilon_greedy(q, shard.state[entered], u[:, 0], u[:, 1], 0.3,
                                            u[:, 2] if tie_break == "random" else None)
        assert np.array_equal(shard.action[entered], expected), f"step {step}: actions differ from the rule"
        control = shard.state_space.control_direction(expected, shard._last_target_direction[entered],
                                                      shard.master.vorticity[entered])
        assert np.array_equal(shard.master.control[entered], control), f"step {step}: ô of the new action"
        entries += entered.size
        shard.advance(dt)
    assert entries > 300, f"expected many state entries, got {entries}"


@pytest.mark.parametrize("controller", ["adversarial_q", "naive", "surfing", "compensating", "external"])
def test_a_warm_up_leaves_the_shard_as_it_was(controller):
    """SwimmerShard.warm_up (a node compiles its kernels before the lockstep) runs sense and advance
    on a copy: the shard then runs bitwise as one that was never warmed up."""
    q = np.random.default_rng(3).standard_normal((12, 4))
    warmed, cold = make_shard(controller=controller), make_shard(controller=controller)
    sample = cellular_samples
    if controller == "surfing":      # u, ω and the velocity gradient's four columns
        sample = lambda p: np.concatenate([cellular_samples(p), np.zeros((len(p), 4))], axis=1)  # noqa: E731
    run([warmed], 3, q, sample=sample)
    run([cold], 3, q, sample=sample)
    warmed.warm_up()
    for a, b in zip(run([warmed], 30, q, sample=sample), run([cold], 30, q, sample=sample)):
        assert a[0].swimmer_id.tolist() == b[0].swimmer_id.tolist() and np.array_equal(a[0].reward, b[0].reward)
        assert np.array_equal(a[1], b[1])
    for p, r in zip(warmed.populations, cold.populations):
        assert np.array_equal(p.position, r.position) and np.array_equal(p.direction, r.direction)
    assert np.array_equal(warmed.state, cold.state) and np.array_equal(warmed.twin, cold.twin)
