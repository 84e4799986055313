"""Benchmark: the CPU an idle sweep cluster takes from the points that run beside it.

A sweep's Dask tasks only wait: each starts a point's process and polls it
for minutes. Whatever CPU the scheduler and the workers use meanwhile is taken
from the points on the same cores. This script starts, alternately, the
two-worker ``LocalCluster`` that ``sweep run`` starts
(:func:`turbswim_ros.sweep.cluster.connect`, with ``SWEEP_DASK_CONFIG``) and the
same cluster with Dask's default settings (the baseline), gives each worker one
task that sleeps, and measures the CPU seconds of this process (client and
scheduler) and its children (nannies, workers) over ``--seconds`` of wall time.

Ends with ``ratio: <sweep's cluster / Dask's defaults>`` (CPU per wall second).

    tools/env.sh python bench/sweep_cluster.py [--seconds 30] [--repeats 2]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from contextlib import contextmanager
from pathlib import Path
from types import SimpleNamespace
from typing import Iterator

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from paper_point import cpu_model  # noqa: E402

WORKERS = 2


def tree_cpu(process) -> float:
    """User + system CPU seconds of ``process`` and of every process below it."""
    total = 0.0
    for p in [process, *process.children(recursive=True)]:
        try:
            times = p.cpu_times()
            total += times.user + times.system
        except Exception:   # a process that ended meanwhile
            pass
    return total


def idle_cpu(settings: str, seconds: float) -> float:
    """CPU seconds per wall second of a two-worker cluster whose tasks sleep (``settings``: sweep|defaults)."""
    import psutil

    from turbswim_ros.sweep.cluster import ClusterSpec, connect

    me = psutil.Process()
    context = connect(ClusterSpec(processes=WORKERS), points=WORKERS) if settings == "sweep" else defaults_cluster()
    with context as connection:
        client = connection.client
        client.wait_for_workers(WORKERS)
        tasks = [client.submit(time.sleep, seconds + 30.0, pure=False, key=f"sleep-{k}-{settings}")
                 for k in range(WORKERS)]
        time.sleep(3.0)           # the tasks started, the cluster settled
        start_cpu, start = tree_cpu(me), time.perf_counter()
        time.sleep(seconds)
        used, wall = tree_cpu(me) - start_cpu, time.perf_counter() - start
        client.cancel(tasks)
    return used / wall


@contextmanager
def defaults_cluster() -> Iterator[SimpleNamespace]:
    """The sweep's ``LocalCluster`` (``cluster._local``) under Dask's default settings, as ``connect`` yields it."""
    from distributed import Client

    from turbswim_ros.sweep.cluster import _local

    with _local(WORKERS) as cluster, Client(cluster) as client:
        yield SimpleNamespace(client=client)


def main(argv: list[str] | None = None) -> float:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=30.0, help="wall seconds measured per cluster")
    parser.add_argument("--repeats", type=int, default=2, help="rounds, the two clusters alternated")
    args = parser.parse_args(argv)
    print(f"an idle {WORKERS}-worker LocalCluster, {args.seconds:g} s a round; CPU {cpu_model()}", flush=True)
    seen: dict[str, list[float]] = {"defaults": [], "sweep": []}
    for round_ in range(args.repeats):
        for settings in ("defaults", "sweep"):
            seen[settings].append(idle_cpu(settings, args.seconds))
            print(f"round {round_ + 1}: {settings:<8} {100 * seen[settings][-1]:6.2f} % of a core", flush=True)
    defaults, sweep = statistics.median(seen["defaults"]), statistics.median(seen["sweep"])
    print(f"Dask's defaults: {100 * defaults:.2f} % of a core; the sweep's settings (SWEEP_DASK_CONFIG): "
          f"{100 * sweep:.2f} % (medians)")
    ratio = sweep / defaults
    print(f"ratio: {ratio:.3f}")
    return ratio


if __name__ == "__main__":
    main()
