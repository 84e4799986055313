"""Geometry of the periodic box: wrapping, minimum-image separations, unit vectors.

The flow lives on the torus ``[0, L)^dim`` (periodic boundary conditions), so
a swimmer and its target have infinitely many separations, one per periodic
image. Following the usual *minimum-image convention* of periodic
simulations, the separation of ``b`` from ``a`` is the shortest of them: each
Cartesian component is reduced to ``[−L/2, L/2)``. The torus distance is the
Euclidean norm of that vector, and ``T̂`` (the paper's unit vector from the
swimmer to its target) is its direction. A component exactly ``L/2`` apart is
mapped to ``−L/2`` (half-open interval), so the choice is deterministic.
"""

from __future__ import annotations

import numpy as np

__all__ = ["wrap", "minimum_image", "torus_separation", "torus_distance", "unit"]


def wrap(x: np.ndarray, length: float) -> np.ndarray:
    """Positions mapped into the box ``[0, length)``, componentwise.

    ``np.mod`` can round a tiny negative value up to exactly ``length``;
    such values are set to 0 so the result is always strictly inside.
    """
    x = np.asarray(x, dtype=np.float64)
    wrapped = np.mod(x, length)
    return np.where(wrapped >= length, 0.0, wrapped)


def minimum_image(d: np.ndarray, length: float) -> np.ndarray:
    """The periodic image of separation ``d`` with every component in ``[−L/2, L/2)``."""
    d = np.asarray(d, dtype=np.float64)
    half = 0.5 * length
    image = d - length * np.floor(d / length + 0.5)
    # Round-off in the line above can land a hair outside the half-open interval.
    image = np.where(image >= half, image - length, image)
    return np.where(image < -half, image + length, image)


def torus_separation(a: np.ndarray, b: np.ndarray, length: float) -> np.ndarray:
    """Minimum-image vector from ``a`` to ``b`` (``(count, dim)``)."""
    return minimum_image(np.asarray(b, dtype=np.float64) - np.asarray(a, dtype=np.float64), length)


def torus_distance(a: np.ndarray, b: np.ndarray, length: float) -> np.ndarray:
    """Minimum-image (torus) distance between rows of ``a`` and ``b``: shape ``(count,)``."""
    return np.linalg.norm(torus_separation(a, b, length), axis=-1)


def unit(v: np.ndarray, fallback: np.ndarray | None = None) -> np.ndarray:
    """Rows of ``v`` divided by their norms.

    A zero row has no direction: it becomes ``fallback`` (a vector broadcast
    to the rows, or rows of the same shape) or, without one, stays zero.
    Nothing is divided by zero and no warning is raised.
    """
    v = np.asarray(v, dtype=np.float64)
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    positive = norm > 0.0
    result = v / np.where(positive, norm, 1.0)
    if fallback is None:
        return result
    return np.where(positive, result, np.broadcast_to(np.asarray(fallback, dtype=np.float64), v.shape))
