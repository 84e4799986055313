"""Geometry of the periodic box: wrapping, minimum-image separations, unit vectors.

The flow lives on the torus ``[0, L)^dim`` (periodic boundary conditions), so
a swimmer and its target have infinitely many separations, one per periodic
image. Following the usual *minimum-image convention* of periodic
simulations, the separation of ``b`` from ``a`` is the shortest of them: each
Cartesian component is reduced to ``[−L/2, L/2)``. The torus distance is the
Euclidean norm of that vector, and ``T̂`` (the paper's unit vector from the
swimmer to its target) is its direction. A component exactly ``L/2`` apart is
mapped to ``−L/2`` (half-open interval), so the choice is deterministic.

Implementation. The scalar rules live in small numba functions
(:func:`wrap_one`, :func:`minimum_image_one`, :func:`separation_one`) that
the swimmer kernels (:mod:`.swimmers`, :mod:`.shard`) inline into their own
loops; the public array functions below are thin loops over the same
functions, so a position wrapped inside a fused kernel is bitwise the
position :func:`wrap` returns. No ``fastmath``: a swimmer's numbers never
depend on the batch it is computed in. The norm adds the squared components
in axis order, ``(d₀² + d₁²) + d₂²``, as ``numpy.linalg.norm`` does.
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["wrap", "minimum_image", "torus_separation", "torus_distance", "unit",
           "wrap_one", "minimum_image_one", "separation_one", "dimension_tag"]


def dimension_tag(dim: int) -> tuple[int, ...]:
    """``(0,) * dim``: the argument by which the swimmer kernels are compiled once per dimension.

    A tuple's length is part of its numba type, so a kernel that branches on
    ``len(dims) == 2`` gets one compiled version for 2D and one for 3D, each
    without the other's code (a runtime test on ``shape[1]`` keeps both in
    one loop, and the unused branch measurably slows the 2D loop down).
    """
    if dim not in (2, 3):
        raise ValueError(f"dim must be 2 or 3, got {dim}")
    return (0,) * dim


@numba.njit(cache=True, inline="always")
def wrap_one(x: float, length: float) -> float:
    """``x`` mapped into ``[0, length)``: ``x mod length`` (sign of the divisor), never ``length``.

    A value already strictly inside is returned as is (the modulo would not
    change it); the modulo can round a tiny negative value up to exactly
    ``length``, which becomes 0 so the result is always strictly inside.
    """
    if 0.0 < x < length:
        return x
    wrapped = x % length
    return 0.0 if wrapped >= length else wrapped


@numba.njit(cache=True, inline="always")
def minimum_image_one(d: float, length: float) -> float:
    """The periodic image of one separation component in ``[−L/2, L/2)``.

    ``d − L·floor(d/L + 1/2)``, corrected where round-off lands a hair outside
    the half-open interval. For ``|d| < L`` (any two points of the box) that
    is ``d``, ``d − L`` or ``d + L`` exactly as written, so this common case
    is decided by comparisons alone (same numbers, no division), and written
    without branches: ``d − L·[d ≥ L/2] + L·[d < −L/2]`` (a bracket is 1.0 or
    0.0, so the result is bitwise one of the three). Which image is nearest
    is random from swimmer to swimmer, so a branch here is mispredicted about
    half the time; the branch-free form made the swimmers' sense pass ≈ 3×
    faster (``docs/swimmers.md``, performance).
    """
    half = 0.5 * length
    if -length < d < length:  # taken for every pair of points in the box: well predicted
        return (d - length * (d >= half)) + length * (d < -half)
    image = d - length * np.floor(d / length + 0.5)
    if image >= half:
        image -= length
    if image < -half:
        image += length
    return image


@numba.njit(cache=True, inline="always")
def separation_one(a: np.ndarray, b: np.ndarray, i: int, length: float,
                   dims: tuple) -> tuple[float, float, float, float]:
    """Minimum-image vector from ``a[i]`` to ``b[i]`` and its norm: ``(d₀, d₁, d₂, |d|)``.

    Rows of 2 or 3 components by ``dims`` (:func:`dimension_tag`; ``d₂ = 0``
    in 2D); the result is returned as scalars so the kernels that inline it
    keep everything in registers. The dimension is a compile-time constant:
    a run-time test on ``a.shape[1]`` here kept LLVM from turning the
    branch-free :func:`minimum_image_one` into selects (measured 7× slower).
    """
    d0 = minimum_image_one(b[i, 0] - a[i, 0], length)
    d1 = minimum_image_one(b[i, 1] - a[i, 1], length)
    if len(dims) == 2:
        return d0, d1, 0.0, math.sqrt(d0 * d0 + d1 * d1)
    d2 = minimum_image_one(b[i, 2] - a[i, 2], length)
    return d0, d1, d2, math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)


@numba.njit(cache=True, nogil=True)
def _wrap_kernel(x: np.ndarray, length: float, out: np.ndarray) -> None:
    for i in range(x.shape[0]):
        out[i] = wrap_one(x[i], length)


@numba.njit(cache=True, nogil=True)
def _minimum_image_kernel(d: np.ndarray, length: float, out: np.ndarray) -> None:
    for i in range(d.shape[0]):
        out[i] = minimum_image_one(d[i], length)


@numba.njit(cache=True, nogil=True)
def _separation_kernel(a: np.ndarray, b: np.ndarray, length: float, separation: np.ndarray,
                       distance: np.ndarray, dims: tuple) -> None:
    for i in range(a.shape[0]):
        d0, d1, d2, distance[i] = separation_one(a, b, i, length, dims)
        separation[i, 0] = d0
        separation[i, 1] = d1
        if len(dims) == 3:
            separation[i, 2] = d2


@numba.njit(cache=True, nogil=True)
def _unit_kernel(v: np.ndarray, fallback: np.ndarray, use_fallback: bool, out: np.ndarray) -> None:
    for i in range(v.shape[0]):
        norm2 = 0.0
        for k in range(v.shape[1]):
            norm2 += v[i, k] * v[i, k]
        norm = math.sqrt(norm2)
        inverse = 1.0 / norm if norm > 0.0 else 1.0
        for k in range(v.shape[1]):
            if norm > 0.0 or not use_fallback:
                out[i, k] = v[i, k] * inverse
            else:
                out[i, k] = fallback[i, k]


def _flat(x: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(x, dtype=np.float64).reshape(-1)


def wrap(x: np.ndarray, length: float) -> np.ndarray:
    """Positions mapped into the box ``[0, length)``, componentwise (any shape)."""
    x = np.asarray(x, dtype=np.float64)
    out = np.empty(x.shape)
    _wrap_kernel(_flat(x), float(length), out.reshape(-1))
    return out


def minimum_image(d: np.ndarray, length: float) -> np.ndarray:
    """The periodic image of separation ``d`` with every component in ``[−L/2, L/2)`` (any shape)."""
    d = np.asarray(d, dtype=np.float64)
    out = np.empty(d.shape)
    _minimum_image_kernel(_flat(d), float(length), out.reshape(-1))
    return out


def _rows(x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    return np.ascontiguousarray(x.reshape(-1, x.shape[-1]) if x.ndim else x.reshape(1, 1))


def _separation(a: np.ndarray, b: np.ndarray, length: float) -> tuple[np.ndarray, np.ndarray, tuple]:
    a, b = np.broadcast_arrays(np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64))
    shape = a.shape
    if not shape or shape[-1] not in (2, 3):
        raise ValueError(f"points must have 2 or 3 components (last axis), got shape {shape}")
    ra, rb = _rows(a), _rows(b)
    separation = np.empty(ra.shape)
    distance = np.empty(ra.shape[0])
    _separation_kernel(ra, rb, float(length), separation, distance, dimension_tag(ra.shape[1]))
    return separation, distance, shape


def torus_separation(a: np.ndarray, b: np.ndarray, length: float) -> np.ndarray:
    """Minimum-image vector from ``a`` to ``b`` (``(count, dim)``)."""
    separation, _, shape = _separation(a, b, length)
    return separation.reshape(shape)


def torus_distance(a: np.ndarray, b: np.ndarray, length: float) -> np.ndarray:
    """Minimum-image (torus) distance between rows of ``a`` and ``b``: shape ``(count,)``."""
    _, distance, shape = _separation(a, b, length)
    return distance.reshape(shape[:-1])


def unit(v: np.ndarray, fallback: np.ndarray | None = None) -> np.ndarray:
    """Rows of ``v`` divided by their norms.

    A zero row has no direction: it becomes ``fallback`` (a vector broadcast
    to the rows, or rows of the same shape) or, without one, stays zero.
    Nothing is divided by zero and no warning is raised. The row is multiplied
    by ``1/|v|`` (one division per row), as the sensing kernel forms T̂.
    """
    v = np.asarray(v, dtype=np.float64)
    rows = _rows(v)
    out = np.empty(rows.shape)
    if fallback is None:
        _unit_kernel(rows, rows, False, out)
    else:
        fb = _rows(np.broadcast_to(np.asarray(fallback, dtype=np.float64), v.shape))
        _unit_kernel(rows, fb, True, out)
    return out.reshape(v.shape)
