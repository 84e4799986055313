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
from typing import TYPE_CHECKING, Iterator

import numpy as np

if TYPE_CHECKING:
    import pyfftw

__all__ = ["FIELD_PAD_BYTES", "RealFFT", "PLANNER_FLAGS", "kept_index", "padded_batch", "spectral_zeros",
           "wisdom_path"]

#: Planner flags of every plan (see the module docstring).
PLANNER_FLAGS = ("FFTW_MEASURE",)

_process_lock = threading.Lock()


def _fftw():
    """pyFFTW, imported at first use, not with this module.

    Importing the package also imports its ``interfaces``, which load
    ``scipy.fftpack`` and, where dask is installed, ``dask.array`` (≈ 1.4 s
    together, most of a node's start-up): the processes that import the core but
    never transform (swimmer shards, the learner, replay, the report tools) do
    not pay for it.
    """
    import pyfftw

    return pyfftw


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
                _fftw().import_wisdom(stored)
            yield
            learnt = _fftw().export_wisdom()
            if learnt != stored:
                tmp = path.with_name(path.name + f".{os.getpid()}.tmp")
                with open(tmp, "wb") as fh:
                    pickle.dump(learnt, fh)
                os.replace(tmp, path)
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


#: Bytes between two fields of a spectral batch beyond the field itself (a multiple of 64: each
#: field stays SIMD-aligned; an odd number of cache lines: fields do not share cache sets).
FIELD_PAD_BYTES = 9 * 64


def padded_batch(shape: tuple[int, ...], dtype: type) -> np.ndarray:
    """A zeroed ``shape`` array (fields along axis 0) whose fields are C-contiguous and aligned, but
    :data:`FIELD_PAD_BYTES` apart rather than back to back.

    A field of ``n × n × (n/2+1)`` complex values is a multiple of 4 KiB: back to back, the k-th
    element of every field maps to the same cache set, and a kernel that reads û's three
    components and writes six fields (9 streams, more than the ways of a set) thrashed — at 64³ it
    took 25 ns a mode against 6 with the padding (``docs/flow.md``).
    """
    itemsize = np.dtype(dtype).itemsize
    field = int(np.prod(shape[1:]))
    stride = field + FIELD_PAD_BYTES // itemsize
    flat = _fftw().zeros_aligned(shape[0] * stride, dtype=dtype)
    strides = (stride * itemsize,) + np.empty(shape[1:], dtype=dtype).strides
    return np.lib.stride_tricks.as_strided(flat, shape=shape, strides=strides)


def spectral_zeros(shape: tuple[int, ...], dim: int) -> np.ndarray:
    """A zeroed complex spectral array: a :func:`padded_batch` when ``shape`` holds several
    ``dim``-dimensional fields (the 3D velocity), else a plain C-contiguous one."""
    shape = tuple(shape)
    if len(shape) == dim + 1 and shape[0] > 1:
        return padded_batch(shape, np.complex128)
    return np.zeros(shape, dtype=np.complex128)


def kept_index(n: int) -> int:
    """The largest wavenumber index kept by the 2/3 rule on an ``n``-point axis (``3|k| < n``)."""
    return (n - 1) // 3


class RealFFT:
    """A batch of ``batch`` real ``dim``-dimensional transforms of side ``n``.

    ``physical``: float64 ``(batch, n, ..., n)``, C-contiguous; ``spectral``: complex128
    ``(batch, n, ..., n, n//2 + 1)``, each field C-contiguous but the fields
    :data:`FIELD_PAD_BYTES` apart (:func:`padded_batch`); both aligned and
    owned by the plans.

    ``truncated=True``: transforms of 2/3-dealiased fields, pruned of the work
    on modes the rule removes. A multi-dimensional transform is a 1D transform
    along each axis in turn; along the first axes only the pencils whose other
    wavenumbers are kept (``3|k| < n``, :func:`kept_index`) carry anything. So
    :meth:`backward` transforms the last (rfft) axis' kept band and, in 3D, the
    middle axis' kept blocks, then c2r every row: exact when ``spectral`` is
    zero outside the kept modes (the caller's promise). :meth:`forward` r2c's
    every row and then transforms the kept pencils only: ``spectral`` is exact
    on the kept modes (every first-axis index, kept other indices) and
    unspecified elsewhere, which the dealiasing then discards. At 256² this
    was 15–25 % faster than FFTW's own 2D plan (``docs/flow.md``).
    """

    def __init__(self, n: int, dim: int, batch: int = 1, threads: int = 1, truncated: bool = False) -> None:
        if dim not in (2, 3):
            raise ValueError(f"dim must be 2 or 3, got {dim}")
        if n < 2 or n % 2:
            raise ValueError(f"n must be even and >= 2, got {n}")
        self.n, self.dim, self.batch, self.threads = n, dim, batch, threads
        self.truncated = bool(truncated)
        physical_shape = (batch,) + (n,) * dim
        spectral_shape = (batch,) + (n,) * (dim - 1) + (n // 2 + 1,)
        self.physical = _fftw().empty_aligned(physical_shape, dtype="float64")
        self.spectral = padded_batch(spectral_shape, np.complex128)
        with _shared_wisdom():
            if self.truncated:
                self._forward, self._backward = self._truncated_plans()
            else:
                self._forward, self._backward = self._full_plans()
        self.physical[...] = 0.0  # planning with MEASURE scribbles on the buffers
        self.spectral[...] = 0.0

    def _plan(self, source: np.ndarray, target: np.ndarray, axes: tuple[int, ...], direction: str,
              destroy: bool = False) -> pyfftw.FFTW:
        flags = PLANNER_FLAGS + (("FFTW_DESTROY_INPUT",) if destroy else ())
        return _fftw().FFTW(source, target, axes=axes, direction=direction, flags=flags,
                           threads=self.threads)

    def _full_plans(self) -> tuple[list, list]:
        # One plan per field on its contiguous, aligned slice: at 64³ this was
        # ~1.5x faster than a single batched ("howmany") plan, and never slower.
        axes = tuple(range(self.dim))
        forward = [self._plan(self.physical[b], self.spectral[b], axes, "FFTW_FORWARD")
                   for b in range(self.batch)]
        backward = [self._plan(self.spectral[b], self.physical[b], axes, "FFTW_BACKWARD", destroy=True)
                    for b in range(self.batch)]
        return forward, backward

    def _truncated_plans(self) -> tuple[list, list]:
        """Per field: the pencil transforms of the kept band (in place), in the order of each direction."""
        n, dim, kc = self.n, self.dim, kept_index(self.n)
        last = dim - 1
        forward, backward = [], []
        for b in range(self.batch):
            physical, spectral = self.physical[b], self.spectral[b]
            band = spectral[..., : kc + 1]                          # kept last-axis wavenumbers
            # first-axis pencils: in 3D only at kept middle-axis wavenumbers (two blocks, ±k)
            pencils = ([band] if dim == 2 else [band[:, : kc + 1]] + ([band[:, n - kc:]] if kc else []))
            rows = self._plan(physical, spectral, (last,), "FFTW_FORWARD")
            firsts = [self._plan(p, p, (0,), "FFTW_FORWARD") for p in pencils]
            middles = [self._plan(band, band, (1,), "FFTW_FORWARD")] if dim == 3 else []
            forward += [rows, *middles, *firsts]
            firsts = [self._plan(p, p, (0,), "FFTW_BACKWARD") for p in pencils]
            middles = [self._plan(band, band, (1,), "FFTW_BACKWARD")] if dim == 3 else []
            rows = self._plan(spectral, physical, (last,), "FFTW_BACKWARD", destroy=True)
            backward += [*firsts, *middles, rows]
        return forward, backward

    def forward(self) -> np.ndarray:
        """``spectral ← rfftn(physical)`` over the field axes (unnormalised); returns ``spectral``
        (truncated: exact on the kept modes only)."""
        for plan in self._forward:
            plan.execute()
        return self.spectral

    def backward(self) -> np.ndarray:
        """``physical ← n^dim · irfftn(spectral)`` (destroys ``spectral``); returns ``physical``
        (truncated: ``spectral`` must vanish outside the kept modes)."""
        for plan in self._backward:
            plan.execute()
        return self.physical
