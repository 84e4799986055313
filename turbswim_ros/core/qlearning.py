"""Tabular Q-learning pieces of the adversarial scheme: ε-greedy, Bellman update, arbitration.

The paper (Alageshan, Verma, Bec, Pandit, section "Adversarial Q-learning for
smart microswimmers") shares one Q matrix among all masters. Each master picks
its control direction ô by the ε-greedy rule of Watkins & Dayan (1992),

    P[ô] = ε_g/A + (1 − ε_g) δ(ô − ô_max),   ô_max = argmax_a Q(s, a),

and Q is updated only on a state change, by the Bellman equation (5),

    Q(s, a) ← (1 − λ) Q(s, a) + λ [R + γ max_a' Q(s', a')],

with the adversarial reward R^AD = |X^Sl − X^T| − |X − X^T|. To make the
shared Q converge fast, "at each iteration, we choose one microswimmer at
random, from the set of microswimmers that have undergone a state change, to
update the corresponding element of the Q matrix": that is
:func:`arbitrate` with ``rule='one_random'``; ``rule='all'`` applies every
state change instead (the canonical multi-agent variant, for comparison).

Nothing here draws random numbers on its own: ε-greedy takes the caller's
uniforms (counter-based streams keyed by swimmer id and step, so an action
does not depend on how swimmers are split into shards) and arbitration takes
the learner's :class:`numpy.random.Generator`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping

import numba
import numpy as np

from .params import Parameter

UPDATE_RULES: tuple[str, ...] = ("one_random", "all", "none")

TIE_BREAKS = ("lowest", "random")

PARAMETERS: tuple[Parameter, ...] = (
    Parameter("learning_rate", 0.01, "learning rate λ of the Bellman update, eq. (5) (paper's table)",
              low=0.0, high=1.0, low_open=True),
    Parameter("discount", 0.99, "discount γ of future rewards in the Bellman update (paper's table)",
              low=0.0, high=1.0),
    Parameter("epsilon", 0.001, "ε_g of the ε-greedy rule: probability of a uniformly random action "
              "among all A (paper's table)", low=0.0, high=1.0),
    Parameter("update_rule", "one_random", "which of an iteration's state changes update Q: "
              "'one_random' (the paper: one chosen uniformly at random), 'all', or 'none' (Q frozen: "
              "the evaluation of a learnt policy)",
              kind="str", choices=UPDATE_RULES),
    Parameter("q_initial", 0.0, "initial value of every Q(s, a) (with tie_break 'lowest', equal "
              "values make the greedy action 0 = T̂, naive)", unit="length"),
    Parameter("q_initial_spread", 0.0, "half-width s of a random initial Q: every Q(s, a) = q_initial + "
              "s·U(−1, 1), drawn once from the arbitration generator before the first iteration "
              "(0: a flat Q, no draw)", unit="length", low=0.0),
    Parameter("tie_break", "random", "greedy action among equal Q(s, a): 'random' (uniformly among "
              "the maxima, drawn per decision, the textbook rule: from a flat Q the smart swimmers "
              "start with random actions) or 'lowest' index (they start naive, and a naive master's "
              "reward is exactly 0: docs/reproduction.md)", kind="str", choices=TIE_BREAKS),
)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def choose_action(q: np.ndarray, state: int, explore_uniform: float, action_uniform: float,
                  tie_uniform: float, epsilon: float, random_tie: bool) -> int:
    """The ε-greedy action of one decision in ``state``: the rule of :func:`epsilon_greedy`, one row.

    The single implementation of the rule: :func:`epsilon_greedy` and
    :func:`greedy_actions` loop over it, and the sense kernel
    (:func:`.sensing.sense_kernel`) calls it for each master entering a state,
    so the shard and these functions cannot disagree. ``tie_uniform`` is read
    only with ``random_tie``.
    """
    num_actions = q.shape[1]
    if explore_uniform < epsilon:
        return min(int(action_uniform * num_actions), num_actions - 1)
    best = q[state, 0]
    for a in range(1, num_actions):
        best = max(best, q[state, a])
    if not random_tie:
        for a in range(num_actions):
            if q[state, a] == best:
                return a
    count = 0
    for a in range(num_actions):
        count += q[state, a] == best
    pick = min(int(tie_uniform * count), count - 1)   # the pick-th maximum in index order
    for a in range(num_actions):
        if q[state, a] == best:
            if pick == 0:
                return a
            pick -= 1
    return num_actions - 1  # not reached: Q is finite, so some entry equals the maximum


@numba.njit(cache=True, nogil=True)
def _choose_kernel(q, states, explore_uniform, action_uniform, tie_uniform, epsilon, random_tie, out):
    for i in range(states.shape[0]):
        out[i] = choose_action(q, states[i], explore_uniform[i], action_uniform[i],
                               tie_uniform[i] if random_tie else 0.0, epsilon, random_tie)


def _checked_states(q: np.ndarray, states: np.ndarray) -> np.ndarray:
    states = np.ascontiguousarray(states, dtype=np.int64)
    if states.size and (states.min() < 0 or states.max() >= q.shape[0]):
        raise IndexError(f"states must lie in [0, {q.shape[0]}), got {states.min()}..{states.max()}")
    return states


def greedy_actions(q: np.ndarray, states: np.ndarray, tie_uniform: np.ndarray | None = None) -> np.ndarray:
    """argmax_a Q(s, a) for each state; ties to the lowest action index, or at random.

    Ties to the lowest index, as ``numpy.argmax``: a Q matrix with all entries
    equal (the zero initialisation) maps every state to action 0 = T̂, i.e. the
    smart swimmers start out naive. With ``tie_uniform`` (one uniform in
    [0, 1) per state to decide) the action is drawn uniformly among the
    maxima instead: ``floor(u · #maxima)``-th maximum in index order.
    """
    q = np.ascontiguousarray(q, dtype=np.float64)
    states = _checked_states(q, states)
    never = np.ones(states.shape)             # explore_uniform = 1 > ε = 0: always greedy
    tie = never if tie_uniform is None else np.ascontiguousarray(tie_uniform, dtype=np.float64)
    out = np.empty(states.shape, dtype=np.int64)
    _choose_kernel(q, states, never, never, tie, 0.0, tie_uniform is not None, out)
    return out


def epsilon_greedy(q: np.ndarray, states: np.ndarray, explore_uniform: np.ndarray,
                   action_uniform: np.ndarray, epsilon: float,
                   tie_uniform: np.ndarray | None = None) -> np.ndarray:
    """Actions of the ε-greedy rule, P[ô] = ε/A + (1 − ε) δ(ô − ô_max), vectorised.

    Swimmer ``i`` explores when ``explore_uniform[i] < epsilon`` and then takes
    action ``floor(action_uniform[i] * A)`` (uniform over all A actions, the
    greedy one included, hence the ε/A term); otherwise it takes the greedy
    action, with ties to the lowest index, or drawn with ``tie_uniform[i]``
    among the maxima when given (:func:`greedy_actions`). Uniforms lie in
    [0, 1) and come from the caller, so the same swimmer at the same step acts
    the same way however the population is sharded. Each row is
    :func:`choose_action`.
    """
    q = np.ascontiguousarray(q, dtype=np.float64)
    if q.ndim != 2:
        raise ValueError(f"Q must have shape (num_states, num_actions), got {q.shape}")
    if not 0.0 <= epsilon <= 1.0:
        raise ValueError(f"epsilon = {epsilon!r} is outside [0, 1]")
    states = _checked_states(q, states)
    explore_uniform = np.ascontiguousarray(explore_uniform, dtype=np.float64)
    action_uniform = np.ascontiguousarray(action_uniform, dtype=np.float64)
    uniforms = [explore_uniform, action_uniform] + ([] if tie_uniform is None else [np.asarray(tie_uniform)])
    if any(u.shape != states.shape for u in uniforms):
        raise ValueError("states and the uniforms (explore, action[, tie]) must have the same shape, got "
                         f"{states.shape} and {[u.shape for u in uniforms]}")
    tie = explore_uniform if tie_uniform is None else np.ascontiguousarray(tie_uniform, dtype=np.float64)
    out = np.empty(states.shape, dtype=np.int64)
    _choose_kernel(q, states, explore_uniform, action_uniform, tie, float(epsilon), tie_uniform is not None, out)
    return out


def bellman_update(q: np.ndarray, state: int, action: int, reward: float, next_state: int,
                   learning_rate: float, discount: float, terminal: bool = False) -> float:
    """Apply eq. (5) in place, Q(s,a) ← (1−λ) Q(s,a) + λ [R + γ max_a' Q(s',a')]; return the new Q(s,a).

    The bootstrap value max_a' Q(s', a') is read before Q(s, a) is written, so
    ``next_state == state`` behaves like the equation. A terminal state change
    (the master reached its target) has no future: its target is R alone.
    """
    target = float(reward)
    if not terminal:
        target += discount * float(np.max(q[next_state]))
    new = (1.0 - learning_rate) * float(q[state, action]) + learning_rate * target
    q[state, action] = new
    return new


_COLUMNS: dict[str, Any] = {
    "swimmer_id": np.uint64,
    "previous_state": np.int64,
    "action": np.int64,
    "next_state": np.int64,
    "reward": np.float64,
    "terminal": np.bool_,
}


@dataclass
class StateChanges:
    """The state changes of one iteration (one row per master that changed state).

    ``previous_state`` is the state the master left, ``action`` the action it
    held there (the Q entry to update), ``next_state`` the state it entered,
    ``reward`` the adversarial reward R^AD = |X^Sl − X^T| − |X − X^T| accrued
    since its previous state change, ``terminal`` true when the change is the
    arrival at the target (its ``next_state`` is then ignored; shards send -1).
    Columns are converted to their dtypes on creation.
    """

    step: int
    swimmer_id: np.ndarray = field(default_factory=lambda: np.zeros(0, np.uint64))
    previous_state: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    action: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    next_state: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    reward: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float64))
    terminal: np.ndarray = field(default_factory=lambda: np.zeros(0, np.bool_))

    def __post_init__(self) -> None:
        self.step = int(self.step)
        length = None
        for name, dtype in _COLUMNS.items():
            column = np.asarray(getattr(self, name))
            if name == "swimmer_id" and column.size and np.issubdtype(column.dtype, np.signedinteger) \
                    and np.any(column < 0):
                raise ValueError("swimmer ids must be non-negative")
            column = np.ascontiguousarray(column, dtype=dtype).reshape(-1)
            if length is None:
                length = column.size
            elif column.size != length:
                raise ValueError(f"StateChanges column '{name}' has {column.size} rows, expected {length}")
            setattr(self, name, column)

    @classmethod
    def empty(cls, step: int) -> "StateChanges":
        """An iteration without any state change."""
        return cls(step)

    @classmethod
    def concatenate(cls, batches: Iterable["StateChanges"], step: int | None = None) -> "StateChanges":
        """Join the batches of one iteration (e.g. one per shard), sorted by swimmer id.

        Sorting makes the result independent of the order in which shards
        report, which arbitration relies on. All batches must share one step;
        ``step`` is needed only when ``batches`` is empty.
        """
        batches = list(batches)
        steps = {b.step for b in batches}
        if step is not None:
            steps.add(int(step))
        if not steps:
            raise ValueError("concatenate() of no batches needs an explicit step")
        if len(steps) != 1:
            raise ValueError(f"state changes of different steps cannot be joined: {sorted(steps)}")
        joined = {name: np.concatenate([getattr(b, name) for b in batches]) if batches
                  else np.zeros(0, dtype) for name, dtype in _COLUMNS.items()}
        order = np.argsort(joined["swimmer_id"], kind="stable")
        return cls(steps.pop(), **{name: column[order] for name, column in joined.items()})

    def __len__(self) -> int:
        return int(self.swimmer_id.size)

    def take(self, indices: np.ndarray) -> "StateChanges":
        """The rows ``indices`` (in that order), same step."""
        indices = np.asarray(indices, dtype=np.int64)
        return StateChanges(self.step, **{name: getattr(self, name)[indices] for name in _COLUMNS})

    def to_dict(self) -> dict[str, np.ndarray]:
        """Plain arrays (for messages and logs); ``step`` as a 0-d int64 array."""
        out: dict[str, np.ndarray] = {"step": np.asarray(self.step, dtype=np.int64)}
        out.update({name: getattr(self, name).copy() for name in _COLUMNS})
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "StateChanges":
        """Inverse of :meth:`to_dict`."""
        return cls(int(np.asarray(data["step"])), **{name: data[name] for name in _COLUMNS})


def arbitrate(changes: StateChanges, rng: np.random.Generator, rule: str) -> np.ndarray:
    """Indices into ``changes`` of the state changes that update Q this iteration.

    The candidates are ordered by swimmer id first, so the choice does not
    depend on the order in which the changes arrived. ``'one_random'`` (the
    paper) returns one index chosen uniformly among them with a single
    ``rng.integers`` draw, and returns nothing without drawing when there is
    no state change (so idle iterations leave the generator untouched);
    ``'all'`` returns every index in swimmer-id order; ``'none'`` returns
    nothing and draws nothing (a frozen Q). A swimmer can change state at
    most once per iteration; duplicate ids are an error.
    """
    if rule not in UPDATE_RULES:
        raise ValueError(f"unknown update rule {rule!r}: allowed {', '.join(UPDATE_RULES)}")
    count = len(changes)
    if count == 0 or rule == "none":
        return np.zeros(0, dtype=np.int64)
    order = np.argsort(changes.swimmer_id, kind="stable").astype(np.int64, copy=False)
    if count > 1:
        ids = changes.swimmer_id[order]
        if (ids[1:] == ids[:-1]).any():
            raise ValueError(f"step {changes.step}: a swimmer has more than one state change in one iteration")
    if rule == "all":
        return order
    pick = int(rng.integers(count))
    return order[pick:pick + 1]
