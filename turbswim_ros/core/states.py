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
import math

import numba
import numpy as np

from .geometry import dimension_tag
from .params import Parameter, resolve

__all__ = [
    "StateSpace", "StateSpace2D", "StateSpace3D", "state_space", "parameters",
    "PARAMETERS_2D", "PARAMETERS_3D", "orthonormal_triad", "state_row", "control_row",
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


@numba.njit(cache=True, inline="always")
def _quadrant_of(along: float, across: float) -> int:
    """Bin the angle ψ = atan2(across, along) into the caption's four ranges.

    0: [−π/4, π/4), 1: [π/4, 3π/4), 2: [−3π/4, −π/4), 3: [3π/4, 5π/4);
    decided by exact comparisons of ``along`` (∝ cos ψ) and ``across`` (∝ sin ψ).
    The three first ranges are disjoint, so the bin is ``3 − 3[0] − 2[1] − [2]``
    with non-short-circuit ``&``: no branch (the bin is random from swimmer to
    swimmer, so branches here were mispredicted; NaN input still gives 3).
    """
    in0 = (along > 0.0) & (-along <= across) & (across < along)
    in1 = (across > 0.0) & (-across < along) & (along <= across)
    in2 = (across < 0.0) & (across <= along) & (along < -across)
    return 3 - 3 * np.int64(in0) - 2 * np.int64(in1) - np.int64(in2)


@numba.njit(cache=True, inline="always")
def _state_2d(w: np.ndarray, p: np.ndarray, t: np.ndarray, i: int, omega0: float) -> int:
    """``4·S_ω + S_θ`` of row i (see :meth:`StateSpace2D.classify`), without branches."""
    omega = w[i, 0]
    s_omega = 1 - np.int64(omega > omega0) + np.int64(omega < -omega0)
    cos_theta = t[i, 0] * p[i, 0] + t[i, 1] * p[i, 1]
    sin_theta = t[i, 0] * p[i, 1] - t[i, 1] * p[i, 0]
    return 4 * s_omega + _quadrant_of(cos_theta, sin_theta)


@numba.njit(cache=True, inline="always")
def _control_2d(action: int, t: np.ndarray, i: int, out: np.ndarray, j: int) -> None:
    """ô of action 0..3 = T̂, −T̂, T̂⊥, −T̂⊥ (T̂⊥ = (−T_y, T_x)) of row i, written to ``out[j]``."""
    tx, ty = t[i, 0], t[i, 1]
    if action == 0:
        out[j, 0], out[j, 1] = tx, ty
    elif action == 1:
        out[j, 0], out[j, 1] = -tx, -ty
    elif action == 2:
        out[j, 0], out[j, 1] = -ty, tx
    else:
        out[j, 0], out[j, 1] = ty, -tx


@numba.njit(cache=True, inline="always")
def _direction_bin_3d(px: float, py: float, pz: float) -> int:
    """d = 0 θ < π/4, 1 θ > 3π/4, else by azimuth 2 +T̂×ω̂, 3 −T̂×ω̂, 4 +T̂⊥, 5 −T̂⊥.

    ``px, py, pz``: components of p̂ along (T̂⊥, T̂×ω̂, T̂).
    """
    rho = math.sqrt(px * px + py * py)
    if pz > rho:
        return 0
    if -pz > rho:
        return 1
    quadrant = _quadrant_of(px, py)  # 0 +x, 1 +y, 2 −y, 3 −x
    return 4 if quadrant == 0 else (2 if quadrant == 1 else (3 if quadrant == 2 else 5))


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
    def sensing_constants(self, omega_rms: float) -> tuple[float, float, float]:
        """``(ω₀, ω₁, tolerance)`` that :func:`state_row` and :func:`control_row` take."""

    def classify(self, vorticity: np.ndarray, direction: np.ndarray,
                 target_direction: np.ndarray, omega_rms: float) -> np.ndarray:
        """State index ``(count,)`` int64 from ω ``(count, n_omega)``, p̂ and T̂ ``(count, dim)``.

        The binning rules are those of the subclass (its class docstring); the
        loop is :func:`state_row`, the code the swimmer kernels run.
        """
        w, p, t = self._inputs(vorticity, {"direction": direction, "target_direction": target_direction})
        state = np.empty(t.shape[0], dtype=np.int64)
        _classify_kernel(w, p, t, *self.sensing_constants(omega_rms), dimension_tag(self.dim), state)
        return state

    def control_direction(self, action: np.ndarray, target_direction: np.ndarray,
                          vorticity: np.ndarray) -> np.ndarray:
        """Unit control directions ô ``(count, dim)`` of the actions ``(count,)`` (:func:`control_row`)."""
        w, t = self._inputs(vorticity, {"target_direction": target_direction})
        action = self._actions(action, t.shape[0])
        out = np.empty_like(t)
        _control_kernel(action, t, w, _PARALLEL_TOLERANCE, dimension_tag(self.dim), out)
        return out

    def _inputs(self, vorticity: np.ndarray, vectors: dict[str, np.ndarray]) -> tuple:
        vorticity = np.asarray(vorticity, dtype=np.float64)
        if vorticity.ndim != 2 or vorticity.shape[1] != self.n_omega:
            raise ValueError(f"vorticity must have shape (count, {self.n_omega}) in {self.dim}D, "
                             f"got {vorticity.shape}")
        count = vorticity.shape[0]
        return (np.ascontiguousarray(vorticity),) + tuple(
            np.ascontiguousarray(_check_rows(k, v, count, self.dim)) for k, v in vectors.items())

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

    def sensing_constants(self, omega_rms: float) -> tuple[float, float, float]:
        """``4·S_ω + S_θ``: S_ω = 0 (ω > ω₀), 1 (−ω₀ ≤ ω ≤ ω₀), 2 (ω < −ω₀), ω₀ = ratio·ω_rms; S_θ as in
        the caption. Actions 0..3 = T̂, −T̂, T̂⊥, −T̂⊥ (T̂⊥ = (−T_y, T_x)). ω₁ is not used."""
        return self.omega0_ratio * omega_rms, math.inf, _PARALLEL_TOLERANCE


@numba.njit(cache=True, error_model="numpy", inline="always")
def _triad_row(z: np.ndarray, w: np.ndarray, i: int, tolerance: float) -> tuple:
    """Row i of :func:`orthonormal_triad`: ``(x0, x1, x2, y0, y1, y2, degenerate)``."""
    z0, z1, z2 = z[i, 0], z[i, 1], z[i, 2]
    # Scale ω by its largest component so a tiny ω neither underflows nor loses its direction.
    scale = max(abs(w[i, 0]), abs(w[i, 1]), abs(w[i, 2]))
    inverse = 1.0 / scale if scale > 0.0 else 0.0
    w0, w1, w2 = w[i, 0] * inverse, w[i, 1] * inverse, w[i, 2] * inverse
    along = w0 * z0 + w1 * z1 + w2 * z2
    a0, a1, a2 = w0 - along * z0, w1 - along * z1, w2 - along * z2
    w_norm = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
    perp_norm = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
    bad = w_norm == 0.0 or perp_norm <= tolerance * w_norm
    if bad:
        # The coordinate axis least aligned with T̂ (lowest index on ties), made perpendicular to T̂.
        k = 0
        if abs(z1) < abs(z0):
            k = 1
        if abs(z2) < abs(z[i, k]):
            k = 2
        a0, a1, a2 = -z[i, k] * z0, -z[i, k] * z1, -z[i, k] * z2
        if k == 0:
            a0 += 1.0
        elif k == 1:
            a1 += 1.0
        else:
            a2 += 1.0
        perp_norm = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
    x0, x1, x2 = a0 / perp_norm, a1 / perp_norm, a2 / perp_norm
    return (x0, x1, x2, z1 * x2 - z2 * x1, z2 * x0 - z0 * x2, z0 * x1 - z1 * x0, bad)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _triad_kernel(z: np.ndarray, w: np.ndarray, x: np.ndarray, y: np.ndarray,
                  degenerate: np.ndarray, tolerance: float) -> None:
    for i in range(z.shape[0]):
        x[i, 0], x[i, 1], x[i, 2], y[i, 0], y[i, 1], y[i, 2], degenerate[i] = _triad_row(z, w, i, tolerance)


@numba.njit(cache=True, error_model="numpy", inline="always")
def _state_3d(w: np.ndarray, p: np.ndarray, z: np.ndarray, i: int, omega0: float, omega1: float,
              tolerance: float) -> int:
    """State of row i in 3D (see :class:`StateSpace3D`)."""
    magnitude = math.sqrt(w[i, 0] * w[i, 0] + w[i, 1] * w[i, 1] + w[i, 2] * w[i, 2])
    if magnitude < omega0:
        return 0
    x0, x1, x2, y0, y1, y2, _ = _triad_row(z, w, i, tolerance)
    px = p[i, 0] * x0 + p[i, 1] * x1 + p[i, 2] * x2
    py = p[i, 0] * y0 + p[i, 1] * y1 + p[i, 2] * y2
    pz = p[i, 0] * z[i, 0] + p[i, 1] * z[i, 1] + p[i, 2] * z[i, 2]
    return (7 if magnitude >= omega1 else 1) + _direction_bin_3d(px, py, pz)


@numba.njit(cache=True, error_model="numpy", inline="always")
def _control_3d(action: int, z: np.ndarray, w: np.ndarray, i: int, tolerance: float,
                out: np.ndarray, j: int) -> None:
    """ô of action 0..5: 2k and 2k + 1 are ± the axis k of (T̂, T̂×ω̂, T̂⊥), row i, into ``out[j]``."""
    axis = action // 2
    sign = -1.0 if action % 2 else 1.0
    if axis == 0:
        out[j, 0], out[j, 1], out[j, 2] = sign * z[i, 0], sign * z[i, 1], sign * z[i, 2]
        return
    x0, x1, x2, y0, y1, y2, _ = _triad_row(z, w, i, tolerance)
    if axis == 1:
        out[j, 0], out[j, 1], out[j, 2] = sign * y0, sign * y1, sign * y2
    else:
        out[j, 0], out[j, 1], out[j, 2] = sign * x0, sign * x1, sign * x2


@numba.njit(cache=True, error_model="numpy", inline="always")
def state_row(w: np.ndarray, p: np.ndarray, t: np.ndarray, i: int, omega0: float, omega1: float,
              tolerance: float, dims: tuple) -> int:
    """The state of row i from ω, p̂, T̂, for the swimmer kernels; 2D or 3D by ``len(dims)``.

    ``omega0``, ``omega1``, ``tolerance`` come from :meth:`StateSpace.sensing_constants`;
    ``dims`` is :func:`.geometry.dimension_tag`.
    """
    if len(dims) == 2:
        return _state_2d(w, p, t, i, omega0)
    return _state_3d(w, p, t, i, omega0, omega1, tolerance)


@numba.njit(cache=True, error_model="numpy", inline="always")
def control_row(action: int, t: np.ndarray, w: np.ndarray, i: int, tolerance: float,
                out: np.ndarray, j: int, dims: tuple) -> None:
    """ô of ``action`` for row i (T̂ ``t[i]``, ω ``w[i]``), written to ``out[j]``; 2D or 3D by ``len(dims)``."""
    if len(dims) == 2:
        _control_2d(action, t, i, out, j)
    else:
        _control_3d(action, t, w, i, tolerance, out, j)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _classify_kernel(w: np.ndarray, p: np.ndarray, t: np.ndarray, omega0: float, omega1: float,
                     tolerance: float, dims: tuple, state: np.ndarray) -> None:
    for i in range(t.shape[0]):
        state[i] = state_row(w, p, t, i, omega0, omega1, tolerance, dims)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _control_kernel(action: np.ndarray, t: np.ndarray, w: np.ndarray, tolerance: float,
                    dims: tuple, out: np.ndarray) -> None:
    for i in range(t.shape[0]):
        control_row(action[i], t, w, i, tolerance, out, i, dims)


def orthonormal_triad(target_direction: np.ndarray,
                      vorticity: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The right-handed triad ``(x, y, z) = (T̂⊥, T̂×ω̂ normalised, T̂)`` and a degeneracy flag.

    ``T̂⊥`` is the unit component of ω perpendicular to T̂, so ``T̂⊥·T̂ = 0``,
    ``T̂⊥·(T̂×ω̂) = 0`` and ``y = z × x``. The triad is ill-defined when ω = 0
    or ω ∥ T̂ (|T̂ × ω̂| ≤ 1e-10); then ``x`` falls back to the unit
    projection, perpendicular to T̂, of the coordinate axis least aligned with
    T̂ (lowest index on ties): a deterministic function of T̂ alone.
    Returns ``(x, y, z, degenerate)`` (a numba loop over swimmers: numpy
    reductions over rows of three are slow).
    """
    z = np.ascontiguousarray(target_direction, dtype=np.float64)
    w = np.ascontiguousarray(vorticity, dtype=np.float64)
    if z.ndim != 2 or z.shape[1] != 3 or w.shape != z.shape:
        raise ValueError(f"target_direction and vorticity must both have shape (count, 3), "
                         f"got {z.shape} and {w.shape}")
    x, y = np.empty_like(z), np.empty_like(z)
    degenerate = np.empty(z.shape[0], dtype=np.bool_)
    _triad_kernel(z, w, x, y, degenerate, _PARALLEL_TOLERANCE)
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

    def sensing_constants(self, omega_rms: float) -> tuple[float, float, float]:
        """States in ``[0, 13)`` (class docstring, ``docs/swimmers.md``) with ω₀, ω₁ = ratios·ω_rms;
        actions 0..5 = T̂, −T̂, T̂×ω̂, −T̂×ω̂, T̂⊥, −T̂⊥ (triad of :func:`orthonormal_triad`)."""
        return self.omega0_ratio * omega_rms, self.omega1_ratio * omega_rms, _PARALLEL_TOLERANCE


def state_space(dim: int, **params: float) -> StateSpace:
    """The state space of dimension ``dim`` with parameters from :func:`parameters` (defaults filled in)."""
    values = resolve(parameters(dim), params, section="states").as_dict()
    return StateSpace2D(**values) if dim == 2 else StateSpace3D(**values)
