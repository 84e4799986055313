"""``TurbulentNavigationEnv``: one swimmer in the live DNS as a plain ``gymnasium.Env``.

A view on swimmer 0 of :class:`~.vector.TurbulentNavigationVectorEnv` (one
master unless the run file says ``swimmers.num_swimmers``; the others then
swim along T̂). After ``terminated`` or ``truncated`` call ``reset()``: without
a seed the DNS goes on and the swimmer is re-released (one iteration in which
it sits still); with a seed a fresh engine starts from that run seed.
"""

from __future__ import annotations

from typing import Any, Mapping

import gymnasium
import numpy as np

from .options import engine_config
from .vector import TurbulentNavigationVectorEnv


class TurbulentNavigationEnv(gymnasium.Env):
    """Swimmer 0 of a live DNS; spaces, reward and options as the vector environment's."""

    metadata = {"render_modes": []}

    def __init__(self, config: Mapping[str, Any] | None = None, **options: Any) -> None:
        self.vector = TurbulentNavigationVectorEnv(engine_config(config or {}, num_swimmers=1),
                                                   **options)
        self.observation_space = self.vector.single_observation_space
        self.action_space = self.vector.single_action_space

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        obs, info = self.vector.reset(seed=seed, options=options)
        return obs[0], _row(info, 0)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        actions = self.vector.naive_actions()
        actions[0] = action
        obs, reward, terminated, truncated, info = self.vector.step(actions)
        return obs[0], float(reward[0]), bool(terminated[0]), bool(truncated[0]), _row(info, 0)

    def close(self) -> None:
        self.vector.close()


def _row(info: dict[str, Any], i: int) -> dict[str, Any]:
    """One sub-environment's entries of a vector ``info`` (the ``_key`` masks dropped)."""
    return {k: v[i].item() if isinstance(v[i], np.generic) else v[i]
            for k, v in info.items() if not k.startswith("_")}
