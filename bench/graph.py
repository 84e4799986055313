"""Benchmark: simulation steps per second of the ROS 2 node graph against the in-process engine.

The problem is the paper's 2D set-up at full size: a 256² DNS with 10,000 smart
(master–slave pairs) and 10,000 naive swimmers. In the same run this script
times the in-process :class:`~turbswim_ros.core.engine.Engine` (before and after
the graph runs, so load from other processes shows) and the node graph started
by ``launch_graph`` with 1 and 2 swimmer shards (real processes, real DDS).
The graph's rate is taken from the wall-clock arrival of the learner's progress
lines after a warm-up (start-up and discovery excluded); the engine's from a
timed block after a warm-up. Where the time goes: each node's closing log line
(seconds per activity: waiting for peers, DNS, sampling, sensing, integration,
publishing, learning, logging), and the engine's own split, both per step.

Ends with ``ratio: <graph / in-process>``, the worse of 1 and 2 shards (target >= 1.0, #14).

    tools/env.sh python bench/graph.py [--n 256] [--swimmers 10000] [--steps 300] [--warmup 50]
        [--flow-thread on|off]
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from paper_point import cpu_model  # noqa: E402
from turbswim_ros.core.engine import Engine  # noqa: E402

PROGRESS = re.compile(r"^\[learner\] t = .* step\s+(\d+) ")
TIMINGS = re.compile(r"^\[(\w+)\] .*done: (.*); time: (.*)$")


def config(n: int, swimmers: int) -> dict:
    return {"run": {"seed": 11, "duration": 1.0e6, "diagnostics_interval": 200},
            "flow": {"n": n}, "swimmers": {"num_swimmers": swimmers}}


def time_engine(n: int, swimmers: int, steps: int, warmup: int) -> tuple[float, dict[str, float]]:
    """(steps/s, seconds per step of each part) of the in-process engine."""
    engine = Engine(config(n, swimmers))
    spent: dict[str, float] = {}

    def timed(obj, name, label):
        method = getattr(obj, name)

        def wrapper(*args, **kwargs):
            start = time.perf_counter()
            try:
                return method(*args, **kwargs)
            finally:
                spent[label] = spent.get(label, 0.0) + time.perf_counter() - start
        setattr(obj, name, wrapper)

    timed(engine.flow, "step", "dns step")
    timed(engine.flow, "cfl_dt", "dns cfl_dt")
    timed(engine.flow, "sample", "sample")
    timed(engine.learner, "process", "learn")
    for shard in engine.shards:
        timed(shard, "sense", "sense")
        timed(shard, "advance", "advance")
    for _ in range(warmup):
        engine.step()
    spent.clear()
    start = time.perf_counter()
    for _ in range(steps):
        engine.step()
    elapsed = time.perf_counter() - start
    parts = {label: value / steps for label, value in spent.items()}
    parts["other"] = elapsed / steps - sum(parts.values())
    return steps / elapsed, parts


def time_graph(n: int, swimmers: int, shards: int, steps: int, warmup: int, folder: Path,
               flow_thread: bool = False) -> tuple[float, dict[str, str]]:
    """(steps/s after the warm-up, each node's closing timing line) of the node graph."""
    body = config(n, swimmers)
    body["run"]["flow_thread"] = flow_thread
    body["graph"] = {"max_steps": steps + warmup, "progress_interval": 25, "log_samples_interval": 0,
                     "swimmer_states_interval": 0, "snapshot_interval": 0, "checkpoint_interval": 0,
                     "timeout_s": 120.0}
    path = folder / f"bench_{shards}.yaml"
    path.write_text(yaml.safe_dump({"/**": {"ros__parameters": body}}), encoding="utf-8")
    command = [str(ROOT / "tools" / "env.sh"), "python", "-P", "-m", "turbswim_ros.cli.launch_graph",
               "--config", str(path), "--shards", str(shards), "--output", str(folder),
               "--name", f"graph{shards}", "--no-figures"]
    process = subprocess.Popen(command, cwd=folder, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                               text=True)
    marks: list[tuple[int, float]] = []
    nodes: dict[str, str] = {}
    tail: list[str] = []
    for line in process.stdout:
        now = time.perf_counter()
        tail = (tail + [line])[-40:]
        match = PROGRESS.match(line)
        if match:
            marks.append((int(match.group(1)), now))
        match = TIMINGS.match(line.strip())
        if match:
            nodes[match.group(1)] = match.group(3)
    if process.wait() != 0:
        raise RuntimeError(f"the graph with {shards} shard(s) failed:\n{''.join(tail)}")
    marks = [(step, t) for step, t in marks if step >= warmup]
    (first, t0), (last, t1) = marks[0], marks[-1]
    return (last - first) / (t1 - t0), nodes


def per_step(timing: str, steps: int) -> str:
    """'wait 12.0 s, dns 8.1 s' -> 'wait 40.0, dns 27.0 ms/step'."""
    parts = []
    for item in timing.split(", "):
        name, value, _ = item.split(" ")
        parts.append(f"{name} {1e3 * float(value) / steps:.1f}")
    return ", ".join(parts) + " ms/step"


def main(argv: list[str] | None = None) -> float:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=256)
    parser.add_argument("--swimmers", type=int, default=10_000)
    parser.add_argument("--steps", type=int, default=300, help="timed iterations (after the warm-up)")
    parser.add_argument("--warmup", type=int, default=50)
    parser.add_argument("--flow-thread", choices=("on", "off"), default="off",
                        help="run.flow_thread of the graph: its flow_solver steps the DNS in a thread "
                             "while it waits for and serves the shards (the engine stays one thread)")
    args = parser.parse_args(argv)
    os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    print(f"graph bench: {args.n}² DNS, {args.swimmers} smart + {args.swimmers} naive swimmers, "
          f"{args.steps} timed steps after {args.warmup}; graph run.flow_thread {args.flow_thread}; "
          f"ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']}; CPU {cpu_model()}", flush=True)

    engine_rates, engine_parts = [], None
    rate, engine_parts = time_engine(args.n, args.swimmers, args.steps, args.warmup)
    engine_rates.append(rate)
    print(f"in-process engine: {rate:.1f} steps/s", flush=True)
    graph_rates = {}
    with tempfile.TemporaryDirectory(prefix="turbswim-bench-") as tmp:
        for shards in (1, 2):
            rate, nodes = time_graph(args.n, args.swimmers, shards, args.steps, args.warmup, Path(tmp),
                                     flow_thread=args.flow_thread == "on")
            graph_rates[shards] = rate
            print(f"node graph, {shards} shard(s): {rate:.1f} steps/s", flush=True)
            for node, timing in sorted(nodes.items()):
                print(f"    {node:12s} {per_step(timing, args.steps + args.warmup - 1)}", flush=True)
    rate, _ = time_engine(args.n, args.swimmers, args.steps, args.warmup)
    engine_rates.append(rate)
    print(f"in-process engine (again): {rate:.1f} steps/s", flush=True)
    engine = statistics.mean(engine_rates)
    print("in-process engine, ms/step: " + ", ".join(f"{k} {1e3 * v:.1f}" for k, v in engine_parts.items()))
    ratios = {shards: rate / engine for shards, rate in graph_rates.items()}
    for shards, value in ratios.items():
        print(f"graph/in-process with {shards} shard(s): {value:.3f}")
    worse = min(ratios.values())
    print(f"ratio: {worse:.3f}")
    return worse


if __name__ == "__main__":
    main()
