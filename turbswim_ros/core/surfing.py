"""The surfing strategy: swim where the local flow will carry you toward the target.

Monthiller, Loisy, Koehl, Favier, Eloy, "Surfing on turbulence: a strategy
for planktonic navigation", PRL 129, 064502 (2022): with the local velocity
gradient ``A_ij = ∂u_i/∂x_j`` held fixed over a horizon ``τ``, the swimming
direction that maximises the displacement toward the target after ``τ`` is

    ô ∝ exp(τ A)ᵀ T̂,

the target direction pulled back through the linearised flow map. ``τ → 0``
gives the naive ô = T̂. Here ``τ`` is a parameter in units of τ_Ω
(``swimmers.surfing_time``), and ô is recomputed at every iteration from
the gradient sampled at the swimmer (:meth:`~.flow.Flow.sample_velocity_gradient`).

The exponentials of all swimmers' ``τA`` are taken at once (:func:`batched_expm`:
scaling and squaring with a degree-18 Taylor polynomial, batched matrix products,
2D and 3D alike): ``scipy.linalg.expm`` on a stack of 2,000 small matrices
cost ≈ 280 ms on a busy 2-core machine, most of a surfing iteration; this costs
13–19 ms there and agrees with it to ≈ 10⁻¹² of the largest entry.
"""

from __future__ import annotations

import numpy as np
__all__ = ["batched_expm", "surfing_directions"]

_TAYLOR_DEGREE = 18          # ‖X‖₁ ≤ 1/2 after scaling: remainder ≤ 0.5¹⁹/19! ≈ 2·10⁻²³
_SCALED_NORM = 0.5


def batched_expm(matrices: np.ndarray) -> np.ndarray:
    """exp(M) of every matrix of a stack ``(count, d, d)`` (any d), vectorised over the stack.

    Each matrix is scaled by 2^−s with s the smallest integer making its
    1-norm ≤ 1/2, its exponential summed as a Taylor polynomial (Horner form,
    terms far below double precision), then squared s times; matrices of one
    stack need different s, so the squarings are applied where still due.
    """
    m = np.asarray(matrices, dtype=np.float64)
    if m.ndim != 3 or m.shape[1] != m.shape[2]:
        raise ValueError(f"matrices must have shape (count, d, d), got {m.shape}")
    count, dim = m.shape[0], m.shape[1]
    if count == 0:
        return np.zeros_like(m)
    norm = np.abs(m).sum(axis=1).max(axis=1)                       # induced 1-norm per matrix
    if not np.isfinite(norm).all():
        raise ValueError("matrices hold non-finite values")
    squarings = np.maximum(0, np.ceil(np.log2(np.maximum(norm, 1e-300) / _SCALED_NORM))).astype(np.int64)
    x = m * np.exp2(-squarings.astype(np.float64))[:, None, None]
    identity = np.broadcast_to(np.eye(dim), m.shape)
    out = identity + x / _TAYLOR_DEGREE
    for k in range(_TAYLOR_DEGREE - 1, 0, -1):                     # I + X/1 (I + X/2 (I + ...))
        out = identity + np.matmul(x, out) / k
    for k in range(int(squarings.max())):
        due = squarings > k
        out[due] = np.matmul(out[due], out[due])
    return out


def surfing_directions(gradient: np.ndarray, target_direction: np.ndarray, horizon: float) -> np.ndarray:
    """Unit ô = exp(τA)ᵀT̂ / |exp(τA)ᵀT̂| per swimmer.

    ``gradient``: ``(count, dim, dim)`` with ``gradient[:, i, j] = ∂u_i/∂x_j``;
    ``target_direction``: ``(count, dim)`` unit T̂; ``horizon``: τ (time units
    of the flow; 0 gives T̂ itself). A zero result (not expected: exp is invertible)
    falls back to T̂.
    """
    gradient = np.asarray(gradient, dtype=np.float64)
    target = np.asarray(target_direction, dtype=np.float64)
    count, dim = target.shape
    if gradient.shape != (count, dim, dim):
        raise ValueError(f"gradient must have shape {(count, dim, dim)}, got {gradient.shape}")
    if count == 0:
        return np.zeros((0, dim))
    if horizon == 0:                     # exp(0) = I: ô = T̂ exactly (bitwise the naive controller)
        return target.copy()
    propagator = batched_expm(float(horizon) * gradient)          # (count, dim, dim)
    pulled = np.einsum("nji,nj->ni", propagator, target)           # exp(τA)ᵀ T̂
    norm = np.linalg.norm(pulled, axis=1)
    out = np.where(norm[:, None] > 0, pulled / np.where(norm > 0, norm, 1.0)[:, None], target)
    return out
