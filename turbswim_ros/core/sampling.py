"""Periodic bilinear (2D) / trilinear (3D) interpolation of stacked fields.

The paper (eqs. 3–4) samples the fluid velocity and vorticity at each
swimmer's position by bi-linear (2D) or tri-linear (3D) interpolation of the
collocation-point values. :func:`interpolate` does exactly that for a generic
stack of fields ``(nf, n, ..., n)`` (velocity, vorticity, and later velocity
gradients), grid point ``i`` lying at ``x = i L / n``, on the periodic box
``[0, L)^dim``: positions are wrapped, so any real position (negative ones
too) is accepted.

The kernels are numba-compiled (``cache=True``, so worker processes do not
recompile at each start) and run serially over the swimmers unless
``threads > 1`` is asked for (numba's threads, :mod:`.row_threads`; same
arithmetic). There is no ``fastmath``: every swimmer's result is computed by
the same sequence of floating-point operations whatever the batch, so
``interpolate(f, X)[a:b] == interpolate(f, X[a:b])`` bitwise and results do not
depend on how swimmers are split into shards.

In 3D, random positions make the eight corner reads of every swimmer miss the
cache (6 fields of 128³ are 100 MB). Large batches are therefore visited in
order of their grid slab (a counting sort on the first cell index, O(count)),
which only changes the order of the work, never its arithmetic; see
``docs/swimmers.md`` and ``../shared/notes/performance.md`` for the measured
effect.
"""

from __future__ import annotations

import numba
import numpy as np

from .row_threads import RowKernel

__all__ = ["interpolate"]

# Below this many swimmers the 3D slab ordering costs more than it saves.
_SORT_THRESHOLD_3D = 2048


@numba.njit(cache=True, inline="always")
def _cell(x: float, scale: float, n: int) -> tuple[int, float]:
    """Lower grid index and fractional offset of coordinate ``x`` on an ``n``-point periodic axis.

    ``scale = n / L``. ``s = x·scale`` is reduced to ``[0, n)`` by a floor, so
    negative and far-away positions are wrapped; ``i`` is clipped back into
    range when round-off puts ``s`` exactly on ``n``. Positions already in
    the box skip the reduction (it would leave them unchanged anyway).
    """
    s = x * scale
    if s < 0.0 or s >= n:
        s = s - np.floor(s / n) * n
    i = int(s)
    frac = s - i
    if i >= n:
        i -= n
    elif i < 0:
        i += n
    return i, frac


@numba.njit(cache=True, inline="always")
def _bilinear_weights(x: float, y: float, scale: float, n: int) -> tuple:
    """Corner indices ``(i0, i1, j0, j1)`` and weights ``(w00, w01, w10, w11)`` of one point (2D)."""
    i0, fx = _cell(x, scale, n)
    j0, fy = _cell(y, scale, n)
    i1 = i0 + 1 if i0 + 1 < n else 0
    j1 = j0 + 1 if j0 + 1 < n else 0
    return (i0, i1, j0, j1, (1.0 - fx) * (1.0 - fy), (1.0 - fx) * fy, fx * (1.0 - fy), fx * fy)


@numba.njit(cache=True, inline="always")
def _trilinear_weights(x: float, y: float, z: float, scale: float, n: int) -> tuple:
    """Corner indices ``(i0, i1, j0, j1, k0, k1)`` and the eight weights ``w_abc`` of one point (3D)."""
    i0, fx = _cell(x, scale, n)
    j0, fy = _cell(y, scale, n)
    k0, fz = _cell(z, scale, n)
    i1 = i0 + 1 if i0 + 1 < n else 0
    j1 = j0 + 1 if j0 + 1 < n else 0
    k1 = k0 + 1 if k0 + 1 < n else 0
    gx, gy, gz = 1.0 - fx, 1.0 - fy, 1.0 - fz
    return (i0, i1, j0, j1, k0, k1, gx * gy * gz, gx * gy * fz, gx * fy * gz, gx * fy * fz,
            fx * gy * gz, fx * gy * fz, fx * fy * gz, fx * fy * fz)


@numba.njit(cache=True, nogil=True)
def _slab_order(positions: np.ndarray, scale: float, n: int) -> np.ndarray:
    """Swimmer indices grouped by the x slab of their cell (a stable counting sort, O(count))."""
    count = positions.shape[0]
    slab = np.empty(count, dtype=np.int64)
    start = np.zeros(n + 1, dtype=np.int64)
    for p in range(count):
        i, _ = _cell(positions[p, 0], scale, n)
        slab[p] = i
        start[i + 1] += 1
    for i in range(n):
        start[i + 1] += start[i]
    order = np.empty(count, dtype=np.int64)
    for p in range(count):
        order[start[slab[p]]] = p
        start[slab[p]] += 1
    return order


# The loops over swimmers, one function each, run serially or on numba's threads
# (:class:`.row_threads.RowKernel`): the same weights and the same sum per field, so
# both give bitwise the same numbers. The sum over the fields is written out in the
# loop (a helper holding that loop, inlined into the loop over swimmers, ran about
# twice slower). The 2D loop returns the index of the first non-finite position
# (which has no cell; its row is not read), or -1.
@numba.njit(cache=True, nogil=True)
def _bilinear(fields, positions, scale, out):
    nf, n = fields.shape[0], fields.shape[1]
    bad = positions.shape[0]
    for p in numba.prange(positions.shape[0]):
        x, y = positions[p, 0], positions[p, 1]
        if not (np.isfinite(x) and np.isfinite(y)):
            bad = min(bad, p)
            continue
        i0, i1, j0, j1, w00, w01, w10, w11 = _bilinear_weights(x, y, scale, n)
        for f in range(nf):
            out[p, f] = (w00 * fields[f, i0, j0] + w01 * fields[f, i0, j1]
                         + w10 * fields[f, i1, j0] + w11 * fields[f, i1, j1])
    return bad if bad < positions.shape[0] else -1


@numba.njit(cache=True, inline="always")
def _trilinear_point(fields, positions, p, scale, n, out):
    i0, i1, j0, j1, k0, k1, w000, w001, w010, w011, w100, w101, w110, w111 = _trilinear_weights(
        positions[p, 0], positions[p, 1], positions[p, 2], scale, n)
    for f in range(fields.shape[0]):
        out[p, f] = (w000 * fields[f, i0, j0, k0] + w001 * fields[f, i0, j0, k1]
                     + w010 * fields[f, i0, j1, k0] + w011 * fields[f, i0, j1, k1]
                     + w100 * fields[f, i1, j0, k0] + w101 * fields[f, i1, j0, k1]
                     + w110 * fields[f, i1, j1, k0] + w111 * fields[f, i1, j1, k1])


@numba.njit(cache=True, nogil=True)
def _finite_rows(positions):
    """Index of the first row with a non-finite coordinate, or -1."""
    for p in range(positions.shape[0]):
        for k in range(positions.shape[1]):
            if not np.isfinite(positions[p, k]):
                return p
    return -1


@numba.njit(cache=True, nogil=True)
def _trilinear(fields, positions, order, scale, out):
    n = fields.shape[1]
    for q in numba.prange(order.shape[0]):
        _trilinear_point(fields, positions, order[q], scale, n, out)


BILINEAR, TRILINEAR = RowKernel(_bilinear), RowKernel(_trilinear)


def interpolate(fields: np.ndarray, positions: np.ndarray, length: float, *,
                threads: int = 1) -> np.ndarray:
    """Sample a stack of periodic fields at arbitrary positions, bi/trilinearly.

    ``fields``: float64 ``(nf, n, n)`` (2D) or ``(nf, n, n, n)`` (3D), axis
    order ``(x, y[, z])``, value ``i`` at ``x = i·length/n``; ``positions``:
    ``(count, dim)``, anywhere (wrapped onto the torus). Returns
    ``(count, nf)``: row ``p`` holds every field at swimmer ``p``.
    The result is exact at grid points and for fields linear within a cell,
    and bitwise independent of how positions are batched.

    ``threads > 1`` spreads the swimmers over that many of numba's threads
    (same numbers bitwise, :mod:`.row_threads`): faster on idle cores, but
    several times slower when another core is busy (measured 8–16 ms against
    1.1 ms serial, 2D, 30,000 swimmers). The default is serial, because
    shards running as separate processes already share the cores
    (``run.swimmer_threads``).
    """
    fields = np.ascontiguousarray(fields, dtype=np.float64)
    positions = np.ascontiguousarray(positions, dtype=np.float64)
    dim = fields.ndim - 1
    if dim not in (2, 3) or len(set(fields.shape[1:])) != 1:
        raise ValueError(f"fields must have shape (nf, n, n) or (nf, n, n, n), got {fields.shape}")
    if positions.ndim != 2 or positions.shape[1] != dim:
        raise ValueError(f"positions must have shape (count, {dim}) for {dim}D fields, "
                         f"got {positions.shape}")
    if not (np.isfinite(length) and length > 0):
        raise ValueError(f"length must be positive and finite, got {length}")
    out = np.empty((positions.shape[0], fields.shape[0]), dtype=np.float64)
    scale = fields.shape[1] / float(length)
    if dim == 2:
        bad = BILINEAR(threads, fields, positions, scale, out)
    else:
        bad = _finite_rows(positions)
        if bad < 0:
            if positions.shape[0] >= _SORT_THRESHOLD_3D:
                order = _slab_order(positions, scale, fields.shape[1])
            else:
                order = np.arange(positions.shape[0], dtype=np.int64)
            TRILINEAR(threads, fields, positions, order, scale, out)
    if bad >= 0:
        raise ValueError(f"positions must be finite (a NaN or inf position has no grid cell): "
                         f"row {bad} is {positions[bad].tolist()}")
    return out
