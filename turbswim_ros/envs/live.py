"""The adapter between an agent and the engine: one engine iteration per environment step.

One :meth:`~turbswim_ros.core.engine.Engine.step` senses (the controller
callback gets the masters' observation at ``X_n``) and then advances to
``X_{n+1}``. An agent must see ``X_n`` *before* it chooses the action applied
at ``X_n``, so :class:`LiveSwimmers` runs one sense ahead of the engine:

1. after each iteration (and at the start) :meth:`LiveSwimmers.sense` reads
   the masters' arrays and samples the flow at their positions at the current
   time, computing what the engine's next sense pass will see, with the same
   kernels (minimum-image separation, T̂ = d·(1/|d|), :meth:`StateSpace.classify`,
   interpolation), so bitwise the same numbers;
2. :meth:`LiveSwimmers.step` stores the agent's answer and runs one engine
   iteration; its callback (:meth:`LiveSwimmers._control`) checks that the
   engine sensed what was predicted (positions, arrivals, states) and returns
   the stored answer for the observation the agent was shown.

Truncated episodes: the engine re-releases a master only when it arrives; a
master whose episode was truncated is re-released by the adapter inside the
callback of the next iteration, exactly as the engine's sense pass re-releases
an arrived one (same counter-based release stream, keyed by the step; it sits
still during that iteration: :meth:`~turbswim_ros.core.shard.SwimmerShard.release_masters`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from ..core.engine import Engine, StepRecord
from ..core.geometry import torus_distance, torus_separation
from ..core.shard import Observation


@dataclass
class Sensed:
    """The masters at the current time, ``(count, …)`` float64 in global id order, as the engine's
    next sense pass sees them."""

    time: float
    position: np.ndarray
    direction: np.ndarray
    target_direction: np.ndarray
    distance: np.ndarray            # minimum-image |X^T − X|
    velocity: np.ndarray
    vorticity: np.ndarray
    velocity_gradient: np.ndarray | None
    state: np.ndarray               # the paper's discrete state at X
    held_state: np.ndarray          # the state each master is in (−1 after a release)
    slave_distance: np.ndarray      # |X^T − X^Sl| of its slave (the adversarial reward)
    release_time: np.ndarray


class LiveSwimmers:
    """An :class:`Engine` whose masters are steered one iteration at a time by an agent."""

    def __init__(self, config: Mapping[str, Any], *, gradient: bool) -> None:
        self.engine = Engine(config, controller=self._control)
        self.gradient = gradient
        shards = self.engine.shards
        self.count = sum(s.num_local for s in shards)
        self.dim = self.engine.flow.dim
        self.length = self.engine.flow.length
        self.target_radius = shards[0].target_radius
        self.swim_speed = shards[0].swim_speed
        self.terminal_update = bool(shards[0].params.terminal_update)
        self._shard_of_first_id = {int(s.master.ids[0]): s for s in shards if s.num_local}
        self._actions = np.zeros(self.count, dtype=np.int64)
        self._directions: np.ndarray | None = None
        self._release = np.zeros(self.count, dtype=bool)
        self.sensed = self.sense()

    def _gather(self, read: Any) -> np.ndarray:
        return np.concatenate([read(s) for s in self.engine.shards])

    def sense(self) -> Sensed:
        """What the masters sense now (:class:`Sensed`); the engine's next sense pass sees the same."""
        flow, length = self.engine.flow, self.length
        position = self._gather(lambda s: s.master.position)
        target = self._gather(lambda s: s.master.target)
        direction = self._gather(lambda s: s.master.direction)
        samples = flow.sample(position)
        velocity, vorticity = samples[:, :self.dim], samples[:, self.dim:]
        separation = torus_separation(position, target, length)
        distance = torus_distance(position, target, length)
        target_direction = separation * (1.0 / (distance + 1.0 * (distance == 0.0)))[:, None]
        state = self.engine.state_space.classify(vorticity, direction, target_direction,
                                                 self.engine.omega_rms)
        gradient = flow.sample_velocity_gradient(position) if self.gradient else None
        slave_distance = torus_distance(self._gather(lambda s: s.slave.position),
                                        self._gather(lambda s: s.slave.target), length)
        return Sensed(flow.time, position, direction, target_direction, distance, velocity, vorticity,
                      gradient, state, self._gather(lambda s: s.state), slave_distance,
                      self._gather(lambda s: s.master.release_time))

    @property
    def arrived(self) -> np.ndarray:
        """Masters at their target now (the engine's arrival test at its next sense pass)."""
        return self.sensed.distance < self.target_radius

    def step(self, actions: np.ndarray, directions: np.ndarray | None,
             release: np.ndarray) -> StepRecord:
        """One engine iteration with the agent's answer for :attr:`sensed`: ``actions`` (count,) of
        the state space or −1 where ``directions`` (count, dim) is ô; ``release`` (count,) bool:
        masters re-released in this iteration (they sit still). Then :attr:`sensed` moves on."""
        self._actions, self._directions, self._release = actions, directions, release
        try:
            record = self.engine.step()
        finally:
            self._release = np.zeros(self.count, dtype=bool)
        self.sensed = self.sense()
        return record

    def _control(self, observation: Observation) -> tuple[np.ndarray, np.ndarray | None]:
        """The engine's callback for one shard: check the prediction, re-release, answer."""
        rows = observation.swimmer_id.astype(np.int64)
        sensed = self.sensed
        arrived = observation.state < 0
        if not (np.array_equal(observation.position, sensed.position[rows])
                and np.array_equal(arrived, self.arrived[rows])
                and np.array_equal(observation.state[~arrived], sensed.state[rows][~arrived])):
            raise RuntimeError(f"iteration {observation.step}: the engine sensed other positions, "
                               "arrivals or states than the environment showed the agent "
                               "(turbswim_ros.envs.live: the sense-ahead no longer matches the engine)")
        local = np.flatnonzero(self._release[rows])
        if local.size:
            start = self.engine.flow_side.current
            self._shard_of_first_id[int(rows[0])].release_masters(local, start.step, start.time + start.dt)
        directions = None if self._directions is None else self._directions[rows]
        return self._actions[rows], directions


