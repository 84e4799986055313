"""The learner owning the shared Q matrix: arbitration, history, reproducibility, checkpoints."""

import numpy as np
import pytest

from turbswim_ros.core.learner import Learner
from turbswim_ros.core.params import ParameterError
from turbswim_ros.core.qlearning import StateChanges, bellman_update, epsilon_greedy

S, A = 12, 4


def random_iteration(step, rng, n_swimmers=200, p_change=0.05):
    """A synthetic iteration: each swimmer changes state with probability p_change."""
    ids = np.flatnonzero(rng.random(n_swimmers) < p_change).astype(np.uint64)
    n = ids.size
    return StateChanges(step, swimmer_id=ids, previous_state=rng.integers(0, S, n),
                        action=rng.integers(0, A, n), next_state=rng.integers(0, S, n),
                        reward=rng.normal(0.0, 0.1, n), terminal=rng.random(n) < 0.1)


def run(learner, iterations, data_seed=0, first_step=0):
    rng = np.random.default_rng(data_seed)
    for _ in range(first_step):
        random_iteration(0, rng)
    out = []
    for step in range(first_step, first_step + iterations):
        out.append(learner.process(random_iteration(step, rng)))
    return out


def test_one_update_per_iteration_with_state_changes_none_without():
    learner = Learner(S, A, seed=1)
    rng = np.random.default_rng(4)
    for step in range(300):
        changes = random_iteration(step, rng, n_swimmers=30, p_change=0.03)
        before = learner.q.copy()
        applied = learner.process(changes)
        changed = np.count_nonzero(learner.q != before)
        if len(changes):
            assert len(applied) == 1, "the paper's arbitration applies exactly one state change per iteration"
            assert changed <= 1, "one Bellman update changes one Q entry"
            s, a = int(applied.state[0]), int(applied.action[0])
            assert applied.q_old[0] == before[s, a] and applied.q_new[0] == learner.q[s, a]
        else:
            assert len(applied) == 0 and changed == 0, "an iteration without state change must not update Q"
    assert learner.version == 300, "version counts processed iterations"


def test_rule_none_freezes_q_and_draws_nothing():
    """A frozen policy (update_rule none): Q, its history and the arbitration generator never move."""
    learner = Learner(S, A, params={"update_rule": "none"}, seed=2)
    learner.resume_from(np.random.default_rng(8).normal(size=(S, A)), version=0)
    q0, state0 = learner.q.copy(), learner.rng.bit_generator.state
    applied = run(learner, 200)
    assert sum(len(a) for a in applied) == 0, "a frozen learner applies no update"
    assert np.array_equal(learner.q, q0), "a frozen learner's Q must not change"
    assert learner.rng.bit_generator.state == state0, "a frozen learner draws nothing"
    assert learner.version == 200 and len(learner.history) == 0


def test_idle_iteration_consumes_no_random_draw():
    learner = Learner(S, A, seed=3)
    before = learner.rng.bit_generator.state
    for step in range(10):
        learner.process(StateChanges.empty(step))
    assert learner.rng.bit_generator.state == before, "idle iterations must not advance the arbitration rng"


def test_rule_all_applies_every_change_in_id_order():
    learner = Learner(S, A, params={"update_rule": "all", "learning_rate": 0.3, "discount": 0.9}, seed=0)
    reference = learner.q.copy()
    rng = np.random.default_rng(8)
    for step in range(50):
        changes = random_iteration(step, rng, n_swimmers=120, p_change=0.3)   # repeats of (s, a) occur
        applied = learner.process(changes)
        assert len(applied) == len(changes), "'all' must apply every state change"
        order = np.argsort(changes.swimmer_id)
        for row, i in enumerate(order):
            s, a = changes.previous_state[i], changes.action[i]
            assert applied.q_old[row] == reference[s, a], "q_old must be Q(s, a) just before its update"
            bellman_update(reference, s, a, changes.reward[i], changes.next_state[i], 0.3, 0.9,
                           bool(changes.terminal[i]))
            assert applied.q_new[row] == reference[s, a]
        np.testing.assert_array_equal(learner.q, reference,
                                      err_msg="'all' must apply eq. (5) sequentially in swimmer-id order")


def test_same_seed_same_updates_different_seed_different():
    a, b, c = Learner(S, A, seed=11), Learner(S, A, seed=11), Learner(S, A, seed=12)
    ua, ub, uc = run(a, 400), run(b, 400), run(c, 400)
    ids = [np.concatenate([u.swimmer_id for u in us]) for us in (ua, ub, uc)]
    np.testing.assert_array_equal(ids[0], ids[1], err_msg="same seed must arbitrate the same state changes")
    np.testing.assert_array_equal(a.q, b.q, err_msg="same seed must give a bitwise identical Q")
    assert not np.array_equal(ids[0], ids[2]), "a different seed must arbitrate differently"
    assert not np.array_equal(a.q, c.q)


def test_checkpoint_restore_continues_bitwise(tmp_path):
    params = {"snapshot_interval": 7, "learning_rate": 0.05}
    straight = Learner(S, A, params=params, seed=21)
    run(straight, 250)

    first = Learner(S, A, params=params, seed=21)
    run(first, 120)
    first.checkpoint(tmp_path / "learner.npz")
    resumed = Learner.restore(tmp_path / "learner.npz")
    assert resumed.version == 120 and resumed.params.as_dict() == first.params.as_dict()
    run(resumed, 130, first_step=120)

    np.testing.assert_array_equal(resumed.q, straight.q,
                                  err_msg="a restored learner must continue bitwise like an uninterrupted one")
    assert resumed.rng.bit_generator.state == straight.rng.bit_generator.state
    h1, h2 = straight.history.updates(), resumed.history.updates()
    for name in h1:
        np.testing.assert_array_equal(h1[name], h2[name], err_msg=f"update history column {name} differs")
    for x, y in zip(straight.history.snapshots(), resumed.history.snapshots()):
        np.testing.assert_array_equal(x, y, err_msg="Q snapshots differ after restore")


def test_history_records_updates_and_periodic_snapshots():
    learner = Learner(S, A, params={"snapshot_interval": 10}, seed=2)
    applied = run(learner, 95)
    updates = learner.history.updates()
    assert len(learner.history) == sum(len(u) for u in applied)
    np.testing.assert_array_equal(updates["q_new"], np.concatenate([u.q_new for u in applied]))
    versions, steps, stack = learner.history.snapshots()
    np.testing.assert_array_equal(versions, np.arange(0, 95, 10), err_msg="a snapshot at 0 and every 10 iterations")
    np.testing.assert_array_equal(steps[1:], versions[1:] - 1)
    assert stack.shape == (10, S, A)
    np.testing.assert_array_equal(stack[0], np.zeros((S, A)))
    # replaying the recorded updates from Q = 0 must reproduce the final Q
    q = np.zeros((S, A))
    for s, a, v in zip(updates["state"], updates["action"], updates["q_new"]):
        q[s, a] = v
    np.testing.assert_array_equal(q, learner.q, err_msg="the update history must reproduce Q")


def test_control_map_is_greedy_with_lowest_index_ties():
    learner = Learner(S, A, seed=0)
    np.testing.assert_array_equal(learner.control_map(), np.zeros(S),
                                  err_msg="Q = 0 must give the naive control map (action 0 = T̂ everywhere)")
    q = np.zeros((S, A))
    q[3, 2] = 1.0
    q[5, [1, 3]] = 2.0
    learner.resume_from(q, 40)
    expected = np.zeros(S, np.int64)
    expected[3], expected[5] = 2, 1
    np.testing.assert_array_equal(learner.control_map(), expected)
    assert learner.version == 40
    with pytest.raises(ValueError, match="shape"):
        learner.resume_from(np.zeros((13, 6)), 0)


def test_learning_finds_the_rewarded_action():
    """A toy problem: in every state only action 3 earns a positive reward."""
    learner = Learner(4, 4, params={"learning_rate": 0.1, "epsilon": 0.2}, seed=5)
    rng = np.random.default_rng(6)
    state = np.zeros(20, np.int64)
    for step in range(3000):
        actions = epsilon_greedy(learner.q, state, rng.random(20), rng.random(20), 0.2)
        nxt = rng.integers(0, 4, 20)
        change = nxt != state
        ids = np.flatnonzero(change).astype(np.uint64)
        reward = np.where(actions[change] == 3, 1.0, -0.1)
        learner.process(StateChanges(step, swimmer_id=ids, previous_state=state[change],
                                     action=actions[change], next_state=nxt[change], reward=reward,
                                     terminal=np.ones(ids.size, bool)))
        state = nxt
    np.testing.assert_array_equal(learner.control_map(), np.full(4, 3),
                                  err_msg="Q-learning must converge to the rewarded action in every state")


def test_invalid_inputs_are_rejected():
    with pytest.raises(ParameterError, match="snapshot_interval"):
        Learner(S, A, params={"snapshot_interval": 0})
    with pytest.raises(ParameterError, match="unknown"):
        Learner(S, A, params={"learnig_rate": 0.1})
    learner = Learner(S, A, seed=0)
    bad = StateChanges(0, swimmer_id=[1], previous_state=[S], action=[0], next_state=[0], reward=[0.0],
                       terminal=[False])
    with pytest.raises(ValueError, match="previous_state"):
        learner.process(bad)


def test_terminal_change_ignores_next_state():
    learner = Learner(S, A, params={"learning_rate": 0.5}, seed=0)
    learner.q[:] = 10.0
    applied = learner.process(StateChanges(0, swimmer_id=[4], previous_state=[2], action=[1], next_state=[-1],
                                           reward=[1.0], terminal=[True]))
    assert applied.q_new[0] == pytest.approx(0.5 * 10.0 + 0.5 * 1.0), \
        "an arrival updates toward R alone, whatever next_state holds"


def test_a_random_initial_q_is_drawn_once_from_the_arbitration_generator():
    """q_initial_spread s: Q(s, a) = q_initial + s·U(−1, 1), reproducible for a seed; s = 0 draws nothing."""
    flat = Learner(12, 4, {"q_initial": 0.5}, seed=3)
    assert np.array_equal(flat.q, np.full((12, 4), 0.5))
    untouched = np.random.default_rng(3)
    assert flat.rng.uniform() == untouched.uniform(), "a flat Q must not consume an arbitration draw"
    a = Learner(12, 4, {"q_initial": 0.5, "q_initial_spread": 0.1}, seed=3)
    b = Learner(12, 4, {"q_initial": 0.5, "q_initial_spread": 0.1}, seed=3)
    assert np.array_equal(a.q, b.q), "the random start must be reproducible for a seed"
    assert np.all(np.abs(a.q - 0.5) <= 0.1) and np.unique(a.q).size == 48
    assert np.array_equal(a.history.snapshots()[2][0], a.q), "the version-0 snapshot is the random start"
    with pytest.raises(ParameterError, match="q_initial_spread"):
        Learner(12, 4, {"q_initial_spread": -1.0}, seed=3)
