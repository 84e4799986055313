"""Planned real FFTs (pyFFTW) on aligned, preallocated, reused buffers.

The DNS spends most of its time in real-to-complex and complex-to-real
transforms over the last ``dim`` axes of a small batch of fields (4 or 5 in
2D, 6 and 3 in 3D). :class:`RealFFT` plans the transforms of each field in
each direction on a pair of SIMD-aligned batch buffers that it owns; the solver writes
its inputs into those buffers and calls :meth:`RealFFT.forward` or
:meth:`RealFFT.backward`. Nothing is allocated or copied per call.

Conventions (those of ``numpy.fft.rfftn``):

- ``forward``: ``spectral = Σ_x physical · exp(-i k·x)`` (unnormalised);
- ``backward``: ``physical = Σ_k spectral · exp(+i k·x)`` (unnormalised, so
  ``backward(forward(f)) = n^dim f``); callers fold ``1/n^dim`` into a
  spectral multiplier they apply anyway;
- ``backward`` destroys its input (FFTW's multi-dimensional c2r may).

Reproducibility across processes. The flow must be bitwise identical in
separate processes (the in-process engine and the ROS ``flow_solver`` node).
``FFTW_MEASURE`` times candidate algorithms and may choose differently in
different processes, which changes the last bits. ``FFTW_ESTIMATE`` is
deterministic but was measured 15–30 % slower for these transforms (256² and
128³, see ``docs/flow.md``). So every plan is made with ``FFTW_MEASURE``
*through one shared wisdom file*: under an exclusive file lock a process
imports the file, plans (FFTW reuses the stored choice, or measures once if
the problem is new) and writes back the merged wisdom. A second process
planning the same problem therefore reconstructs the very same algorithm.
The file is ``$TURBSWIM_FFTW_WISDOM`` if set, else
``$XDG_CACHE_HOME/turbswim_ros/fftw_wisdom.pickle`` (``~/.cache`` by default).

Pitfalls avoided (``../shared/notes/performance.md``): pyFFTW called on
arrays it did not plan copies them (we only ``execute`` planned buffers);
``numpy.fft.irfft2(x, out=...)`` does not fill ``out`` in numpy 2.4 (not
used); importing MKL beside FFTW slows it badly (never imported).
"""

from __future__ import annotations

import fcntl
import os
import pickle
import tempfile
import threading
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

import numpy as np
import pyfftw

__all__ = ["RealFFT", "PLANNER_FLAGS", "wisdom_path"]

#: Planner flags of every plan (see the module docstring).
PLANNER_FLAGS = ("FFTW_MEASURE",)

_process_lock = threading.Lock()


def wisdom_path() -> Path:
    """The shared FFTW wisdom file (``$TURBSWIM_FFTW_WISDOM`` or the user cache)."""
    env = os.environ.get("TURBSWIM_FFTW_WISDOM")
    if env:
        return Path(env)
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "turbswim_ros" / "fftw_wisdom.pickle"


@contextmanager
def _shared_wisdom() -> Iterator[None]:
    """Hold the wisdom lock, import the wisdom file, and write back what was learnt."""
    path = wisdom_path()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError:  # read-only home: a per-machine temporary location instead
        path = Path(tempfile.gettempdir()) / "turbswim_ros_fftw_wisdom.pickle"
    with _process_lock, open(str(path) + ".lock", "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            stored = None
            if path.exists() and path.stat().st_size:
                with open(path, "rb") as fh:
                    stored = pickle.load(fh)
                pyfftw.import_wisdom(stored)
            yield
            learnt = pyfftw.export_wisdom()
            if learnt != stored:
                tmp = path.with_name(path.name + f".{os.getpid()}.tmp")
                with open(tmp, "wb") as fh:
                    pickle.dump(learnt, fh)
                os.replace(tmp, path)
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


class RealFFT:
    """A batch of ``batch`` real ``dim``-dimensional transforms of side ``n``.

    ``physical``: float64 ``(batch, n, ..., n)``; ``spectral``: complex128
    ``(batch, n, ..., n, n//2 + 1)``; both aligned and owned by the plans.
    """

    def __init__(self, n: int, dim: int, batch: int = 1, threads: int = 1) -> None:
        if dim not in (2, 3):
            raise ValueError(f"dim must be 2 or 3, got {dim}")
        if n < 2 or n % 2:
            raise ValueError(f"n must be even and >= 2, got {n}")
        self.n, self.dim, self.batch, self.threads = n, dim, batch, threads
        physical_shape = (batch,) + (n,) * dim
        spectral_shape = (batch,) + (n,) * (dim - 1) + (n // 2 + 1,)
        self.physical = pyfftw.empty_aligned(physical_shape, dtype="float64")
        self.spectral = pyfftw.empty_aligned(spectral_shape, dtype="complex128")
        # One plan per field on its contiguous, aligned slice: at 64³ this was
        # ~1.5x faster than a single batched ("howmany") plan, and never slower.
        axes = tuple(range(dim))
        with _shared_wisdom():
            self._forward = [pyfftw.FFTW(self.physical[b], self.spectral[b], axes=axes,
                                         direction="FFTW_FORWARD", flags=PLANNER_FLAGS,
                                         threads=threads) for b in range(batch)]
            self._backward = [pyfftw.FFTW(self.spectral[b], self.physical[b], axes=axes,
                                          direction="FFTW_BACKWARD",
                                          flags=PLANNER_FLAGS + ("FFTW_DESTROY_INPUT",),
                                          threads=threads) for b in range(batch)]
        self.physical[...] = 0.0  # planning with MEASURE scribbles on the buffers
        self.spectral[...] = 0.0

    def forward(self) -> np.ndarray:
        """``spectral ← rfftn(physical)`` over the field axes (unnormalised); returns ``spectral``."""
        for plan in self._forward:
            plan.execute()
        return self.spectral

    def backward(self) -> np.ndarray:
        """``physical ← n^dim · irfftn(spectral)`` (destroys ``spectral``); returns ``physical``."""
        for plan in self._backward:
            plan.execute()
        return self.physical
