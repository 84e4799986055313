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
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm

__all__ = ["surfing_directions"]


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
    propagator = expm(float(horizon) * gradient)                  # (count, dim, dim), batched
    pulled = np.einsum("nji,nj->ni", propagator, target)           # exp(τA)ᵀ T̂
    norm = np.linalg.norm(pulled, axis=1)
    out = np.where(norm[:, None] > 0, pulled / np.where(norm > 0, norm, 1.0)[:, None], target)
    return out
