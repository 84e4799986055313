"""Discrete states and actions of the swimmers, one interface for 2D and 3D.

A :class:`StateSpace` turns what a swimmer senses (the vorticity at its
position, its swimming direction p̂, the direction T̂ to its target) into one
of ``num_states`` integers, and turns an action index into a control
direction ô. Action 0 is always the naive one, ô = T̂.

2D (the paper's Fig. 1 caption): 3 vorticity states × 4 direction states.
S_ω compares ω with ±ω₀; S_θ bins the signed angle θ from T̂ to p̂
(counter-clockwise positive) into the caption's ranges. State index
``4·S_ω + S_θ``; actions ``{T̂, −T̂, T̂⊥, −T̂⊥}`` with T̂⊥ = T̂ turned by +π/2.

3D (the paper's appendix): the triad ``{T̂, T̂×ω̂, T̂⊥}`` and 13 states, one
for weak vorticity and 6 direction states in each of two |ω| bands, with 6
actions ``{±T̂, ±T̂×ω̂, ±T̂⊥}``. The figure that defines the 13 states is
missing from the paper; the definition used here, and the handling of the
ill-defined triad, are written down in ``docs/swimmers.md``.

Angle bins are decided by exact comparisons of the components (e.g. θ < π/4
⇔ cos θ > |sin θ|), so a direction on a bin boundary is binned by the
caption's inclusive/exclusive rule without rounding π.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from .params import Parameter, resolve

__all__ = [
    "StateSpace", "StateSpace2D", "StateSpace3D", "state_space", "parameters",
    "PARAMETERS_2D", "PARAMETERS_3D", "orthonormal_triad",
]

PARAMETERS_2D = (
    Parameter("omega0_ratio", 1.0, "ω₀/ω_rms, the vorticity cut-off of S_ω (paper's table: 1)",
              low=0.0),
)
PARAMETERS_3D = (
    Parameter("omega0_ratio", 1.0 / 3.0, "ω₀/ω_rms: below it one weak-vorticity state "
              "(paper's appendix: 1/3)", low=0.0),
    Parameter("omega1_ratio", 1.0, "ω₁/ω_rms: the cut between the moderate and strong "
              "vorticity bands (paper's appendix: 1)", low=0.0),
)

# Tolerance on sin(angle between T̂ and ω) below which the 3D triad is ill-defined.
_PARALLEL_TOLERANCE = 1e-10


def parameters(dim: int) -> tuple[Parameter, ...]:
    """The parameter declarations of the state space of dimension ``dim``."""
    if dim == 2:
        return PARAMETERS_2D
    if dim == 3:
        return PARAMETERS_3D
    raise ValueError(f"dim must be 2 or 3, got {dim}")


def _quadrant(along: np.ndarray, across: np.ndarray) -> np.ndarray:
    """Bin the angle ψ = atan2(across, along) into the caption's four ranges.

    0: [−π/4, π/4), 1: [π/4, 3π/4), 2: [−3π/4, −π/4), 3: [3π/4, 5π/4);
    decided by exact comparisons of ``along`` (cos ψ) and ``across`` (sin ψ).
    """
    return np.select(
        [(along > 0) & (-along <= across) & (across < along),
         (across > 0) & (-across < along) & (along <= across),
         (across < 0) & (across <= along) & (along < -across)],
        [0, 1, 2], default=3).astype(np.int64)


def _check_rows(name: str, array: np.ndarray, count: int, width: int) -> np.ndarray:
    array = np.asarray(array, dtype=np.float64)
    if array.shape != (count, width):
        raise ValueError(f"{name} must have shape {(count, width)}, got {array.shape}")
    return array


class StateSpace(ABC):
    """States and actions of one dimension: ``classify`` senses, ``control_direction`` acts."""

    dim: int
    n_omega: int
    num_states: int
    num_actions: int
    state_labels: list[str]
    action_labels: list[str]
    naive_action: int = 0

    @abstractmethod
    def classify(self, vorticity: np.ndarray, direction: np.ndarray,
                 target_direction: np.ndarray, omega_rms: float) -> np.ndarray:
        """State index ``(count,)`` int64 from ω ``(count, n_omega)``, p̂ and T̂ ``(count, dim)``."""

    @abstractmethod
    def control_direction(self, action: np.ndarray, target_direction: np.ndarray,
                          vorticity: np.ndarray) -> np.ndarray:
        """Unit control directions ô ``(count, dim)`` of the actions ``(count,)``."""

    def _inputs(self, vorticity: np.ndarray, vectors: dict[str, np.ndarray]) -> tuple:
        vorticity = np.asarray(vorticity, dtype=np.float64)
        if vorticity.ndim != 2 or vorticity.shape[1] != self.n_omega:
            raise ValueError(f"vorticity must have shape (count, {self.n_omega}) in {self.dim}D, "
                             f"got {vorticity.shape}")
        count = vorticity.shape[0]
        return (vorticity,) + tuple(_check_rows(k, v, count, self.dim) for k, v in vectors.items())

    def _actions(self, action: np.ndarray, count: int) -> np.ndarray:
        action = np.asarray(action)
        if action.shape != (count,) or (count and (action.min() < 0 or action.max() >= self.num_actions)):
            raise ValueError(f"actions must be {count} integers in [0, {self.num_actions})")
        return action.astype(np.int64)


class StateSpace2D(StateSpace):
    """The paper's 12 states (3 S_ω × 4 S_θ) and 4 actions ``{T̂, −T̂, T̂⊥, −T̂⊥}``."""

    dim, n_omega, num_states, num_actions = 2, 1, 12, 4
    OMEGA_LABELS = ("ω>ω0", "|ω|≤ω0", "ω<-ω0")
    THETA_LABELS = ("θ∈[-π/4,π/4)", "θ∈[π/4,3π/4)", "θ∈[-3π/4,-π/4)", "θ∈[3π/4,5π/4)")

    def __init__(self, omega0_ratio: float = 1.0) -> None:
        self.params = resolve(PARAMETERS_2D, {"omega0_ratio": omega0_ratio}, section="states")
        self.omega0_ratio = self.params.omega0_ratio
        self.state_labels = [f"{w} {t}" for w in self.OMEGA_LABELS for t in self.THETA_LABELS]
        self.action_labels = ["T", "-T", "T_perp", "-T_perp"]

    def classify(self, vorticity: np.ndarray, direction: np.ndarray,
                 target_direction: np.ndarray, omega_rms: float) -> np.ndarray:
        """``4·S_ω + S_θ``: S_ω = 0 (ω > ω₀), 1 (−ω₀ ≤ ω ≤ ω₀), 2 (ω < −ω₀); S_θ as in the caption."""
        w, p, t = self._inputs(vorticity, {"direction": direction, "target_direction": target_direction})
        omega0 = self.omega0_ratio * omega_rms
        omega = w[:, 0]
        s_omega = np.where(omega > omega0, 0, np.where(omega < -omega0, 2, 1))
        cos_theta = t[:, 0] * p[:, 0] + t[:, 1] * p[:, 1]
        sin_theta = t[:, 0] * p[:, 1] - t[:, 1] * p[:, 0]
        return (4 * s_omega + _quadrant(cos_theta, sin_theta)).astype(np.int64)

    def control_direction(self, action: np.ndarray, target_direction: np.ndarray,
                          vorticity: np.ndarray) -> np.ndarray:
        """ô for actions 0..3 = T̂, −T̂, T̂⊥, −T̂⊥ (T̂⊥ = (−T_y, T_x))."""
        (t,) = self._inputs(vorticity, {"target_direction": target_direction})[1:]
        action = self._actions(action, t.shape[0])
        perp = np.stack([-t[:, 1], t[:, 0]], axis=1)
        basis = np.stack([t, -t, perp, -perp], axis=1)
        return basis[np.arange(t.shape[0]), action]


def orthonormal_triad(target_direction: np.ndarray,
                      vorticity: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The right-handed triad ``(x, y, z) = (T̂⊥, T̂×ω̂ normalised, T̂)`` and a degeneracy flag.

    ``T̂⊥`` is the unit component of ω perpendicular to T̂, so ``T̂⊥·T̂ = 0``,
    ``T̂⊥·(T̂×ω̂) = 0`` and ``y = z × x``. The triad is ill-defined when ω = 0
    or ω ∥ T̂ (|T̂ × ω̂| ≤ 1e-10); then ``x`` falls back to the unit
    projection, perpendicular to T̂, of the coordinate axis least aligned with
    T̂ (lowest index on ties): a deterministic function of T̂ alone.
    Returns ``(x, y, z, degenerate)``.
    """
    z = np.asarray(target_direction, dtype=np.float64)
    w = np.asarray(vorticity, dtype=np.float64)
    # Scale ω by its largest component (exactly representable ratio ≤ 1) so tiny ω neither underflows nor
    # changes the direction.
    scale = np.max(np.abs(w), axis=1, keepdims=True)
    w = w / np.where(scale > 0, scale, 1.0)
    w_perp = w - np.einsum("ij,ij->i", w, z)[:, None] * z
    w_norm = np.linalg.norm(w, axis=1)
    perp_norm = np.linalg.norm(w_perp, axis=1)
    degenerate = (w_norm == 0.0) | (perp_norm <= _PARALLEL_TOLERANCE * w_norm)
    rows = np.arange(z.shape[0])
    axis = np.zeros_like(z)
    axis[rows, np.argmin(np.abs(z), axis=1)] = 1.0
    fallback = axis - np.einsum("ij,ij->i", axis, z)[:, None] * z
    chosen = np.where(degenerate[:, None], fallback, w_perp)
    x = chosen / np.linalg.norm(chosen, axis=1, keepdims=True)
    y = np.cross(z, x)
    return x, y, z, degenerate


class StateSpace3D(StateSpace):
    """13 states from |ω| and p̂ in the triad ``{T̂, T̂×ω̂, T̂⊥}``; 6 actions ``{±T̂, ±T̂×ω̂, ±T̂⊥}``.

    State 0: |ω| < ω₀ (direction ignored). States ``1 + d`` for
    ω₀ ≤ |ω| < ω₁ and ``7 + d`` for |ω| ≥ ω₁, with the direction bin ``d``
    of p̂ in the triad (z = T̂, x = T̂⊥, y = T̂×ω̂; polar angle θ from z,
    azimuth φ from x): 0 θ < π/4 (toward T̂), 1 θ > 3π/4 (away), and for
    π/4 ≤ θ ≤ 3π/4 by φ: 2 φ ∈ [π/4, 3π/4) (+T̂×ω̂), 3 φ ∈ [−3π/4, −π/4)
    (−T̂×ω̂), 4 φ ∈ [−π/4, π/4) (+T̂⊥), 5 φ ∈ [3π/4, 5π/4) (−T̂⊥). The
    direction bins follow the order of the actions.
    """

    dim, n_omega, num_states, num_actions = 3, 3, 13, 6
    DIRECTION_LABELS = ("toward T", "away from T", "+Txw", "-Txw", "+T_perp", "-T_perp")

    def __init__(self, omega0_ratio: float = 1.0 / 3.0, omega1_ratio: float = 1.0) -> None:
        self.params = resolve(PARAMETERS_3D, {"omega0_ratio": omega0_ratio,
                                              "omega1_ratio": omega1_ratio}, section="states")
        if self.params.omega1_ratio < self.params.omega0_ratio:
            raise ValueError(f"omega1_ratio ({omega1_ratio}) must not be below omega0_ratio ({omega0_ratio})")
        self.omega0_ratio, self.omega1_ratio = self.params.omega0_ratio, self.params.omega1_ratio
        self.state_labels = (["|ω|<ω0"] + [f"ω0≤|ω|<ω1 {d}" for d in self.DIRECTION_LABELS]
                             + [f"|ω|≥ω1 {d}" for d in self.DIRECTION_LABELS])
        self.action_labels = ["T", "-T", "Txw", "-Txw", "T_perp", "-T_perp"]

    def classify(self, vorticity: np.ndarray, direction: np.ndarray,
                 target_direction: np.ndarray, omega_rms: float) -> np.ndarray:
        """State index in ``[0, 13)``; see the class docstring and ``docs/swimmers.md``."""
        w, p, t = self._inputs(vorticity, {"direction": direction, "target_direction": target_direction})
        x, y, z, _ = orthonormal_triad(t, w)
        px = np.einsum("ij,ij->i", p, x)
        py = np.einsum("ij,ij->i", p, y)
        pz = np.einsum("ij,ij->i", p, z)
        rho = np.hypot(px, py)
        azimuth = np.array([4, 2, 3, 5])[_quadrant(px, py)]
        direction_bin = np.where(pz > rho, 0, np.where(-pz > rho, 1, azimuth))
        magnitude = np.linalg.norm(w, axis=1)
        band = np.where(magnitude >= self.omega1_ratio * omega_rms, 7, 1)
        weak = magnitude < self.omega0_ratio * omega_rms
        return np.where(weak, 0, band + direction_bin).astype(np.int64)

    def control_direction(self, action: np.ndarray, target_direction: np.ndarray,
                          vorticity: np.ndarray) -> np.ndarray:
        """ô for actions 0..5 = T̂, −T̂, T̂×ω̂, −T̂×ω̂, T̂⊥, −T̂⊥ (triad of :func:`orthonormal_triad`)."""
        w, t = self._inputs(vorticity, {"target_direction": target_direction})
        action = self._actions(action, t.shape[0])
        x, y, z, _ = orthonormal_triad(t, w)
        basis = np.stack([z, -z, y, -y, x, -x], axis=1)
        return basis[np.arange(t.shape[0]), action]


def state_space(dim: int, **params: float) -> StateSpace:
    """The state space of dimension ``dim`` with parameters from :func:`parameters` (defaults filled in)."""
    values = resolve(parameters(dim), params, section="states").as_dict()
    return StateSpace2D(**values) if dim == 2 else StateSpace3D(**values)
