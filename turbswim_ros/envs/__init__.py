"""Gymnasium and PettingZoo environments over the live DNS (``docs/envs.md``).

Every sub-environment is one master swimmer in ONE shared, live direct numerical
simulation run by the in-process :class:`~turbswim_ros.core.engine.Engine`:

- :class:`TurbulentNavigationVectorEnv` — a ``gymnasium.vector.VectorEnv``, one
  sub-environment per master swimmer (``num_envs = swimmers.num_swimmers``);
- :class:`TurbulentNavigationEnv` — a single-swimmer ``gymnasium.Env`` (a view on swimmer 0);
- :class:`TurbulentNavigationParallelEnv` — a PettingZoo ``ParallelEnv``, agents = swimmers.

ROS-free: only gymnasium, pettingzoo, numpy, scipy and the package's core.
"""

from .options import ENV_PARAMETERS
from .parallel import TurbulentNavigationParallelEnv
from .single import TurbulentNavigationEnv
from .vector import TurbulentNavigationVectorEnv

__all__ = ["ENV_PARAMETERS", "TurbulentNavigationEnv", "TurbulentNavigationParallelEnv",
           "TurbulentNavigationVectorEnv"]
