"""ε-greedy, Bellman update (eq. 5) and arbitration of the paper's adversarial Q-learning."""

import numpy as np
import pytest
from scipy import stats

from turbswim_ros.core.params import ParameterError, resolve
from turbswim_ros.core.qlearning import (PARAMETERS, StateChanges, arbitrate, bellman_update,
                                         epsilon_greedy, greedy_actions)


def test_defaults_are_the_papers_table():
    p = resolve(PARAMETERS)
    assert (p.learning_rate, p.discount, p.epsilon, p.update_rule, p.q_initial) == \
        (0.01, 0.99, 0.001, "one_random", 0.0), "defaults must be the paper's table (λ, γ, ε_g)"


@pytest.mark.parametrize("name, value", [("epsilon", 1.5), ("epsilon", -0.1), ("learning_rate", 0.0),
                                         ("learning_rate", 1.2), ("discount", 1.01),
                                         ("update_rule", "some")])
def test_invalid_learning_parameters_are_rejected_by_name(name, value):
    with pytest.raises(ParameterError, match=name):
        resolve(PARAMETERS, {name: value})


def test_bellman_update_hand_computed():
    q = np.array([[1.0, 2.0], [3.0, 5.0]])
    new = bellman_update(q, 0, 1, 0.5, 1, learning_rate=0.1, discount=0.9)
    # (1 − 0.1)·2 + 0.1·(0.5 + 0.9·max(3, 5)) = 1.8 + 0.5 = 2.3
    assert new == pytest.approx(2.3, abs=1e-15), "Bellman eq. (5): (1−λ)Q + λ(R + γ max Q(s'))"
    assert q[0, 1] == new, "the update must be written in place"
    np.testing.assert_array_equal(q[[0, 1, 1], [0, 0, 1]], [1.0, 3.0, 5.0],
                                  err_msg="only Q(s, a) may change in a Bellman update")


def test_bellman_update_terminal_drops_bootstrap():
    q = np.array([[1.0, 2.0], [3.0, 5.0]])
    new = bellman_update(q, 0, 1, 0.5, 1, learning_rate=0.1, discount=0.9, terminal=True)
    assert new == pytest.approx(1.8 + 0.05, abs=1e-15), \
        "an arrival (terminal) has no future: target R alone, no γ max Q(s') term"


def test_bellman_update_reads_bootstrap_before_writing():
    q = np.array([[1.0, 4.0]])
    new = bellman_update(q, 0, 1, 0.0, 0, learning_rate=0.5, discount=1.0)
    assert new == pytest.approx(0.5 * 4.0 + 0.5 * 4.0), \
        "max_a' Q(s', a') must be the value before this update (s' = s)"


def test_bellman_fixed_point_of_a_constant_terminal_reward():
    q = np.zeros((1, 1))
    lam, reward = 0.01, 0.7
    for _ in range(500):
        bellman_update(q, 0, 0, reward, 0, lam, 0.99, terminal=True)
    assert q[0, 0] == pytest.approx(reward * (1 - (1 - lam) ** 500), rel=1e-12), \
        "repeated terminal updates relax geometrically to R: Q_n = R (1 − (1−λ)^n)"


def test_epsilon_zero_is_greedy_with_lowest_index_ties():
    q = np.array([[0.0, 0.0, 0.0, 0.0], [1.0, 3.0, 3.0, 2.0], [-1.0, -2.0, -0.5, -0.5]])
    states = np.array([0, 1, 2, 1, 0])
    u = np.full(states.size, 0.999)
    actions = epsilon_greedy(q, states, u, u, epsilon=0.0)
    np.testing.assert_array_equal(actions, [0, 1, 2, 1, 0],
                                  err_msg="ε = 0 must pick argmax Q with ties to the lowest index")
    np.testing.assert_array_equal(greedy_actions(np.zeros((12, 4)), np.arange(12)), np.zeros(12),
                                  err_msg="a zero Q must start every state at action 0 = T̂ (naive)")
    assert actions.dtype == np.int64


def test_epsilon_one_is_uniform_over_all_actions():
    rng = np.random.default_rng(12)
    q = np.array([[0.0, 9.0, 0.0, 0.0]])
    n = 40_000
    actions = epsilon_greedy(q, np.zeros(n, np.int64), rng.random(n), rng.random(n), epsilon=1.0)
    counts = np.bincount(actions, minlength=4)
    p_value = stats.chisquare(counts).pvalue
    assert p_value > 1e-3, f"ε = 1 must draw all A actions uniformly (greedy included): {counts}"


def test_epsilon_greedy_exact_frequencies_for_given_uniforms():
    n, epsilon, greedy = 4000, 0.25, 2
    q = np.zeros((3, 4))
    q[1, greedy] = 1.0
    i = np.arange(n)
    explore_u = (i + 0.5) / n                 # exactly ε n of them fall below ε
    action_u = (i % 4 + 0.5) / 4              # the explorers cycle through the four actions
    actions = epsilon_greedy(q, np.ones(n, np.int64), explore_u, action_u, epsilon)
    freq = np.bincount(actions, minlength=4) / n
    expected = np.full(4, epsilon / 4)
    expected[greedy] += 1 - epsilon
    np.testing.assert_allclose(freq, expected, atol=0,
                               err_msg="P[ô] = ε/A + (1−ε) δ(ô − ô_max) must hold exactly for these uniforms")


def test_epsilon_greedy_uniform_edges():
    q = np.zeros((1, 4))
    a = epsilon_greedy(q, np.zeros(3, np.int64), np.array([0.5, 0.0, 0.4999]),
                       np.array([0.9, 0.9999999999999999, 0.3]), epsilon=0.5)
    np.testing.assert_array_equal(a, [0, 3, 1], err_msg="explore iff u < ε; floor(u A) stays below A")


def _changes(ids, step=7, seed=0):
    rng = np.random.default_rng(seed)
    ids = np.asarray(ids, np.uint64)
    return StateChanges(step, swimmer_id=ids, previous_state=rng.integers(0, 12, ids.size),
                        action=rng.integers(0, 4, ids.size), next_state=rng.integers(0, 12, ids.size),
                        reward=rng.normal(size=ids.size), terminal=rng.random(ids.size) < 0.2)


def test_state_changes_concatenate_sorts_by_swimmer_id_and_round_trips():
    whole = _changes([3, 10, 42, 7, 1])
    parts = [whole.take([3, 0]), whole.take([2]), StateChanges.empty(7), whole.take([4, 1])]
    joined = StateChanges.concatenate(parts)
    np.testing.assert_array_equal(joined.swimmer_id, [1, 3, 7, 10, 42],
                                  err_msg="joined state changes must be sorted by swimmer id")
    order = np.argsort(whole.swimmer_id)
    for name in ("previous_state", "action", "next_state", "reward", "terminal"):
        np.testing.assert_array_equal(getattr(joined, name), getattr(whole, name)[order],
                                      err_msg=f"column {name} lost its row in concatenate")
    back = StateChanges.from_dict(joined.to_dict())
    assert back.step == 7 and len(back) == 5
    for name in ("swimmer_id", "previous_state", "action", "next_state", "reward", "terminal"):
        np.testing.assert_array_equal(getattr(back, name), getattr(joined, name))
        assert getattr(back, name).dtype == getattr(joined, name).dtype
    assert len(StateChanges.concatenate([], step=3)) == 0
    with pytest.raises(ValueError, match="different steps"):
        StateChanges.concatenate([_changes([1], step=1), _changes([2], step=2)])


def test_arbitration_without_state_change_draws_nothing():
    rng = np.random.default_rng(5)
    before = rng.bit_generator.state
    chosen = arbitrate(StateChanges.empty(3), rng, "one_random")
    assert chosen.size == 0, "no state change, no update"
    assert rng.bit_generator.state == before, "an idle iteration must not consume arbitration draws"


def test_arbitration_picks_exactly_one_and_uses_one_draw():
    changes = _changes(np.arange(20) * 3)
    rng, twin = np.random.default_rng(9), np.random.default_rng(9)
    chosen = arbitrate(changes, rng, "one_random")
    assert chosen.size == 1, "the paper's arbitration applies exactly one state change per iteration"
    assert chosen[0] == twin.integers(20), "one_random must use exactly one rng.integers(count) draw"
    assert rng.bit_generator.state == twin.bit_generator.state


def test_arbitration_is_independent_of_arrival_order():
    whole = _changes(np.random.default_rng(1).choice(10_000, size=50, replace=False))
    shuffle = np.random.default_rng(2)
    picked = []
    for _ in range(5):
        perm = shuffle.permutation(50)
        shards = np.array_split(perm, 4)
        batch = StateChanges.concatenate([whole.take(shards[s]) for s in shuffle.permutation(4)])
        raw = whole.take(perm)      # even an unsorted batch must give the same choice
        for candidate in (batch, raw):
            index = arbitrate(candidate, np.random.default_rng(77), "one_random")
            picked.append(int(candidate.swimmer_id[index[0]]))
    assert len(set(picked)) == 1, f"the arbitrated swimmer depends on message order: {set(picked)}"


def test_arbitration_is_uniform_among_state_changes():
    changes = _changes([5, 2, 9, 1])
    rng = np.random.default_rng(3)
    picks = [int(changes.swimmer_id[arbitrate(changes, rng, "one_random")[0]]) for _ in range(8000)]
    counts = np.array([picks.count(i) for i in (1, 2, 5, 9)])
    assert stats.chisquare(counts).pvalue > 1e-3, f"one state change chosen uniformly at random: {counts}"


def test_arbitration_all_applies_every_change_in_id_order():
    changes = _changes([8, 3, 5])
    rng = np.random.default_rng(0)
    before = rng.bit_generator.state
    chosen = arbitrate(changes, rng, "all")
    np.testing.assert_array_equal(changes.swimmer_id[chosen], [3, 5, 8],
                                  err_msg="'all' must apply every state change, in swimmer-id order")
    assert rng.bit_generator.state == before, "'all' needs no random draw"


def test_arbitration_rejects_two_changes_of_one_swimmer():
    with pytest.raises(ValueError, match="more than one state change"):
        arbitrate(_changes([4, 4]), np.random.default_rng(0), "one_random")


def test_random_tie_break_is_uniform_among_the_maxima_only():
    """Law: with ties drawn at random, every maximum is taken equally often and no other action ever."""
    q = np.array([[0.0, 0.0, 0.0, 0.0], [1.0, 3.0, 3.0, -2.0], [0.5, 0.1, 0.2, 0.3]])
    rng = np.random.default_rng(11)
    n = 40_000
    for state, allowed in ((0, [0, 1, 2, 3]), (1, [1, 2]), (2, [0])):
        actions = greedy_actions(q, np.full(n, state), rng.random(n))
        counts = np.bincount(actions, minlength=4)
        assert set(np.flatnonzero(counts)) == set(allowed), f"state {state}: actions {counts}"
        expected = n / len(allowed)
        assert np.all(np.abs(counts[allowed] - expected) < 5 * np.sqrt(expected)), counts
    # without tie uniforms: the lowest index, as before
    assert greedy_actions(q, np.array([0, 1, 2])).tolist() == [0, 1, 0]
    # the same uniforms give the same choices (shard-independent), and u → 1 stays in range
    u = np.array([0.0, 0.2499, 0.25, 0.9999999999])
    assert greedy_actions(q, np.zeros(4, np.int64), u).tolist() == [0, 0, 1, 3]
