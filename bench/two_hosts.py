"""Benchmark: steps per second of the node graph with its shards on another host, against one host.

The problem is tests/test_graph.py's (32² DNS, 200 smart + 200 naive
swimmers, two shards), small on purpose: the DNS and the swimmers cost little,
so the rate shows what the lockstep pays for each round trip between the
hosts. "Two hosts" are the network namespaces of tests/test_two_hosts.py
(``tools/netns.sh``: a veth pair, flow solver and learner on one side, the two
shards on the other, UDPv4 only), in each discovery mode there; "one host" is
the same four processes in this host's namespace with
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (and UDPv4 only too, so that
the transport is the same and only the link differs). One-host runs come
first and last, so a drift of the machine's load shows. The rate is taken
from the wall-clock arrival of the learner's progress lines after a warm-up
(start-up and discovery excluded). Needs root (network namespaces).

Ends with ``ratio: <two-host / one-host>``, the worst discovery mode against
the mean of the one-host runs.

    tools/env.sh python bench/two_hosts.py [--steps 600] [--warmup 100]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from test_graph import write_config  # noqa: E402
from test_two_hosts import MODES, Hosts, namespaces_unavailable, run_graph, two_hosts  # noqa: E402

INTERVAL = 50
"""Learner progress lines every INTERVAL steps: the clock marks."""


def cpu_model() -> str:
    """lscpu's model name (and the number of CPUs)."""
    fields = dict(line.split(":", 1) for line in subprocess.run(
        ["lscpu"], capture_output=True, text=True).stdout.splitlines() if ":" in line)
    return f"{fields.get('Model name', '?').strip()}, {fields.get('CPU(s)', '?').strip()} CPUs"


def time_graph(folder: Path, label: str, mode: str, hosts: Hosts | None, steps: int, warmup: int
               ) -> tuple[float, float]:
    """(steps/s after the warm-up, bytes through the veth per step) of one run, in ``folder/label``."""
    config = write_config(folder, graph={
        "max_steps": steps + warmup, "progress_interval": INTERVAL, "log_samples_interval": 0,
        "swimmer_states_interval": 0, "snapshot_interval": 0, "checkpoint_interval": 0,
        "timeout_s": 120.0}, name=f"{label}.yaml")
    run = run_graph(config, folder / label, mode, hosts, timeout=600)
    if run.failure():
        raise RuntimeError(f"the graph ({mode}) failed:{run.failure()}")
    marks = [(step, t) for step, t in run.progress if step >= warmup]
    (first, t0), (last, t1) = marks[0], marks[-1]
    return (last - first) / (t1 - t0), run.veth_bytes / (steps + warmup)


def main(argv: list[str] | None = None) -> float:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=600, help="timed iterations (after the warm-up)")
    parser.add_argument("--warmup", type=int, default=100)
    args = parser.parse_args(argv)
    reason = namespaces_unavailable()
    if reason:
        sys.exit(f"two_hosts bench: {reason}")
    os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))
    print(f"two-hosts bench: 32² DNS, 200 smart + 200 naive swimmers, 2 shards, {args.steps} timed steps "
          f"after {args.warmup}; CPU: {cpu_model()}; load average {os.getloadavg()[0]:.1f}", flush=True)
    one_host: list[float] = []
    two_host: dict[str, float] = {}
    with tempfile.TemporaryDirectory(prefix="turbswim-bench-") as tmp:
        folder = Path(tmp)
        rate, _ = time_graph(folder, "one_host_0", "localhost", None, args.steps, args.warmup)
        one_host.append(rate)
        print(f"one host: {rate:.1f} steps/s", flush=True)
        with two_hosts() as hosts:
            for mode in MODES:
                rate, traffic = time_graph(folder, mode, mode, hosts, args.steps, args.warmup)
                two_host[mode] = rate
                print(f"two hosts, {mode}: {rate:.1f} steps/s ({traffic / 1e3:.1f} kB/step on the veth)",
                      flush=True)
        rate, _ = time_graph(folder, "one_host_1", "localhost", None, args.steps, args.warmup)
        one_host.append(rate)
        print(f"one host (again): {rate:.1f} steps/s; load average {os.getloadavg()[0]:.1f}", flush=True)
    reference = statistics.mean(one_host)
    for mode, rate in two_host.items():
        print(f"two hosts / one host, {mode}: {rate / reference:.3f}")
    worst = min(two_host.values()) / reference
    print(f"ratio: {worst:.3f}")
    return worst


if __name__ == "__main__":
    main()
