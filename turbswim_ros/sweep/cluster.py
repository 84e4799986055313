"""Where a sweep's points run: an embedded Dask ``LocalCluster``, an existing scheduler, or Slurm.

- ``local`` (the default): a ``LocalCluster`` on this machine, worker
  processes of one thread each, ``min(points to run, processes)`` of them,
  where ``processes`` is ``--processes``, else the sweep file's
  ``processes``, else (0) the cores this process may use. Its scheduler
  listens on the loopback only. No set-up.
- ``scheduler``: ``--scheduler tcp://HOST:8786``, a cluster someone started
  (``dask scheduler`` and ``dask worker`` on a few workstations, see
  ``docs/distributed.md``). Its workers must see the sweep folder at the same
  path (a shared file system) and import this package.
- ``slurm``: a ``dask_jobqueue.SLURMCluster`` (``--queue``, ``--walltime``,
  ``--cores`` per job, ``--memory`` per job, ``--jobs``), each job a set of
  one-thread worker processes. dask-jobqueue is an optional extra; without
  it ``--cluster slurm`` stops at start-up with the pip command to get it.

:func:`connect` yields a :class:`Connection` (the client, what to print about
the dashboard, how many workers there are) and closes what it started.
"""

from __future__ import annotations

import importlib.util
import logging
import os
import signal
import sys
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator, Mapping

from ..core.params import Parameter, ParameterError, resolve

CLUSTERS: tuple[str, ...] = ("local", "scheduler", "slurm")
SOURCE_ROOT = Path(__file__).resolve().parents[2]

CLUSTER_PARAMETERS: tuple[Parameter, ...] = (
    Parameter("cluster", "local", "where points run: local (embedded LocalCluster), scheduler "
              "(an existing Dask scheduler at --scheduler), slurm (dask-jobqueue)", kind="str",
              choices=CLUSTERS),
    Parameter("processes", 0, "local: worker processes (0: the sweep file's processes, else one per core); "
              "never more than the points to run", kind="int", low=0),
    Parameter("scheduler", "", "address of an existing Dask scheduler, e.g. tcp://10.0.0.1:8786", kind="str"),
    Parameter("queue", "", "slurm: partition of the worker jobs (empty: the site's default)", kind="str"),
    Parameter("walltime", "01:00:00", "slurm: wall-time limit of each worker job (HH:MM:SS)", kind="str"),
    Parameter("cores", 1, "slurm: cores per job (one one-thread worker process per core)", kind="int", low=1),
    Parameter("memory", "4GB", "slurm: memory per job", kind="str"),
    Parameter("jobs", 1, "slurm: worker jobs to submit", kind="int", low=1),
    Parameter("retries", 1, "times a point whose process failed is run again (a point whose worker "
              "died is always rerun elsewhere)", kind="int", low=0),
)
"""The command line's cluster options (``sweep run --cluster ...``), validated at start-up."""

SWEEP_DASK_CONFIG: dict[str, Any] = {
    # One point per worker at a time, queued on the scheduler, not on a busy worker,
    # so there is nothing for work stealing to move.
    "distributed.scheduler.worker-saturation": 1.0,
    "distributed.scheduler.work-stealing": False,
    # The housekeeping of a cluster whose every task waits minutes for a point's process.
    # With Dask's defaults an idle two-worker LocalCluster used 7-13 % of a core here,
    # taken from the points beside it: the event-loop watchdog every 20 ms, each worker's
    # statistical profiler every 10 ms and its memory monitor every 100 ms, the system
    # monitor every 0.5 s. Stretched as below, 1.3 % (bench/sweep_cluster.py).
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.worker.profile.enabled": False,
    "distributed.worker.memory.monitor-interval": "1s",
}
"""The Dask settings of a cluster :func:`connect` starts: a LocalCluster's scheduler and, through their
nannies, its workers; for Slurm, the scheduler in this process only (the jobs' workers read their own
environment). A cluster reached at ``--scheduler`` keeps its own (``docs/distributed.md``)."""

MISSING_JOBQUEUE = ("--cluster slurm needs the optional package dask-jobqueue, which is not installed "
                    "in {python}; install it with: {python} -m pip install dask-jobqueue")


class ClusterError(RuntimeError):
    """The cluster asked for cannot be used (missing package, unreachable scheduler)."""


@dataclass(frozen=True)
class ClusterSpec:
    """The resolved cluster options (see :data:`CLUSTER_PARAMETERS`)."""

    cluster: str = "local"
    processes: int = 0
    scheduler: str = ""
    queue: str = ""
    walltime: str = "01:00:00"
    cores: int = 1
    memory: str = "4GB"
    jobs: int = 1
    retries: int = 1

    @classmethod
    def resolve(cls, given: Mapping[str, Any] | None = None) -> "ClusterSpec":
        """Validate options by name and range; ``scheduler`` alone implies ``cluster: scheduler``."""
        given = {k: v for k, v in dict(given or {}).items() if v is not None}
        if given.get("scheduler") and "cluster" not in given:
            given["cluster"] = "scheduler"
        values = resolve(CLUSTER_PARAMETERS, given, section="cluster").as_dict()
        if values["cluster"] == "scheduler" and not values["scheduler"]:
            raise ParameterError("parameter 'scheduler' = '' is invalid: --cluster scheduler needs an address, "
                                 "e.g. --scheduler tcp://10.0.0.1:8786")
        if values["scheduler"] and values["cluster"] != "scheduler":
            raise ParameterError(f"parameter 'scheduler' is only for --cluster scheduler, not {values['cluster']}")
        return cls(**values)


def check_available(spec: ClusterSpec) -> None:
    """Raise :class:`ClusterError` at start-up when the cluster's optional package is missing."""
    if spec.cluster == "slurm" and importlib.util.find_spec("dask_jobqueue") is None:
        raise ClusterError(MISSING_JOBQUEUE.format(python=sys.executable))


@dataclass
class Connection:
    """A client connected to the sweep's workers, and what the terminal should be told about them."""

    client: Any
    kind: str
    dashboard: str
    threads: int = 1   # numba threads per point process

    def workers(self) -> set[str] | None:
        """Addresses of the workers the scheduler knows now (None when it cannot be asked)."""
        try:
            return set(self.client.scheduler_info(n_workers=-1)["workers"])
        except Exception:
            return None


def usable_cores() -> int:
    """Cores this process may run on (its affinity mask, as under Slurm or taskset)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def local_workers(spec: ClusterSpec, points: int, sweep_processes: int = 0) -> int:
    """Worker processes of the embedded cluster: ``min(points, processes)``, at least 1."""
    wanted = spec.processes or sweep_processes or usable_cores()
    return max(1, min(int(points), int(wanted)))


def dashboard_line(client: Any) -> str:
    """The dashboard's address, or why it is off (the dashboard needs bokeh, on the scheduler's host)."""
    try:
        has_bokeh = client.run_on_scheduler(_scheduler_has_bokeh)
    except Exception:
        has_bokeh = importlib.util.find_spec("bokeh") is not None
    if not has_bokeh:
        return ("dashboard off: bokeh is not installed where the scheduler runs "
                "(the Dask dashboard needs it; pip install bokeh to get it)")
    return f"dashboard {client.dashboard_link}"


def _scheduler_has_bokeh() -> bool:
    return importlib.util.find_spec("bokeh") is not None


def dask_setup(worker: Any) -> None:
    """Preload of the embedded cluster's workers: a terminal's Ctrl-C is the driver's to handle.

    The driver stops the points (SIGINT each, wait) and then the workers; a
    worker that died of the same Ctrl-C first would be restarted by its nanny.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextmanager
def connect(spec: ClusterSpec, *, points: int, sweep_processes: int = 0) -> Iterator[Connection]:
    """Start or reach the cluster of ``spec``; close what was started here on exit."""
    import dask
    from distributed import Client

    if spec.cluster == "scheduler":
        try:
            client = Client(spec.scheduler, timeout="30s")
        except (OSError, TimeoutError) as exc:
            raise ClusterError(f"cannot reach the Dask scheduler at {spec.scheduler}: {exc}") from None
        with client:
            yield Connection(client, f"scheduler {spec.scheduler}", dashboard_line(client))
        return
    with dask.config.set(SWEEP_DASK_CONFIG):
        if spec.cluster == "slurm":
            cluster, threads, kind = _slurm(spec), 1, f"slurm ({spec.jobs} job(s) of {spec.cores} worker(s))"
        else:
            n = local_workers(spec, points, sweep_processes)
            cluster = _local(n)
            threads, kind = max(1, usable_cores() // n), f"LocalCluster of {n} worker process(es)"
    with cluster, Client(cluster) as client:
        yield Connection(client, kind, dashboard_line(client), threads)


def _local(n_workers: int) -> Any:
    from distributed import LocalCluster

    return LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                        dashboard_address=":0", silence_logs=logging.CRITICAL,
                        preload=["turbswim_ros.sweep.cluster"])


def _slurm(spec: ClusterSpec) -> Any:
    try:
        from dask_jobqueue import SLURMCluster
    except ImportError:
        raise ClusterError(MISSING_JOBQUEUE.format(python=sys.executable)) from None
    cwd = Path.cwd()
    cluster = SLURMCluster(
        queue=spec.queue or None, walltime=spec.walltime, cores=spec.cores, processes=spec.cores,
        memory=spec.memory, python=sys.executable,
        job_script_prologue=[f"export PYTHONPATH={SOURCE_ROOT}${{PYTHONPATH:+:$PYTHONPATH}}", f"cd {cwd}"])
    cluster.scale(jobs=spec.jobs)
    return cluster


__all__ = ["CLUSTERS", "CLUSTER_PARAMETERS", "ClusterError", "ClusterSpec", "Connection", "check_available",
           "connect", "dashboard_line", "dask_setup", "local_workers", "usable_cores"]
