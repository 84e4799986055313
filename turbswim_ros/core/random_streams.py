"""Counter-based random numbers for swimmers, keyed by (seed, stream, id, step, index).

A swimmer's random draws (its release geometry, its ε-greedy exploration)
must not depend on how swimmers are split into shards, on the order in which
shards are served, or on how many other swimmers exist. A sequential
generator cannot give that; a counter-based one can (Salmon et al., "Parallel
random numbers: as easy as 1, 2, 3", SC 2011): every number is a pure
function of its key,

    u = hash(seed, stream, swimmer_id, step, index) / 2^64  ∈ [0, 1).

The hash absorbs the five 64-bit words one at a time, each followed by the
SplitMix64 finaliser (Steele, Lea & Flood, "Fast splittable pseudorandom
number generators", OOPSLA 2014; the ``mix64`` variant of Stafford), a
bijection of 64-bit words with full avalanche. For a fixed prefix of the key,
distinct values of the next word give distinct states, so no two keys that
differ in one word collide. The hash is a numba loop over swimmers in
``uint64`` arithmetic (wrapping multiplication), with no state anywhere.

Streams. ``stream`` names one purpose, and populations are kept apart by
using a different stream for each (see :func:`stream_key`); the constants
below are the purposes. ``step`` may be negative (e.g. ``-1`` for the draws
made before the first step); it is reduced modulo 2^64 like ``seed``.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["RELEASE", "EXPLORATION", "draw_state", "step_word", "stream_key", "stream_prefix", "uniform_at",
           "uniforms", "unit_vectors"]

#: Release geometry: target position, placement direction, initial p̂.
RELEASE = 1
#: ε-greedy exploration: whether to explore, and which action.
EXPLORATION = 2

_MASK = (1 << 64) - 1
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31, _S11 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11)
_TWO_M53 = 2.0 ** -53


def stream_key(purpose: int, population: int) -> int:
    """The stream of one purpose for one population (``purpose·256 + population``)."""
    if not (0 <= population < 256 and purpose >= 0):
        raise ValueError(f"purpose must be >= 0 and population in [0, 256), "
                         f"got purpose={purpose}, population={population}")
    return int(purpose) * 256 + int(population)


# The hash in numba: every operand is uint64 (the constants above are frozen
# as uint64 globals), so products wrap modulo 2^64 exactly like numpy's.
@numba.njit(cache=True, inline="always")
def _mix(z):
    """SplitMix64 finaliser: a bijective 64-bit mixer."""
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@numba.njit(cache=True, inline="always")
def _absorb(state, word):
    return _mix((state ^ word) + _GOLDEN)


@numba.njit(cache=True, inline="always")
def draw_state(prefix, swimmer_id, step_key):
    """The hash state of one swimmer at one step, from :func:`stream_prefix` and :func:`step_word`."""
    return _absorb(_absorb(prefix, swimmer_id), step_key)


@numba.njit(cache=True, inline="always")
def uniform_at(state, k):
    """The ``k``-th uniform of a :func:`draw_state`: ``(absorb(state, k) >> 11) · 2^-53``."""
    return np.float64(_absorb(state, np.uint64(k)) >> _S11) * _TWO_M53


@numba.njit(cache=True, nogil=True)
def _uniforms_kernel(prefix, ids, step_key, out):
    """``out[i, k] = uniform_at(draw_state(prefix, id_i, step), k)``."""
    for i in range(ids.shape[0]):
        state = draw_state(prefix, ids[i], step_key)
        for k in range(out.shape[1]):
            out[i, k] = uniform_at(state, k)


def _word(value: int) -> np.uint64:
    return np.uint64(int(value) & _MASK)


def _ids_as_words(swimmer_ids: np.ndarray) -> np.ndarray:
    ids = np.asarray(swimmer_ids)
    if ids.ndim != 1:
        raise ValueError(f"swimmer_ids must be one-dimensional, got shape {ids.shape}")
    if ids.dtype == np.uint64:
        return np.ascontiguousarray(ids)
    if ids.size and not np.issubdtype(ids.dtype, np.integer):
        raise ValueError(f"swimmer_ids must be integers, got dtype {ids.dtype}")
    if ids.size and ids.min() < 0:
        raise ValueError("swimmer ids must be non-negative")
    return ids.astype(np.uint64)


@numba.njit(cache=True, nogil=True)
def _prefix(seed_word, stream_word):
    """The hash state after absorbing ``seed`` and ``stream`` (the same for every swimmer)."""
    return _absorb(_mix(seed_word + _GOLDEN), stream_word)


def stream_prefix(seed: int, stream: int) -> np.uint64:
    """The hash state after ``seed`` and ``stream``: what a kernel drawing in one stream starts from."""
    return np.uint64(_prefix(_word(seed), _word(stream)))


def step_word(step: int) -> np.uint64:
    """``step`` as the hash absorbs it (modulo 2^64, so ``-1`` is allowed)."""
    return _word(step)


def uniforms(seed: int, stream: int, swimmer_ids: np.ndarray, step: int, count: int) -> np.ndarray:
    """``count`` uniform numbers in ``[0, 1)`` per swimmer: shape ``(len(swimmer_ids), count)``.

    Entry ``[i, k]`` depends only on ``(seed, stream, swimmer_ids[i], step, k)``,
    with 53 random bits (the resolution of a float64 in [0, 1)).
    """
    if count < 0:
        raise ValueError(f"count must be >= 0, got {count}")
    ids = _ids_as_words(swimmer_ids)
    out = np.empty((ids.shape[0], int(count)), dtype=np.float64)
    _uniforms_kernel(stream_prefix(seed, stream), ids, step_word(step), out)
    return out


def unit_vectors(u: np.ndarray, dim: int) -> np.ndarray:
    """Unit vectors uniform on the circle (``dim=2``) or sphere (``dim=3``) from uniforms.

    2D uses one column, ``φ = 2π u₀``; 3D uses two, Archimedes' hat-box
    theorem: ``z = 1 − 2u₀`` is uniform on ``[−1, 1]`` for a uniform point on
    the sphere, with azimuth ``φ = 2π u₁``. Further columns are ignored.
    """
    u = np.asarray(u, dtype=np.float64)
    needed = {2: 1, 3: 2}.get(dim)
    if needed is None:
        raise ValueError(f"dim must be 2 or 3, got {dim}")
    if u.ndim != 2 or u.shape[1] < needed:
        raise ValueError(f"unit_vectors in {dim}D needs (count, >= {needed}) uniforms, got {u.shape}")
    if dim == 2:
        phi = 2.0 * np.pi * u[:, 0]
        return np.stack([np.cos(phi), np.sin(phi)], axis=1)
    z = 1.0 - 2.0 * u[:, 0]
    rho = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    phi = 2.0 * np.pi * u[:, 1]
    return np.stack([rho * np.cos(phi), rho * np.sin(phi), z], axis=1)
