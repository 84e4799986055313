"""``TurbulentNavigationParallelEnv``: the master swimmers of one live DNS as PettingZoo agents.

Agents ``swimmer_<id>``, all acting at once, each with the spaces, reward and
options of :class:`~.vector.TurbulentNavigationVectorEnv`. PettingZoo episodes
do not autoreset: an agent whose episode ends (arrival or time limit) leaves
``agents`` for the rest of the episode (its swimmer is re-released by the DNS
and swims along T̂ unobserved), and the episode ends when no agent is left;
``reset()`` then re-releases them all in the live DNS, ``reset(seed=s)``
starts a fresh engine.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np
from pettingzoo import ParallelEnv

from .vector import TurbulentNavigationVectorEnv


class TurbulentNavigationParallelEnv(ParallelEnv):
    """Master swimmers as parallel agents."""

    metadata = {"name": "turbulent_navigation_v0", "render_modes": []}

    def __init__(self, config: Mapping[str, Any] | None = None, **options: Any) -> None:
        self.vector = TurbulentNavigationVectorEnv(config, **options)
        self.possible_agents = [f"swimmer_{i}" for i in range(self.vector.num_envs)]
        self._index = {agent: i for i, agent in enumerate(self.possible_agents)}
        self.agents: list[str] = []

    def observation_space(self, agent: str):
        return self.vector.single_observation_space

    def action_space(self, agent: str):
        return self.vector.single_action_space

    def reset(self, seed: int | None = None, options: dict | None = None
              ) -> tuple[dict[str, np.ndarray], dict[str, dict]]:
        obs, info = self.vector.reset(seed=seed, options=options)
        self.agents = list(self.possible_agents)
        return ({a: obs[i] for a, i in self._index.items()},
                {a: {"episode_time": float(info["episode_time"][i])} for a, i in self._index.items()})

    def step(self, actions: Mapping[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        batch = self.vector.naive_actions()
        for agent, action in actions.items():
            if agent in self.agents:
                batch[self._index[agent]] = action
        obs, reward, terminated, truncated, info = self.vector.step(batch)
        live = [(a, self._index[a]) for a in self.agents]
        out = ({a: obs[i] for a, i in live}, {a: float(reward[i]) for a, i in live},
               {a: bool(terminated[i]) for a, i in live}, {a: bool(truncated[i]) for a, i in live},
               {a: {"episode_time": float(info["episode_time"][i])} for a, i in live})
        self.agents = [a for a, i in live if not (terminated[i] or truncated[i])]
        return out

    def close(self) -> None:
        self.vector.close()
