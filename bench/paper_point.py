"""Benchmark: where one iteration of the paper's preset goes, measured in the same run as its flow step.

Runs one point of ``config/sweep_paper.yaml`` (256², 10,000 smart + 10,000
naive swimmers, the paper's learning table; Ṽ_s = 1, B̃ = 0.5, seed 1 unless
told) in the in-process engine, logging exactly as a sweep point logs it
(``sweep/point.py``: the engine's logging policy, the sweep's swimmer-state
interval) into a temporary MCAP file, for ``--steps`` iterations after
``--warmup``. Each part of :meth:`Engine.step` is timed by the engine's own
:class:`~turbswim_ros.core.stopwatch.Stopwatch`; the recorder (MCAP) is timed
around its call; "everything else" is the wall time of the iteration minus
all of those. Every figure is the median over ``--repeats`` blocks of the
per-block mean. Ends with ``ratio: <flow step / whole iteration>`` (target
≥ 0.6, #14) and the projected wall time of the point (its iterations at
this rate).

    python bench/paper_point.py [--steps 200] [--repeats 3] [--warmup 20] [--speed 1.0] [--reorientation 0.5]
        [--no-spinup] [--share K] [--flow-thread on|off] [--threads N] [--q zero|learnt|PATH]

``--q learnt`` starts the masters on a learnt Q (``bench/learnt_q.py``): a
trained point's policy, under which most slaves are their master's twins and
cost nothing (``turbswim_ros/core/twins.py``); the default is Q = 0, a run's start.

``--flow-thread on`` takes each DNS step in a thread of its own beside the
swimmers' work (``run.flow_thread``, bitwise the same run): the flow step is
then timed in that thread, and ``flow wait`` is what the loop waited for it.
``--threads N`` runs the swimmers' sampling, sense and advance on N of numba's
threads (``run.swimmer_threads``, bitwise the same run).

``--share K`` then runs the first K points of the grid's seed (B̃ by B̃, Ṽ_s by
Ṽ_s) on one DNS, as ``sweep.points_per_process: K`` runs them, each logged as a
sweep point, and ends instead with ``ratio: <a point alone / a point on the
shared DNS>`` (per iteration, same run) and the projected wall time of a point there.

``--no-spinup`` starts from the flow section's initial condition instead of
the cached spun-up flow (the first run spins it up once: ≈ 1 min): the cost
of an iteration hardly depends on the flow's statistics.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from learnt_q import add_argument as add_q_argument, start_q  # noqa: E402
from turbswim_ros.core.engine import Engine  # noqa: E402
from turbswim_ros.io.engine_log import EngineRecorder  # noqa: E402
from turbswim_ros.io.log_policy import LoggingPolicy  # noqa: E402
from turbswim_ros.sweep.grid import Point, read_sweep_file  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PARTS = ("flow step", "sampling", "sense", "learner", "advance", "statistics", "diagnostics", "controller",
         "flow wait", "recorder (MCAP)", "everything else")


def cpu_model() -> str:
    """``lscpu``'s model name (every figure is quoted with it)."""
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, timeout=10).stdout
        return next(line.split(":", 1)[1].strip() for line in out.splitlines() if line.startswith("Model name"))
    except Exception:
        return platform.processor() or "unknown"


def sweep_policy(engine: Engine, sweep) -> LoggingPolicy:
    """The logging policy of a sweep point (``sweep/point.py``): the engine's, with the sweep's swimmer-state interval."""
    return replace(LoggingPolicy.for_engine(engine), swimmer_states_interval=sweep.settings["swimmer_state_interval"])


def follow_q(engine: Engine, spec: str) -> None:
    """Start the masters on the Q of ``--q`` (``bench/learnt_q.py``; the learner goes on from it)."""
    q = start_q(spec, engine.learner.q.shape)
    if q is not None:
        engine.learner.q[...] = q


def slaves_line(engine: Engine) -> str:
    """How many slaves were computed (the others were their master's twins, ``core/twins.py``)."""
    computed = sum(s.slaves_computed for s in engine.shards)
    calls = engine.step_index * sum(s.num_local for s in engine.shards)
    return (f"slaves sampled {computed[0] / max(calls, 1):.1%}, integrated {computed[1] / max(calls, 1):.1%} "
            f"of {calls:,} (the others: their master's twins)")


def block(engine: Engine, recorder: EngineRecorder, steps: int) -> dict[str, float]:
    """Seconds per iteration of each part, mean over ``steps`` iterations."""
    engine.stopwatch.reset()
    recording = 0.0
    start = time.perf_counter()
    for _ in range(steps):
        record = engine.step()
        mark = time.perf_counter()
        recorder.record(record)
        recording += time.perf_counter() - mark
    wall = time.perf_counter() - start
    parts = {name: seconds / steps for name, seconds in engine.stopwatch.seconds.items()}
    parts["recorder (MCAP)"] = recording / steps
    threaded = engine.flow_stepper.threaded
    parts["everything else"] = wall / steps - sum(v for k, v in parts.items() if k != "flow step" or not threaded)
    parts["iteration"] = wall / steps
    return parts


def main(argv: list[str] | None = None) -> float:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=200, help="iterations per block")
    parser.add_argument("--repeats", type=int, default=3, help="blocks (medians over them)")
    parser.add_argument("--warmup", type=int, default=20, help="iterations before timing (JIT, FFT plans)")
    parser.add_argument("--speed", type=float, default=1.0, help="Ṽ_s of the point")
    parser.add_argument("--reorientation", type=float, default=0.5, help="B̃ of the point")
    parser.add_argument("--no-spinup", action="store_true", help="start from the initial condition")
    parser.add_argument("--log-level", choices=("full", "study"), help="override the preset's graph.log_level")
    parser.add_argument("--flow-thread", choices=("on", "off"), help="override the preset's run.flow_thread "
                        "(on: each DNS step in a thread of its own, beside the swimmers' work)")
    parser.add_argument("--share", type=int, default=1, metavar="K",
                        help="also run K points of the grid's seed on one DNS (sweep.points_per_process) and "
                             "end with the cost of a point alone over its cost there")
    parser.add_argument("--threads", type=int, help="override the preset's run.swimmer_threads (numba "
                        "threads of the swimmers' sampling, sense and advance; the same numbers)")
    add_q_argument(parser)
    args = parser.parse_args(argv)

    sweep = read_sweep_file(ROOT / "config" / "sweep_paper.yaml")
    point = Point(next(iter(sweep.variants)), args.speed, args.reorientation, 1)
    config = sweep.point_config(point)
    config.setdefault("run", {})["cache_dir"] = str(ROOT / "cache")
    if args.no_spinup:
        config["run"]["flow_state"] = ""
    if args.log_level:
        config.setdefault("graph", {})["log_level"] = args.log_level
    if args.flow_thread:
        config["run"]["flow_thread"] = args.flow_thread == "on"
    if args.threads:
        config["run"]["swimmer_threads"] = args.threads
    engine = Engine(config, messages=lambda text: print(text, flush=True))
    follow_q(engine, args.q)
    policy = sweep_policy(engine, sweep)
    swimmers = engine.sections["swimmers"]["num_swimmers"]
    print(f"paper point Ṽ_s = {args.speed:g}, B̃ = {args.reorientation:g}: {engine.flow.n}², "
          f"{swimmers} smart + {swimmers} naive, {sweep.duration_tau:g} τ_Ω; CPU {cpu_model()}", flush=True)
    with tempfile.TemporaryDirectory() as folder, \
            EngineRecorder(Path(folder) / "run.mcap", engine, policy=policy) as recorder:
        block(engine, recorder, args.warmup)
        blocks = [block(engine, recorder, args.steps) for _ in range(args.repeats)]
        steps_done = engine.step_index
    median = {name: statistics.median(b.get(name, 0.0) for b in blocks) for name in [*PARTS, "iteration"]}
    whole = median["iteration"]
    print(f"{'part':<18} {'ms/iteration':>12} {'share':>7}"
          + ("   (the flow step in a thread of its own, beside the parts below)" if engine.flow_stepper.threaded
             else "   (one after the other)"))
    for name in PARTS:
        if median[name] or name in ("flow step", "recorder (MCAP)", "everything else"):
            print(f"{name:<18} {1e3 * median[name]:12.3f} {median[name] / whole:7.1%}")
    print(f"{'whole iteration':<18} {1e3 * whole:12.3f} {1.0:7.1%}")
    print(slaves_line(engine))
    dt = (engine.flow.time - engine.start_time) / max(steps_done, 1)
    iterations = sweep.duration_tau * engine.tau_omega / dt
    print(f"mean dt = {dt:.4g} (τ_Ω = {engine.tau_omega:.4g}): ≈ {iterations:,.0f} iterations per point, "
          f"≈ {iterations * whole / 60:.1f} min of wall time at this rate (graph.log_level "
          f"{policy.level})")
    ratio = median["flow step"] / whole
    if args.share > 1:
        print(f"flow step / whole iteration of the point alone: {ratio:.3f}")
        shared = shared_point_cost(sweep, args, config)
        print(f"a point alone {1e3 * whole:.3f} ms/iteration, on a DNS shared by {args.share}: "
              f"{1e3 * shared:.3f} ms/iteration a point ≈ {iterations * shared / 60:.1f} min a point")
        ratio = whole / shared
    print(f"ratio: {ratio:.3f}")
    return ratio


def shared_point_cost(sweep, args: argparse.Namespace, config: dict) -> float:
    """Seconds per iteration a point of ``args.share`` points of one seed costs on one DNS, logging as a sweep
    point (median of ``args.repeats`` blocks; :class:`~turbswim_ros.core.flow_sharing.SharedFlowEngines`)."""
    from contextlib import ExitStack

    from turbswim_ros.core.flow_sharing import SharedFlowEngines

    variant = next(iter(sweep.variants))
    grid = [Point(variant, vs, b, 1) for b in sweep.settings["reorientation_ratios"]
            for vs in sweep.settings["swim_speed_ratios"]][: args.share]
    configs = []
    for point in grid:
        c = sweep.point_config(point)
        c["run"], c["graph"] = dict(config["run"]), dict(config.get("graph") or {})
        configs.append(c)
    group = SharedFlowEngines(configs)
    for engine in group.engines:
        follow_q(engine, args.q)
    print(f"{len(grid)} points on one DNS: " + ", ".join(p.name for p in grid), flush=True)
    with tempfile.TemporaryDirectory() as folder, ExitStack() as stack:
        recorders = [stack.enter_context(EngineRecorder(Path(folder) / f"{k}.mcap", engine,
                                                        policy=sweep_policy(engine, sweep)))
                     for k, engine in enumerate(group.engines)]

        def timed(steps: int) -> float:
            start = time.perf_counter()
            for _ in range(steps):
                for recorder, record in zip(recorders, group.step()):
                    recorder.record(record)
            return (time.perf_counter() - start) / steps

        timed(args.warmup)
        per_iteration = statistics.median(timed(args.steps) for _ in range(args.repeats))
    return per_iteration / len(grid)


if __name__ == "__main__":
    main()
