"""Spaces of the environments: the dimensionless observation vector and the two action types.

One sub-environment's observation is a flat float32 vector (so any RL library
takes it as it is), the blocks in this order (:class:`ObservationLayout`):

======================  =====================  ======================================
block                   entries (2D / 3D)      meaning
======================  =====================  ======================================
``velocity``            2 / 3                  u(X)/u_rms
``vorticity``           1 / 3                  ω(X)/ω_rms
``velocity_gradient``   4 / 9 (optional)       ∂u_i/∂x_j · τ_Ω, row-major (i·dim + j)
``direction``           2 / 3                  p̂, the swimming direction
``target_direction``    2 / 3                  T̂, minimum-image direction to the target
``target_distance``     1                      minimum-image |X^T − X| / L, in [0, √dim/2]
``state``               12 / 13                the paper's discrete state, one-hot
======================  =====================  ======================================

The discrete state is one-hot inside the vector rather than a ``Dict`` entry:
a flat Box is what vectorised RL code batches without wrappers; its index is
``argmax`` of the last block (and ``info`` does not repeat it).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from gymnasium import spaces

from ..core.geometry import unit
from .live import Sensed

UNBOUNDED = ("velocity", "vorticity", "velocity_gradient")


@dataclass(frozen=True)
class ObservationLayout:
    """Where each block sits in the observation vector, and the space it spans."""

    dim: int
    num_states: int
    gradient: bool
    blocks: dict[str, slice] = field(init=False)

    def __post_init__(self) -> None:
        widths = {"velocity": self.dim, "vorticity": 1 if self.dim == 2 else 3}
        if self.gradient:
            widths["velocity_gradient"] = self.dim * self.dim
        widths.update(direction=self.dim, target_direction=self.dim, target_distance=1,
                      state=self.num_states)
        blocks, start = {}, 0
        for name, width in widths.items():
            blocks[name] = slice(start, start + width)
            start += width
        object.__setattr__(self, "blocks", blocks)

    @property
    def size(self) -> int:
        return max(b.stop for b in self.blocks.values())

    def space(self) -> spaces.Box:
        """The Box of one observation: unbounded flow blocks, unit vectors in [−1, 1], the distance
        in [0, 1] (its largest value is √dim/2 < 1), the one-hot state in [0, 1]."""
        low = np.full(self.size, -np.inf, dtype=np.float32)
        high = np.full(self.size, np.inf, dtype=np.float32)
        for name in ("direction", "target_direction"):
            low[self.blocks[name]], high[self.blocks[name]] = -1.0, 1.0
        for name in ("target_distance", "state"):
            low[self.blocks[name]], high[self.blocks[name]] = 0.0, 1.0
        return spaces.Box(low, high, dtype=np.float32)

    def build(self, sensed: Sensed, *, u_rms: float, omega_rms: float, length: float) -> np.ndarray:
        """The observations ``(count, size)`` float32 of :class:`~.live.Sensed` masters."""
        count = len(sensed.distance)
        out = np.zeros((count, self.size), dtype=np.float32)
        b = self.blocks
        out[:, b["velocity"]] = sensed.velocity / u_rms
        out[:, b["vorticity"]] = sensed.vorticity / omega_rms
        if self.gradient:
            out[:, b["velocity_gradient"]] = sensed.velocity_gradient.reshape(count, -1) / omega_rms
        out[:, b["direction"]] = sensed.direction
        out[:, b["target_direction"]] = sensed.target_direction
        out[:, b["target_distance"]] = (sensed.distance / length)[:, None]
        out[np.arange(count), b["state"].start + sensed.state] = 1.0
        return out


def action_space(action_type: str, dim: int, num_actions: int) -> spaces.Space:
    """One swimmer's action space: ``Discrete(num_actions)`` or a ``Box`` in [−1, 1]^dim."""
    if action_type == "discrete":
        return spaces.Discrete(num_actions)
    return spaces.Box(-1.0, 1.0, (dim,), dtype=np.float32)


def control_of(actions: np.ndarray, action_type: str, count: int, dim: int, num_actions: int,
               target_direction: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """The engine's answer ``(actions, directions)`` for a batch of agent actions.

    Discrete: one action per swimmer in ``[0, num_actions)``. Continuous: rows
    of ``(count, dim)`` normalised to unit ô; a zero row means ô = T̂ (bitwise
    the naive direction). Anything else is refused with the expected shape.
    """
    if action_type == "discrete":
        a = np.asarray(actions)
        if a.shape != (count,) or not np.issubdtype(a.dtype, np.integer) or (
                count and (a.min() < 0 or a.max() >= num_actions)):
            raise ValueError(f"actions must be {count} integers in [0, {num_actions}), got "
                             f"{a.dtype} {a.shape}")
        return a.astype(np.int64), None
    v = np.asarray(actions, dtype=np.float64)
    if v.shape != (count, dim) or not np.isfinite(v).all():
        raise ValueError(f"actions must be finite directions of shape {(count, dim)}, got {v.shape}")
    return np.full(count, -1, dtype=np.int64), unit(v, fallback=target_direction)
