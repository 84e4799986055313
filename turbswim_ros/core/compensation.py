"""The vorticity-compensating heuristic: steer against the turn the local vorticity gives p̂.

A swimmer's direction obeys eq. (4) of the paper,

    dp̂/dt = (1/2B) [ô − (ô·p̂) p̂] + ½ ω × p̂,

so a naive swimmer (ô = T̂) is turned off its target by the vortices it
crosses. Choosing ô so that, at p̂ = T̂, the alignment term cancels the
vorticity term, ``ô_⊥ = −B ω × T̂``, holds p̂ on T̂ wherever |B ω × T̂| ≤ 1:

    v = −g B ω × T̂,   ô = √(1 − |v|²) T̂ + v   (|v| ≤ 1),   ô = v/|v|   (|v| > 1),

the second branch being the strongest counter-turn a unit ô can give. The
gain ``g`` (``swimmers.compensation_gain``) scales the correction (``g = 1``
cancels it exactly, ``g = 0`` is naive). Like the naive swimmer it needs only
ω and T̂ at the swimmer, no learning and no velocity gradient; it is the
hand-written rival of the learnt control map, whose actions ±T̂⊥ in strong
vorticity do the same thing coarsely. 2D: ω = ω_z ẑ, so ω × T̂ = ω_z (−T_y, T_x).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["compensating_directions"]


def compensating_directions(vorticity: np.ndarray, target_direction: np.ndarray,
                            reorientation_time: float, gain: float = 1.0) -> np.ndarray:
    """Unit ô per swimmer that cancels the vorticity's turn of p̂ = T̂ (as far as a unit ô can).

    ``vorticity``: ``(count, 1)`` ω_z in 2D or ``(count, 3)`` ω in 3D; ``target_direction``:
    ``(count, dim)`` unit T̂; ``reorientation_time``: B (0: p̂ = ô at once, where no turn is to
    be compensated; ∞: ô has no effect); ``gain``: g ≥ 0. B = 0, B = ∞ or g = 0 give ô = T̂.
    """
    target = np.asarray(target_direction, dtype=np.float64)
    omega = np.asarray(vorticity, dtype=np.float64)
    count, dim = target.shape
    if omega.shape != (count, 1 if dim == 2 else 3):
        raise ValueError(f"vorticity must have shape {(count, 1 if dim == 2 else 3)}, got {omega.shape}")
    strength = float(gain) * float(reorientation_time)
    if count == 0 or strength == 0.0 or math.isinf(reorientation_time):
        return target.copy()
    if dim == 2:
        turn = omega[:, :1] * np.stack([-target[:, 1], target[:, 0]], axis=1)     # ω_z ẑ × T̂
    else:
        turn = np.cross(omega, target)
    v = -strength * turn
    size = np.linalg.norm(v, axis=1)
    inside = size <= 1.0
    along = np.sqrt(np.clip(1.0 - size * size, 0.0, None))
    out = np.where(inside[:, None], along[:, None] * target + v,
                   v / np.where(size > 0, size, 1.0)[:, None])
    return out
