"""The learner: owner of the Q matrix shared by all masters, its arbitration and its history.

In the paper's multi-swimmer scheme (section "Adversarial Q-learning for smart
microswimmers" and the flowchart appendix) every master reads one common Q and,
at each iteration, one state change chosen at random among that iteration's
state changes updates it by the Bellman equation (5); updating is continuous,
not episodic. :class:`Learner` does exactly that, one :meth:`Learner.process`
call per iteration, with its own seeded generator used for nothing but
arbitration, and it keeps what the statistics need afterwards: every applied
update and a Q snapshot every ``snapshot_interval`` iterations (the control map
over time, the paper's Fig. "Learning statistics" (b)).

A checkpoint holds Q, the iteration count, the generator's bit state and the
parameters (plus the history), so a restarted learner continues bitwise as if
it had never stopped.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .columns import ColumnStore
from .params import Parameter, resolve
from .qlearning import PARAMETERS as QLEARNING_PARAMETERS
from .qlearning import StateChanges, arbitrate, bellman_update

PARAMETERS: tuple[Parameter, ...] = QLEARNING_PARAMETERS + (
    Parameter("snapshot_interval", 100, "keep a copy of Q every this many iterations "
              "(the control map over time)", unit="iterations", kind="int", low=1),
)

_UPDATE_COLUMNS: dict[str, Any] = {
    "step": np.int64,
    "swimmer_id": np.uint64,
    "state": np.int64,
    "action": np.int64,
    "reward": np.float64,
    "next_state": np.int64,
    "terminal": np.bool_,
    "q_old": np.float64,
    "q_new": np.float64,
}


@dataclass
class AppliedUpdates:
    """The Bellman updates one iteration applied, in the order applied (one row each)."""

    step: np.ndarray
    swimmer_id: np.ndarray
    state: np.ndarray
    action: np.ndarray
    reward: np.ndarray
    next_state: np.ndarray
    terminal: np.ndarray
    q_old: np.ndarray
    q_new: np.ndarray

    def __len__(self) -> int:
        return int(self.step.size)

    def to_dict(self) -> dict[str, np.ndarray]:
        return {name: getattr(self, name) for name in _UPDATE_COLUMNS}


def _no_updates() -> AppliedUpdates:
    columns = {name: np.zeros(0, dtype) for name, dtype in _UPDATE_COLUMNS.items()}
    for column in columns.values():
        column.flags.writeable = False
    return AppliedUpdates(**columns)


_NO_UPDATES = _no_updates()


def _sequential_old_values(state: np.ndarray, action: np.ndarray, q_old: np.ndarray,
                           q_new: np.ndarray) -> np.ndarray:
    """Q(s, a) just before each of several sequential updates (the previous row's q_new on a revisit)."""
    q_old = q_old.copy()
    last: dict[tuple[int, int], int] = {}
    for row, key in enumerate(zip(state.tolist(), action.tolist())):
        if key in last:
            q_old[row] = q_new[last[key]]
        last[key] = row
    return q_old


class UpdateHistory:
    """Every applied update (columns of :data:`AppliedUpdates`) and the periodic Q snapshots."""

    def __init__(self) -> None:
        self._updates = ColumnStore(_UPDATE_COLUMNS)
        self._snapshot_version: list[int] = []
        self._snapshot_step: list[int] = []
        self._snapshot_q: list[np.ndarray] = []

    def __len__(self) -> int:
        return len(self._updates)

    def append(self, applied: AppliedUpdates) -> None:
        self._updates.append(applied.to_dict())

    def snapshot(self, version: int, step: int, q: np.ndarray) -> None:
        self._snapshot_version.append(int(version))
        self._snapshot_step.append(int(step))
        self._snapshot_q.append(np.array(q, dtype=np.float64, copy=True))

    def updates(self) -> dict[str, np.ndarray]:
        """All applied updates as arrays, in the order applied."""
        return self._updates.arrays()

    def snapshots(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(versions, steps, Q stack (n, S, A)) of the snapshots taken so far."""
        if self._snapshot_q:
            stack = np.stack(self._snapshot_q)
        else:
            stack = np.zeros((0, 0, 0))
        return (np.asarray(self._snapshot_version, np.int64), np.asarray(self._snapshot_step, np.int64),
                stack)

    def to_arrays(self, prefix: str = "history_") -> dict[str, np.ndarray]:
        out = {prefix + name: column for name, column in self.updates().items()}
        versions, steps, stack = self.snapshots()
        out[prefix + "snapshot_version"] = versions
        out[prefix + "snapshot_step"] = steps
        out[prefix + "snapshot_q"] = stack
        return out

    @classmethod
    def from_arrays(cls, data: Mapping[str, np.ndarray], prefix: str = "history_") -> "UpdateHistory":
        history = cls()
        history._updates.append({name: np.asarray(data[prefix + name]) for name in _UPDATE_COLUMNS})
        for version, step, q in zip(data[prefix + "snapshot_version"], data[prefix + "snapshot_step"],
                                    data[prefix + "snapshot_q"]):
            history.snapshot(int(version), int(step), q)
        return history


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return {"__ndarray__": value.tolist(), "dtype": str(value.dtype)}
    if isinstance(value, dict):
        return {key: _jsonable(item) for key, item in value.items()}
    if isinstance(value, np.integer):
        return int(value)
    return value


def _from_jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        if "__ndarray__" in value:
            return np.asarray(value["__ndarray__"], dtype=value["dtype"])
        return {key: _from_jsonable(item) for key, item in value.items()}
    return value


class Learner:
    """The shared Q matrix of all masters, updated once per iteration from its state changes.

    ``params`` holds the learning parameters (:data:`PARAMETERS`: λ, γ, ε_g,
    update rule, initial Q, snapshot interval; paper's defaults). The
    arbitration generator is ``rng`` if given, else ``default_rng(seed)``.
    ``version`` counts processed iterations; Q is snapshotted at version 0 and
    every ``snapshot_interval`` iterations.
    """

    def __init__(self, num_states: int, num_actions: int, params: Mapping[str, Any] | None = None,
                 rng: np.random.Generator | None = None, seed: int | None = None) -> None:
        if int(num_states) < 1 or int(num_actions) < 1:
            raise ValueError(f"need at least one state and one action, got {num_states}, {num_actions}")
        if rng is not None and seed is not None:
            raise ValueError("give either rng or seed, not both")
        self.params = resolve(PARAMETERS, params, section="learning")
        self._rule = self.params.update_rule
        self._learning_rate, self._discount = self.params.learning_rate, self.params.discount
        self._snapshot_interval = self.params.snapshot_interval
        self.num_states = int(num_states)
        self.num_actions = int(num_actions)
        self.rng = rng if rng is not None else np.random.default_rng(seed)
        self.q = np.full((self.num_states, self.num_actions), self.params.q_initial, dtype=np.float64)
        if self.params.q_initial_spread > 0:      # a random start (the paper does not state Q's)
            self.q += self.params.q_initial_spread * self.rng.uniform(-1.0, 1.0, size=self.q.shape)
        self.version = 0
        self.history = UpdateHistory()
        #: the learning parameters a restored learner's checkpoint was written with (else None)
        self.checkpoint_params: dict[str, Any] | None = None
        self.history.snapshot(0, -1, self.q)

    def process(self, changes: StateChanges) -> AppliedUpdates:
        """Arbitrate one iteration's state changes and apply their Bellman updates in order.

        An iteration without state changes consumes no random draw and changes
        nothing but the iteration count. The rows chosen are checked (states
        and action in range, finite reward) before Q is touched.
        """
        chosen = arbitrate(changes, self.rng, self._rule)
        if chosen.size == 0:
            applied = _NO_UPDATES
        else:
            state, action = changes.previous_state[chosen], changes.action[chosen]
            reward, next_state = changes.reward[chosen], changes.next_state[chosen]
            terminal = changes.terminal[chosen]
            self._check(changes.step, state, action, reward, next_state, terminal)
            q_old = self.q[state, action]
            q_new = np.empty(chosen.size)
            rows = zip(state.tolist(), action.tolist(), reward.tolist(), next_state.tolist(), terminal.tolist())
            for row, (s, a, r, s_next, end) in enumerate(rows):
                q_new[row] = bellman_update(self.q, s, a, r, s_next, self._learning_rate, self._discount, end)
            if chosen.size > 1:     # with 'all', a later row may revisit an entry an earlier row changed
                q_old = _sequential_old_values(state, action, q_old, q_new)
            applied = AppliedUpdates(
                step=np.full(chosen.size, changes.step, np.int64), swimmer_id=changes.swimmer_id[chosen],
                state=state, action=action, reward=reward, next_state=next_state, terminal=terminal,
                q_old=q_old, q_new=q_new)
            self.history.append(applied)
        self.version += 1
        if self.version % self._snapshot_interval == 0:
            self.history.snapshot(self.version, changes.step, self.q)
        return applied

    def _check(self, step: int, state: np.ndarray, action: np.ndarray, reward: np.ndarray,
               next_state: np.ndarray, terminal: np.ndarray) -> None:
        # a terminal change (arrival) has no next state: its next_state is ignored (shards send -1)
        next_state = next_state[~terminal]
        for name, column, high in (("previous_state", state, self.num_states),
                                   ("next_state", next_state, self.num_states),
                                   ("action", action, self.num_actions)):
            if column.size and (column.min() < 0 or column.max() >= high):
                raise ValueError(f"step {step}: {name} outside [0, {high})")
        if not np.isfinite(reward).all():
            raise ValueError(f"step {step}: non-finite reward")

    def control_map(self) -> np.ndarray:
        """Greedy action per state (ties to the lowest index, so action 0 = T̂ for equal Q)."""
        return np.argmax(self.q, axis=1).astype(np.int64)

    def resume_from(self, q: np.ndarray, version: int) -> None:
        """Take over a Q matrix and iteration count (e.g. the last published Q of a previous run)."""
        q = np.asarray(q, dtype=np.float64)
        if q.shape != self.q.shape:
            raise ValueError(f"Q of shape {q.shape} does not fit a learner of shape {self.q.shape}")
        self.q = q.copy()
        self.version = int(version)

    def checkpoint(self, path: str | Path) -> None:
        """Write Q, version, the arbitration generator's bit state, parameters and history to npz."""
        state = {"bit_generator": type(self.rng.bit_generator).__name__,
                 "state": _jsonable(self.rng.bit_generator.state)}
        np.savez(path, q=self.q, version=np.int64(self.version),
                 rng_state=np.asarray(json.dumps(state)),
                 params=np.asarray(json.dumps(self.params.as_dict())),
                 **self.history.to_arrays())

    @classmethod
    def restore(cls, path: str | Path, params: Mapping[str, Any] | None = None) -> "Learner":
        """A learner that continues exactly where the checkpointed one stopped.

        ``params``: the learning parameters of the run that continues (e.g. a
        frozen policy, ``update_rule: none``); ``None``: the checkpoint's own.
        """
        with np.load(path, allow_pickle=False) as data:
            state = json.loads(str(data["rng_state"]))
            bit_generator = getattr(np.random, state["bit_generator"])()
            bit_generator.state = _from_jsonable(state["state"])
            q = data["q"]
            saved = json.loads(str(data["params"]))
            learner = cls(q.shape[0], q.shape[1], saved if params is None else params,
                          rng=np.random.Generator(bit_generator))
            learner.checkpoint_params = resolve(PARAMETERS, saved, section="learning").as_dict()
            learner.resume_from(q, int(data["version"]))
            if "history_step" in data:
                learner.history = UpdateHistory.from_arrays(data)
        return learner
