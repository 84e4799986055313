"""Checks made before a run starts: a writable output folder with room, and enough memory.

A run that cannot write its log, or that asks for more memory than the
machine has, should stop before any node starts, with one line that names
the parameter (``run.output``, ``swimmers.num_swimmers``, ``flow.n``) and the
reason — not minutes later with a traceback from inside a node. Both checks
raise :class:`~.params.ParameterError`, which ``launch_graph`` and ``train``
turn into exit status 2. The flow's own stability bounds live with the flow
(:meth:`turbswim_ros.core.flow.Flow.resolve_parameters`), since they are
properties of its time scheme; the damaged-checkpoint check lives with the
checkpoints (:func:`turbswim_ros.io.checkpoint.learner_for_run`).

Memory estimate. Measured with ``tracemalloc`` (peak over a few steps, the
numpy buffers included): the flow needs about :data:`BYTES_PER_GRID_POINT`
bytes per collocation point (2D 256² and 3D 32²: 310 and 370 B), a swimmer
about 750 B in 2D and 1100 B in 3D in the in-process engine. The node graph
holds each swimmer's positions and samples once more in messages, hence
:data:`GRAPH_FACTOR`. The estimate is compared with ``MemAvailable`` of
``/proc/meminfo`` (no check where that file does not exist).
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from .params import ParameterError

__all__ = ["BYTES_PER_GRID_POINT", "BYTES_PER_SWIMMER", "GRAPH_FACTOR", "MIN_FREE_BYTES",
           "available_memory", "check_memory", "check_output_folder", "memory_needed"]

BYTES_PER_GRID_POINT = 400
"""Peak bytes per collocation point of a flow (fields, spectral buffers, FFT plans' arrays)."""
BYTES_PER_SWIMMER = {2: 800, 3: 1200}
"""Peak bytes per swimmer of the in-process engine, per dimension (positions, directions, states,
samples, arrivals bookkeeping)."""
GRAPH_FACTOR = 1.5
"""The node graph keeps each swimmer's positions, samples and state changes once more in messages."""
MIN_FREE_BYTES = 16 * 2**20
"""Free space a run folder's file system must have at start (the log's first chunks, the
checkpoint, the tables): less, and the run would stop on a full disk within its first steps."""


def check_output_folder(folder: str | os.PathLike[str], parameter: str = "run.output") -> Path:
    """Create ``folder`` if needed and check a file can be written there and enough space is free.

    Raises :class:`ParameterError` naming ``parameter``, the path and the OS error
    (read-only file system, permission denied, a file in the way) or the free space.
    A probe file is written and removed; nothing is left behind.
    """
    path = Path(folder)
    probe = path / f".turbswim-write-probe-{os.getpid()}"
    try:
        path.mkdir(parents=True, exist_ok=True)
        with open(probe, "wb") as handle:
            handle.write(b"\0" * 4096)
            handle.flush()
            os.fsync(handle.fileno())
    except OSError as exc:
        raise ParameterError(f"parameter '{parameter}' = '{path}' is invalid: cannot write there "
                             f"({exc.strerror or exc}: {exc.filename or path})") from None
    finally:
        try:
            probe.unlink()
        except OSError:
            pass
    free = shutil.disk_usage(path).free
    if free < MIN_FREE_BYTES:
        raise ParameterError(f"parameter '{parameter}' = '{path}' is invalid: {free / 2**20:.1f} MiB free "
                             f"on its file system, at least {MIN_FREE_BYTES / 2**20:.0f} MiB needed")
    return path


def memory_needed(dim: int, n: int, num_swimmers: int, graph: bool = False) -> int:
    """Estimated peak bytes of a run: the flow on ``n^dim`` points and ``num_swimmers`` swimmers."""
    swimmers = num_swimmers * BYTES_PER_SWIMMER[dim] * (GRAPH_FACTOR if graph else 1.0)
    return int(BYTES_PER_GRID_POINT * n ** dim + swimmers)


def available_memory(meminfo: str | os.PathLike[str] = "/proc/meminfo") -> int | None:
    """``MemAvailable`` in bytes, or None where the kernel does not say."""
    try:
        for line in Path(meminfo).read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def check_memory(dim: int, n: int, num_swimmers: int, graph: bool = False,
                 available: int | None = None) -> int:
    """Raise :class:`ParameterError` naming ``swimmers.num_swimmers`` and ``flow.n`` when the
    estimated memory exceeds ``available`` (default: ``MemAvailable`` now); return the estimate."""
    needed = memory_needed(dim, n, num_swimmers, graph)
    available = available_memory() if available is None else available
    if available is not None and needed > available:
        per_swimmer = BYTES_PER_SWIMMER[dim] * (GRAPH_FACTOR if graph else 1.0)
        most = max(0, int((available - BYTES_PER_GRID_POINT * n ** dim) / per_swimmer))
        raise ParameterError(
            f"parameter 'swimmers.num_swimmers' = {num_swimmers} is invalid with flow.n = {n} ({dim}D): "
            f"the run needs about {needed / 2**30:.2f} GiB, {available / 2**30:.2f} GiB is available "
            f"(MemAvailable); allowed at most about {most} swimmers on this grid")
    return needed
