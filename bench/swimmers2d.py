"""Benchmark: the swimmers' work per iteration against one DNS step, measured in the same run.

Per iteration of the engine (``docs/architecture.md``) the swimmers cost
``Flow.sample`` of every position (masters, slaves apart from their master, naive),
``SwimmerShard.sense`` and ``SwimmerShard.advance``; the flow costs one
``Flow.step``. All four are timed inside the same loop, iteration by
iteration, so load from other processes affects them alike; each figure is
the median over ``--repeats`` blocks of the per-block mean over ``--steps``
iterations. The learner's update runs between sense and advance, as in the
engine, but is not timed (it is not swimmer work). Ends with
``ratio: <swimmer work / flow step>`` (target ≤ 0.25 in 2D at 256² with
10,000 smart and 10,000 naive swimmers).

    python bench/swimmers2d.py [--dim 2] [--n 256] [--swimmers 10000] [--repeats 7] [--steps 30]
        [--q zero|learnt|PATH] [--threads 1]

A slave whose inputs are its master's bit for bit is its twin and is neither
sampled nor integrated (``turbswim_ros/core/twins.py``): how many there are
depends on the policy, so ``--q learnt`` follows a trained point's Q
(``bench/learnt_q.py``; the default Q = 0 is a run's first steps).

``--dim 3`` (default ``--n 128``) gives the 3D figures for information.
The flow starts from the flow section's initial condition (no spin-up): the
cost of a step does not depend on the flow's statistics, only the rates of
state changes and arrivals do, and those are a small part of ``sense``.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from learnt_q import add_argument as add_q_argument, start_q  # noqa: E402
from turbswim_ros.core.engine import Engine  # noqa: E402

PARTS = ("sampling", "sense", "advance", "flow_step")


def iteration(engine: Engine, clock: dict[str, float]) -> None:
    """One engine iteration (as :meth:`Engine.step`), adding each part's seconds to ``clock``."""
    flow, shard, step = engine.flow, engine.shards[0], engine.step_index
    dt, time_now = flow.cfl_dt(), flow.time
    q_before = engine.learner.q.copy()
    t0 = time.perf_counter()
    samples = engine.flow_side.sample(shard.sample_positions())
    t1 = time.perf_counter()
    result = shard.sense(samples, step, time_now, dt, q_before)
    t2 = time.perf_counter()
    engine.learner.process(result.state_changes)
    t3 = time.perf_counter()
    shard.advance(dt)
    t4 = time.perf_counter()
    flow.step(dt)
    t5 = time.perf_counter()
    engine.step_index += 1
    for part, seconds in zip(PARTS, (t1 - t0, t2 - t1, t4 - t3, t5 - t4)):
        clock[part] += seconds


def main(argv: list[str] | None = None) -> float:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dim", type=int, default=2, choices=(2, 3))
    parser.add_argument("--n", type=int, default=None, help="grid points per side (256 in 2D, 128 in 3D)")
    parser.add_argument("--swimmers", type=int, default=10_000, help="smart swimmers (= naive swimmers)")
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--steps", type=int, default=None, help="iterations per block (30 in 2D, 3 in 3D)")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--threads", type=int, default=1,
                        help="numba threads of the swimmers' kernels (run.swimmer_threads; the same numbers)")
    add_q_argument(parser)
    args = parser.parse_args(argv)
    n = args.n or (256 if args.dim == 2 else 128)
    steps = args.steps or (30 if args.dim == 2 else 3)

    engine = Engine({"num_shards": 1, "run": {"seed": args.seed, "swimmer_threads": args.threads},
                     "flow": {"dimension": args.dim, "n": n},
                     "swimmers": {"num_swimmers": args.swimmers}})
    q = start_q(args.q, engine.learner.q.shape)
    if q is not None:
        engine.learner.q[...] = q
    for _ in range(3):  # warm-up: numba kernels, FFTW plans, caches
        iteration(engine, dict.fromkeys(PARTS, 0.0))
    blocks: dict[str, list[float]] = {part: [] for part in PARTS}
    for _ in range(args.repeats):
        clock = dict.fromkeys(PARTS, 0.0)
        for _ in range(steps):
            iteration(engine, clock)
        for part in PARTS:
            blocks[part].append(clock[part] / steps)
    ms = {part: 1e3 * statistics.median(values) for part, values in blocks.items()}
    swimmer_blocks = [sum(blocks[p][k] for p in PARTS[:3]) for k in range(args.repeats)]
    ratios = [s / f for s, f in zip(swimmer_blocks, blocks["flow_step"])]
    swimmer_ms = 1e3 * statistics.median(swimmer_blocks)

    print(f"{args.dim}D, {n}^{args.dim}: {args.swimmers} smart (+ {args.swimmers} slaves) and "
          f"{args.swimmers} naive swimmers, "
          f"median of {args.repeats} blocks x {steps} iterations, {args.threads} swimmer thread(s), "
          f"{np.__name__} {np.__version__}")
    for part in PARTS[:3]:
        print(f"  {part:<9} {ms[part]:8.3f} ms")
    print(f"  swimmers  {swimmer_ms:8.3f} ms per iteration (sampling + sense + advance)")
    print(f"  flow step {ms['flow_step']:8.3f} ms (same run)")
    computed, calls = engine.shards[0].slaves_computed, engine.step_index * args.swimmers
    print(f"  slaves sampled {computed[0] / calls:.1%}, integrated {computed[1] / calls:.1%} (the others: "
          f"their master's twins; Q {args.q})")
    ratio = statistics.median(ratios)
    print(f"ratio: {ratio:.3f}")
    return ratio


if __name__ == "__main__":
    main()
