"""``TurbulentNavigationVectorEnv``: one sub-environment per master swimmer of one live DNS.

Step order (``docs/envs.md``). ``reset`` returns the masters' observation at
``X_0``; ``step(actions)`` applies ``actions`` to the observation the previous
call returned — one engine iteration: the engine senses at ``X_n`` (what the
agent was shown, checked bitwise), steers with ``actions``, advances the
swimmers and the flow by ``dt_n`` — and returns the observation at
``X_{n+1}`` with the reward of that move.

Episodes: a swimmer's episode runs from its release to its arrival
(``terminated``: minimum-image distance below the target radius) or to
``episode_time`` τ_Ω (``truncated``). Autoreset is NEXT_STEP: the step after
an episode ended ignores that swimmer's action, re-releases it (the engine
does so on arrival; the adapter on truncation), the swimmer sits still for
that iteration, and the step returns the new episode's first observation with
reward 0 and neither flag set.

Seeding: ``reset(seed=s)`` builds a fresh engine whose run seed is ``s`` (flow
forcing, releases, everything), so the same seed and the same actions give
bitwise the same trajectories; ``reset()`` without a seed keeps the live DNS
going and re-releases every swimmer (one iteration in which they sit still);
the first ``reset()`` ever uses the run file's ``run.seed``.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv

from ..core.engine import StepRecord
from ..core.params import ParameterError
from .live import LiveSwimmers, Sensed
from .observation import ObservationLayout, action_space, control_of
from .options import engine_config, resolve_options, with_seed


class TurbulentNavigationVectorEnv(VectorEnv):
    """Master swimmers of one shared live DNS as a vector of sub-environments.

    ``config``: the engine's run file (a mapping of sections, as
    :class:`~turbswim_ros.core.engine.Engine` takes it; ``swimmers.controller``
    is the environment). ``options``: :data:`~.options.ENV_PARAMETERS`.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, config: Mapping[str, Any] | None = None, **options: Any) -> None:
        self.config = engine_config(config or {})
        self.options = resolve_options(options)
        self.live: LiveSwimmers | None = None
        self._build(self.config)
        live = self.live
        self.num_envs = live.count
        state_space = live.engine.state_space
        self.layout = ObservationLayout(live.dim, state_space.num_states, self.options.velocity_gradient)
        self.single_observation_space = self.layout.space()
        self.single_action_space = action_space(self.options.action_type, live.dim,
                                                state_space.num_actions)
        self.observation_space = spaces.Box(
            np.tile(self.single_observation_space.low, (self.num_envs, 1)),
            np.tile(self.single_observation_space.high, (self.num_envs, 1)), dtype=np.float32)
        if self.options.action_type == "discrete":
            self.action_space = spaces.MultiDiscrete(np.full(self.num_envs, state_space.num_actions))
        else:
            self.action_space = spaces.Box(-1.0, 1.0, (self.num_envs, live.dim), dtype=np.float32)
        if self.options.reward_unit == "swim_step" and live.swim_speed == 0.0:
            raise ParameterError("parameter 'env.reward_unit' = 'swim_step' is invalid with "
                                 "'swimmers.swim_speed_ratio' = 0: allowed 'length' there")
        self._ended = np.zeros(self.num_envs, dtype=bool)

    # -- the engine ------------------------------------------------------
    def _build(self, config: Mapping[str, Any]) -> None:
        self.live = LiveSwimmers(config, gradient=self.options.velocity_gradient)

    @property
    def engine(self):
        """The :class:`~turbswim_ros.core.engine.Engine` behind the environment (flow, shards with
        the naive population beside the masters, arrivals of both populations)."""
        return self.live.engine

    def naive_actions(self) -> np.ndarray:
        """A batch of actions that steer every swimmer along T̂ (action 0, or the zero direction)."""
        return np.zeros(self.action_space.shape, dtype=self.action_space.dtype)

    # -- gymnasium API ---------------------------------------------------
    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """All sub-environments: a fresh engine with run seed ``seed``, or without a seed the live
        DNS goes on and every swimmer is re-released (module docstring)."""
        if seed is not None:
            self._np_random, self._np_random_seed = seeding.np_random(seed)
            self._build(with_seed(self.config, seed))
        elif self.live.engine.step_index > 0 or self._ended.any():
            self.live.step(np.zeros(self.num_envs, np.int64), None, np.ones(self.num_envs, bool))
        self._ended = np.zeros(self.num_envs, dtype=bool)
        return self._observation(), self._info()

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                                 dict[str, Any]]:
        """One iteration of the DNS with ``actions`` applied to the last observation returned."""
        live, before = self.live, self.live.sensed
        answer, directions = control_of(actions, self.options.action_type, self.num_envs, live.dim,
                                        live.engine.state_space.num_actions, before.target_direction)
        truncated_before = self._ended & ~live.arrived      # the adapter re-releases these
        record = live.step(answer, directions, truncated_before)
        reward = self._reward(before, record)
        reward[self._ended] = 0.0                            # a reset step (NEXT_STEP autoreset)
        terminated = live.arrived & ~self._ended
        elapsed = live.sensed.time - live.sensed.release_time
        truncated = (~terminated & ~self._ended
                     & ((elapsed >= self.options.episode_time * live.engine.tau_omega) | record.final))
        self._ended = terminated | truncated
        return self._observation(), reward, terminated, truncated, self._info()

    # -- helpers -----------------------------------------------------------
    def _observation(self) -> np.ndarray:
        engine = self.live.engine
        return self.layout.build(self.live.sensed, u_rms=engine.u_rms, omega_rms=engine.omega_rms,
                                 length=self.live.length)

    def _info(self) -> dict[str, Any]:
        sensed, tau = self.live.sensed, self.live.engine.tau_omega
        ones = np.ones(self.num_envs, dtype=bool)
        return {"episode_time": (sensed.time - sensed.release_time) / tau, "_episode_time": ones,
                "swimmer_id": np.arange(self.num_envs), "_swimmer_id": ones.copy()}

    def _reward(self, before: Sensed, record: StepRecord) -> np.ndarray:
        """The reward of the move from ``before`` to now, in the unit of ``reward_unit``."""
        live, after = self.live, self.live.sensed
        unit = (live.swim_speed * record.dt if self.options.reward_unit == "swim_step"
                else live.length)
        if self.options.reward == "progress":
            return ((before.distance - after.distance) / unit).astype(np.float64)
        # The engine's adversarial reward of the state change it will report at X_{n+1}.
        arrived, held = live.arrived, after.held_state
        changed = ~arrived & (held >= 0) & (after.state != held)
        terminal = arrived & (held >= 0) & live.terminal_update
        return np.where(changed | terminal, (after.slave_distance - after.distance) / unit, 0.0)
