"""Benchmark: swimmer-steps per second through the vector environment against the engine's own.

The problem: a 2D DNS (256² by default, the paper's grid) with 1,000 smart
(master–slave pairs) and 1,000 naive swimmers. In the same run this script
times the in-process :class:`~turbswim_ros.core.engine.Engine` with
``controller: naive`` (before and after the environments, so load from other
processes shows) and :class:`~turbswim_ros.envs.TurbulentNavigationVectorEnv`
of the same run file stepped with the naive policy (action 0 = T̂), with and
without the velocity-gradient block of the observation. A swimmer-step is one
master advanced by one iteration (the naive swimmers and slaves run in both).

Ends with ``ratio: <env / engine>`` (the env with its default observation,
gradient included, against the better of the two engine timings).

    tools/env.sh python bench/envs.py [--n 256] [--swimmers 1000] [--steps 200] [--warmup 20]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from turbswim_ros.core.engine import Engine  # noqa: E402
from turbswim_ros.envs import TurbulentNavigationVectorEnv  # noqa: E402
from turbswim_ros.envs.options import engine_config  # noqa: E402


def config(n: int, swimmers: int) -> dict:
    return {"run": {"seed": 11, "duration": 1.0e6, "diagnostics_interval": 200},
            "flow": {"n": n}, "swimmers": {"num_swimmers": swimmers}}


def rate(step, swimmers: int, steps: int, warmup: int) -> float:
    """Swimmer-steps per second of ``step()`` after ``warmup`` untimed calls."""
    for _ in range(warmup):
        step()
    start = time.perf_counter()
    for _ in range(steps):
        step()
    return swimmers * steps / (time.perf_counter() - start)


def time_engine(n: int, swimmers: int, steps: int, warmup: int) -> float:
    cfg = engine_config(config(n, swimmers))
    cfg["swimmers"]["controller"] = "naive"
    return rate(Engine(cfg).step, swimmers, steps, warmup)


def time_env(n: int, swimmers: int, steps: int, warmup: int, gradient: bool) -> float:
    env = TurbulentNavigationVectorEnv(config(n, swimmers), velocity_gradient=gradient,
                                       episode_time=float("inf"))
    env.reset(seed=11)
    actions = env.naive_actions()
    return rate(lambda: env.step(actions), swimmers, steps, warmup)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=256)
    parser.add_argument("--swimmers", type=int, default=1000)
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--warmup", type=int, default=20)
    a = parser.parse_args()
    print(f"2D {a.n}², {a.swimmers} smart + {a.swimmers} naive swimmers, {a.steps} timed steps")
    engine_before = time_engine(a.n, a.swimmers, a.steps, a.warmup)
    print(f"engine (controller: naive):          {engine_before:12.0f} swimmer-steps/s")
    env = time_env(a.n, a.swimmers, a.steps, a.warmup, gradient=True)
    print(f"vector env (naive policy, ∇u):       {env:12.0f} swimmer-steps/s")
    env_plain = time_env(a.n, a.swimmers, a.steps, a.warmup, gradient=False)
    print(f"vector env (naive policy, no ∇u):    {env_plain:12.0f} swimmer-steps/s "
          f"(ratio {env_plain / engine_before:.2f})")
    engine_after = time_engine(a.n, a.swimmers, a.steps, a.warmup)
    print(f"engine again:                        {engine_after:12.0f} swimmer-steps/s")
    print(f"ratio: {env / max(engine_before, engine_after):.3f}")


if __name__ == "__main__":
    main()
