"""Integration of the swimmer equations (3)–(4) of the paper, for a population, in 2D and 3D.

    dX/dt = u(X, t) + V_s p̂                                        (3)
    dp̂/dt = (1/2B) [ô − (ô·p̂) p̂] + ½ ω × p̂                          (4)

(Pedley & Kessler's gyrotactic swimmer with the gravity direction replaced by
the control direction ô.) The flow is sampled once per flow step, at the
swimmers' positions ``X_n`` at the start of the step (u_n, ω_n; ô_n is set
from them by the shard), and each swimmer keeps the previous step's sample
(``previous_sample``: u, ω, ô at ``X_{n−1}``).

The scheme that runs (:func:`advance_population`, one fused numba pass per
population, per swimmer) is a one-sample-per-step multistep scheme:

1. the mid-step values ``f_{n+1/2} = f_n + (r/2)(f_n − f_{n−1})`` of
   ``f = u, ω, ô`` (:func:`midpoint_sample`), ``r = Δt/Δt_prev``: the
   linear extrapolation along the swimmer's path of its last two samples,
   second-order accurate; ô_{n+1/2} is renormalised, and extrapolated only
   where ô turned by less than 60° over the previous step (``ô_n·ô_{n−1} ≥``
   :data:`CONTROL_CONTINUITY`): a change of action turns ô by 90° or 180°
   (the actions of both state spaces are orthogonal or opposite), and is not
   a path to extrapolate along. Without history (the first step after a
   (re)release, or the first step of the run) the step holds u_n, ω_n and
   ô_n: a first-order start;
2. ``p̂(t + Δt/2)`` by one Strang step of Δt/2 (below) with ω_{n+1/2}, ô_{n+1/2};
3. ``X_{n+1} = X_n + Δt u_{n+1/2} + V_s Δt p̂(t + Δt/2)``, wrapped into the box:
   variable-step second-order Adams–Bashforth on the sampled fluid velocity
   (``Δt u_{n+1/2} = Δt [(1 + r/2) u_n − (r/2) u_{n−1}]``) and the midpoint
   rule on the swimming term;
4. ``p̂(t + Δt)`` by a second Strang step of Δt/2 with the same coefficients;
   u_n, ω_n, ô_n become the swimmer's ``previous_sample``.

A Strang step of length h (Strang 1968) composes the two exactly solvable
parts of eq. (4) with ω and ô frozen, ``p̂ → A(h/2) ∘ R(h) ∘ A(h/2) p̂``:
``R(t)`` is the rigid rotation ``dp̂/dt = ½ ω × p̂`` (by the angle |ω| t/2
about ω), ``A(t)`` the exact alignment with a fixed ô,
``dp̂/dt = (1/2B)[ô − (ô·p̂)p̂]``, along which ``tan(θ/2)`` decays as
``exp(−t/2B)`` (θ the angle between p̂ and ô). The alignment is the outer
operator so that B → 0 is continuous: B = 0 gives p̂ = ô_{n+1/2} exactly (so
such a swimmer swims exactly along its mid-step ô), and B = ∞ leaves the
pure rotation.

2D runs the Strang step in homogeneous half-angle coordinates
``u ∝ (cos θ/2, sin θ/2)`` of p̂ relative to ô, in which both exact flows are
linear: ``A(t)`` is ``diag(1, exp(−t/2B))`` and ``R(t)`` the rotation of u by
``ω t/4``. A step is a 2×2 matrix M (one cos/sin pair per swimmer and flow
step, shared by both half steps, which compose in u: ``p̂(t + Δt)`` is read
from ``M M u``), and p̂ is read back as ``cos θ ô + sin θ ô⊥``, a unit vector
by construction. 3D keeps the vector form: Rodrigues' rotation and the
closed-form alignment, renormalised against round-off.

Accuracy. Freezing ω and ô at their mid-step values makes the two Strang
half steps together a second-order step of eq. (4) (a frozen coefficient
taken at the middle of the step errs by O(Δt³) per step), and p̂(t + Δt/2)
is accurate to O(Δt²), which is what the midpoint swimming term needs; AB2
is second order on u. The samples are taken along the path in space and time
(u_n = u(X_n, t_n)), so the extrapolation follows both the motion through a
non-uniform flow and the flow's own time dependence: X and p̂ are second
order in Δt, with ô fixed or following T̂ (``tests/test_swimmer_order.py``:
observed orders 1.93–2.06 against DOP853, 2D and 3D, in frozen flows sampled
through ``Flow.sample`` and in time-dependent ones). A first-order step (no
history, or a change of action) happens at isolated instants, a bounded
number per unit time, and costs O(Δt²) each.

Release and arrival (caption of the paper's trapping figure): targets uniform in the box, the
swimmer placed at torus distance ``r₀`` (default L/3) from its target in a
uniformly random direction, with a uniformly random p̂; it has arrived once
its minimum-image distance to the target is below the target radius
(default L/50). All randomness is passed in as uniforms
(:mod:`turbswim_ros.core.random_streams`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from . import geometry
from .geometry import dimension_tag, wrap_one
from .params import ParameterError
from .random_streams import unit_vectors
from .row_threads import RowKernel

__all__ = [
    "RELEASE_UNIFORMS", "physical_controls", "release", "arrived", "alignment_factor",
    "advance_population", "step_constants", "StepConstants", "midpoint_sample", "store_sample", "extrapolate",
    "orientation_start", "orientation_step", "position_step", "cos_sin", "SMALL_ANGLE", "PREVIOUS_SAMPLE_WIDTH",
    "CONTROL_CONTINUITY",
]

#: Uniforms one release needs per swimmer: target (dim), placement direction, p̂ (dim − 1 each).
RELEASE_UNIFORMS = {2: 2 + 1 + 1, 3: 3 + 2 + 2}


def physical_controls(swim_speed_ratio: float, reorientation_ratio: float, u_rms: float,
                      omega_rms: float) -> tuple[float, float]:
    """``(V_s, B)`` from the dimensionless controls: ``V_s = Ṽ_s u_rms``, ``B = B̃ / ω_rms = B̃ τ_Ω``.

    ``reorientation_ratio`` may be 0 (instant alignment) or ``inf`` (no alignment).
    """
    if not (math.isfinite(u_rms) and u_rms > 0 and math.isfinite(omega_rms) and omega_rms > 0):
        raise ParameterError(f"u_rms and omega_rms must be positive and finite, "
                             f"got u_rms={u_rms}, omega_rms={omega_rms}")
    if not (math.isfinite(swim_speed_ratio) and swim_speed_ratio >= 0):
        raise ParameterError(f"parameter 'swim_speed_ratio' = {swim_speed_ratio!r} is invalid: "
                             "allowed [0, inf)")
    if math.isnan(reorientation_ratio) or reorientation_ratio < 0:
        raise ParameterError(f"parameter 'reorientation_ratio' = {reorientation_ratio!r} is invalid: "
                             "allowed [0, inf]")
    return float(swim_speed_ratio) * float(u_rms), float(reorientation_ratio) / float(omega_rms)


# -- per-swimmer steps --------------------------------------------------------------------------
# Helpers take and return scalars or tuples (or work on one row ``i`` in place)
# and are inlined into the kernel loop. Vectors travel as 3-tuples (2D leaves
# the third entry 0). The dimension is the compile-time ``dims`` tag
# (geometry.dimension_tag), so each dimension compiles without the other's
# code. The arithmetic of a swimmer is the same in any batch (no fastmath, no
# reductions across swimmers), hence shard-independent.

#: Columns of a swimmer's ``previous_sample``: u (dim), ω (1 or 3), ô (dim) at the previous step.
PREVIOUS_SAMPLE_WIDTH = {2: 2 + 1 + 2, 3: 3 + 3 + 3}
#: ô is extrapolated to mid-step only where ``ô_n·ô_{n−1}`` is at least this (it turned by < 60°).
CONTROL_CONTINUITY = 0.5


@numba.njit(cache=True, error_model="numpy", inline="always")
def extrapolate(value: float, previous: float, history: bool, half_ratio: float) -> float:
    """The mid-step value ``f + (r/2)(f − f_prev)`` (``half_ratio = r/2``) where ``history``, else ``f``.

    A constant stays bit for bit (``f − f_prev = 0``); without history
    ``previous`` is not read, so it may hold anything (NaN included).
    """
    return value + half_ratio * (value - previous) if history else value


@numba.njit(cache=True, error_model="numpy", inline="always")
def _control_midpoint(control: np.ndarray, previous: np.ndarray, i: int, history: bool,
                      half_ratio: float, dims: tuple) -> tuple[float, float, float]:
    """ô_{n+1/2} of row i: extrapolated and renormalised where ô moved continuously, else ô_n."""
    dim = len(dims)
    first = dim + (1 if dim == 2 else 3)  # the ô columns of ``previous``
    o = (control[i, 0], control[i, 1], control[i, 2] if dim == 3 else 0.0)
    dot, moved = 0.0, False
    for k in range(dim):
        dot += o[k] * previous[i, first + k]
        moved = moved or o[k] != previous[i, first + k]
    if not (history and moved and dot >= CONTROL_CONTINUITY):
        return o  # held: no history, a jump (new action), or exactly constant (kept bit for bit)
    e0 = o[0] + half_ratio * (o[0] - previous[i, first])
    e1 = o[1] + half_ratio * (o[1] - previous[i, first + 1])
    e2 = o[2] + half_ratio * (o[2] - previous[i, first + 2]) if dim == 3 else 0.0
    inverse = 1.0 / math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)  # |e| ≥ 1 for unit ô_n, ô_{n−1}: no zero
    return e0 * inverse, e1 * inverse, e2 * inverse


@numba.njit(cache=True, error_model="numpy", inline="always")
def midpoint_sample(velocity: np.ndarray, vorticity: np.ndarray, control: np.ndarray,
                    previous: np.ndarray, i: int, history: bool, half_ratio: float,
                    dims: tuple) -> tuple:
    """Step 1 of the scheme (module docstring) for row i: ``(u, ω, ô)`` at mid-step, three 3-tuples.

    ``previous``: the row's ``previous_sample`` (read only where
    ``history``); 2D gives ``ω = (ω_z, 0, 0)`` and zero third components.
    """
    dim = len(dims)
    u = (extrapolate(velocity[i, 0], previous[i, 0], history, half_ratio),
         extrapolate(velocity[i, 1], previous[i, 1], history, half_ratio),
         extrapolate(velocity[i, 2], previous[i, 2], history, half_ratio) if dim == 3 else 0.0)
    if dim == 2:
        w = (extrapolate(vorticity[i, 0], previous[i, 2], history, half_ratio), 0.0, 0.0)
    else:
        w = (extrapolate(vorticity[i, 0], previous[i, 3], history, half_ratio),
             extrapolate(vorticity[i, 1], previous[i, 4], history, half_ratio),
             extrapolate(vorticity[i, 2], previous[i, 5], history, half_ratio))
    return u, w, _control_midpoint(control, previous, i, history, half_ratio, dims)


@numba.njit(cache=True, error_model="numpy", inline="always")
def store_sample(previous: np.ndarray, velocity: np.ndarray, vorticity: np.ndarray,
                 control: np.ndarray, i: int, dims: tuple) -> None:
    """Row i's ``previous_sample`` := its u_n, ω_n, ô_n (the history of the next step)."""
    dim = len(dims)
    n_omega = 1 if dim == 2 else 3
    for k in range(dim):
        previous[i, k] = velocity[i, k]
        previous[i, dim + n_omega + k] = control[i, k]
    for k in range(n_omega):
        previous[i, dim + k] = vorticity[i, k]


@numba.njit(cache=True, error_model="numpy", inline="always")
def position_step(position: np.ndarray, direction: np.ndarray, i: int, u: tuple, dt: float,
                  swim: float, length: float, dims: tuple) -> None:
    """Step 3 of the scheme for row i, in place: ``X ← wrap(wrap(X + Δt u) + swim·p̂)``.

    ``u``: the mid-step fluid velocity (:func:`midpoint_sample`), ``swim = V_s Δt``,
    p̂ the row's current direction (the mid-step one in the fused kernel).
    """
    for k in range(len(dims)):
        x = wrap_one(position[i, k] + dt * u[k], length)
        position[i, k] = wrap_one(x + swim * direction[i, k], length)


@numba.njit(cache=True, error_model="numpy", inline="always")
def _normalise_3d(p: np.ndarray, i: int) -> None:
    norm = 0.0
    for k in range(3):
        norm += p[i, k] * p[i, k]
    inverse = 1.0 / math.sqrt(norm if norm > 0.0 else 1.0)
    for k in range(3):
        p[i, k] *= inverse


@numba.njit(cache=True, error_model="numpy", inline="always")
def _rotation_3d(w: tuple, h: float) -> tuple[float, float, float]:
    """Coefficients of the rotation by the angle |ω| h about ω (exact flow of ½ ω × p over 2h).

    Rodrigues, ``p cos a + (ω × p) sin(a)/|ω| + ω (ω·p)(1 − cos a)/|ω|²`` with
    ``a = |ω| h``, written with the half angle: ``sin(a)/|ω| = h sinc(a/2) cos(a/2)``,
    ``(1 − cos a)/|ω|² = ½ h² sinc(a/2)²``, ``cos a = 1 − 2 sin²(a/2)``
    (``sinc x = sin x / x``), so ω → 0 needs no division and one sin, one cos;
    returns ``(cos a, sin(a)/|ω|, (1 − cos a)/|ω|²)``.
    """
    wx, wy, wz = w
    b = 0.5 * math.sqrt(wx * wx + wy * wy + wz * wz) * h  # half the rotation angle
    sb, cb = math.sin(b), math.cos(b)
    half = sb / (b if b != 0.0 else 1.0) if b != 0.0 else 1.0  # sin(a/2)/(a/2)
    return 1.0 - 2.0 * sb * sb, h * half * cb, 0.5 * h * h * half * half


@numba.njit(cache=True, error_model="numpy", inline="always")
def _rotate_3d(p: np.ndarray, i: int, w: tuple, ca: float, sa: float, ka: float) -> None:
    """In place: the rotation of :func:`_rotation_3d` about ``w`` applied to row i, renormalised."""
    wx, wy, wz = w
    x, y, z = p[i, 0], p[i, 1], p[i, 2]
    cos_term = ka * (wx * x + wy * y + wz * z)
    p[i, 0] = ca * x + sa * (wy * z - wz * y) + cos_term * wx
    p[i, 1] = ca * y + sa * (wz * x - wx * z) + cos_term * wy
    p[i, 2] = ca * z + sa * (wx * y - wy * x) + cos_term * wz
    _normalise_3d(p, i)


@numba.njit(cache=True, error_model="numpy", inline="always")
def _align_3d(p: np.ndarray, i: int, o: tuple, q: float) -> None:
    """In place: exact flow of ``(1/2B)[ô − (ô·p̂)p̂]`` on row i toward ô = ``o``, q = exp(−t/2B).

    With ``c = ô·p̂``, ``tan(θ/2) → q tan(θ/2)`` gives
    ``p' = [((1 + c) − q²(1 − c)) ô + 2q (p̂ − c ô)] / ((1 + c) + q²(1 − c))``,
    which needs no angle and no division by sin θ; renormalised. ``q = 0``
    (B = 0, or an alignment so fast that q underflows) gives ``p' = ô``
    exactly, the antiparallel case included; q = 1 (B = ∞) leaves p̂ bit for
    bit; the exactly antiparallel p̂ = −ô with B > 0 is the (unstable) fixed
    point of the equation and is kept.
    """
    c = 0.0
    for k in range(3):
        c += o[k] * p[i, k]
    q2 = q * q
    denominator = (1.0 + c) + q2 * (1.0 - c)
    finite = (q > 0.0) & (denominator > 0.0)
    keep = q == 1.0  # B = ∞: identity, bit for bit
    inverse = 1.0 / (denominator if finite else 1.0)
    along = ((1.0 + c) - q2 * (1.0 - c)) * inverse
    across = 2.0 * q * inverse
    norm = 0.0
    for k in range(3):
        v = along * o[k] + across * (p[i, k] - c * o[k])
        norm += v * v
    scale = 1.0 / math.sqrt(norm if norm > 0.0 else 1.0)
    for k in range(3):
        v = (along * o[k] + across * (p[i, k] - c * o[k])) * scale
        v = v if finite else o[k]
        p[i, k] = p[i, k] if keep else v


@numba.njit(cache=True, error_model="numpy", inline="always")
def _half_angle_2d(px: float, py: float, ox: float, oy: float) -> tuple[float, float]:
    """Homogeneous half-angle coordinates ``u ∝ (cos θ/2, sin θ/2)`` of p̂ relative to ô (2D).

    θ is the counter-clockwise angle from ô to p̂, ``c = cos θ = ô·p̂``,
    ``s = sin θ = ô × p̂``; ``u = (1 + c, s)`` or, on the far side (c < 0,
    avoiding the cancellation in 1 + c), the proportional ``(s, 1 − c)``. The
    select is arithmetic (``1·a + 0·b`` is ``a`` exactly for finite numbers).
    """
    c = ox * px + oy * py
    s = ox * py - oy * px
    near = 1.0 * (c >= 0.0)  # 1.0 or 0.0: a branch-free select (the side is random per swimmer)
    far = 1.0 - near
    return near * (1.0 + c) + far * s, near * s + far * (1.0 - c)


@numba.njit(cache=True, error_model="numpy", inline="always")
def _strang_matrix_2d(angle: float, q: float) -> tuple[float, float, float, float]:
    """``M = D(q) R(angle) D(q)``: a Strang step ``A(h/2) R(h) A(h/2)`` in half-angle coordinates.

    In 2D both exact flows of eq. (4) are linear maps of ``u`` (module
    docstring): the alignment ``tan(θ/2) → q tan(θ/2)`` is ``D(q) = diag(1, q)``
    and the rotation of p̂ by ``ω h/2`` is the rotation of u by
    ``angle = ω h/4``. ``q = exp(−h/4B)`` is that of each alignment half.
    """
    c, s = cos_sin(angle)
    return c, -q * s, q * s, (q * q) * c


#: Below this |angle| :func:`cos_sin` sums the Taylor series (a swimmer turns by ω·dt/8 per call:
#: |ω| dt ≲ 0.3 even in the strongest vortices of the paper's flows).
SMALL_ANGLE = 0.125
# Reciprocals of the Taylor denominators (multiplications: a division costs ~10× more).
_INV6, _INV12, _INV20, _INV30, _INV42, _INV56, _INV72, _INV90 = (
    1.0 / 6.0, 1.0 / 12.0, 1.0 / 20.0, 1.0 / 30.0, 1.0 / 42.0, 1.0 / 56.0, 1.0 / 72.0, 1.0 / 90.0)


@numba.njit(cache=True, error_model="numpy", inline="always")
def cos_sin(angle: float) -> tuple[float, float]:
    """``(cos a, sin a)``; for ``|a| < 1/8`` by the Taylor series, else by the C library.

    The rotation of every 2D swimmer needs one cos/sin pair per step, and the
    library pair cost as much as the rest of the step. For ``|a| < 1/8`` the
    truncated series (through a⁹ for sin, a¹⁰ for cos) is exact to a relative
    ``a¹⁰/11! < 3·10⁻¹⁷``, below the round-off of float64, and is a few
    multiplications; the test on |a| is almost always true, so well predicted.
    Deterministic (no fastmath), hence the same for any batch.
    """
    if -SMALL_ANGLE < angle < SMALL_ANGLE:
        a2 = angle * angle
        s = angle * (1.0 - a2 * _INV6 * (1.0 - a2 * _INV20 * (1.0 - a2 * _INV42 * (1.0 - a2 * _INV72))))
        c = 1.0 - a2 * 0.5 * (1.0 - a2 * _INV12 * (1.0 - a2 * _INV30 * (1.0 - a2 * _INV56
                                                                       * (1.0 - a2 * _INV90))))
        return c, s
    return math.cos(angle), math.sin(angle)


@numba.njit(cache=True, error_model="numpy", inline="always")
def _direction_2d(u0: float, u1: float, ox: float, oy: float, q: float) -> tuple[float, float]:
    """p̂ = cos θ ô + sin θ ô⊥ from half-angle coordinates (``cos θ = (u0² − u1²)/|u|²``,
    ``sin θ = 2 u0 u1/|u|²``, a unit vector by construction); exactly ô where q = 0 (B = 0)."""
    r2 = u0 * u0 + u1 * u1
    if q == 0.0 or not r2 > 0.0:
        return ox, oy
    inverse = 1.0 / r2
    c = (u0 * u0 - u1 * u1) * inverse
    s = 2.0 * u0 * u1 * inverse
    return c * ox - s * oy, c * oy + s * ox


@numba.njit(cache=True, error_model="numpy", inline="always")
def orientation_start(direction: np.ndarray, i: int, w: tuple, o: tuple, h: float, q: float,
                      dims: tuple) -> tuple:
    """The state of row i for Strang steps ``A(h/2) R(h) A(h/2)`` of length h with ω = ``w``, ô = ``o``.

    ``w``, ``o``: 3-tuples (:func:`midpoint_sample`; ô a unit vector);
    ``q = exp(−h/4B)`` is :func:`alignment_factor` of each alignment half.
    Returns ``(u0, u1, c0, c1, c2, c3)``: in 2D the half-angle coordinates u
    of p̂ relative to ô and the step's matrix M; in 3D zeros and the Rodrigues
    coefficients of the rotation over h (:func:`_rotation_3d`). The
    coefficients depend on ω, h and q only, so the steps of one flow step
    share them (:func:`orientation_step`).
    """
    if len(dims) == 2:
        u0, u1 = _half_angle_2d(direction[i, 0], direction[i, 1], o[0], o[1])
        m00, m01, m10, m11 = _strang_matrix_2d(w[0] * (0.5 * (0.5 * h)), q)
        return u0, u1, m00, m01, m10, m11
    ca, sa, ka = _rotation_3d(w, 0.5 * h)
    return 0.0, 0.0, ca, sa, ka, 0.0


@numba.njit(cache=True, error_model="numpy", inline="always")
def orientation_step(direction: np.ndarray, i: int, w: tuple, o: tuple, state: tuple, q: float,
                     dims: tuple) -> tuple:
    """One Strang step of row i from ``state`` (:func:`orientation_start`, same ``w``, ``o``): p̂ written.

    Returns the state after the step: in 2D the steps compose in the
    half-angle coordinates (``u ← M u``; p̂ is read back from u, not u from
    p̂), in 3D the row itself is the state (align, rotate, align).
    """
    u0, u1, c0, c1, c2, c3 = state
    if len(dims) == 2:
        u0, u1 = c0 * u0 + c1 * u1, c2 * u0 + c3 * u1
        direction[i, 0], direction[i, 1] = _direction_2d(u0, u1, o[0], o[1], q)
    else:
        _align_3d(direction, i, o, q)
        _rotate_3d(direction, i, w, c0, c1, c2)
        _align_3d(direction, i, o, q)
    return u0, u1, c0, c1, c2, c3


@numba.njit(cache=True, nogil=True, error_model="numpy")
def alignment_factor(t: float, b: float) -> float:
    """q = exp(−t/2B): 0 for B = 0, exactly 1 for B = ∞, without dividing by zero."""
    return math.exp(-t / (2.0 * b)) if b > 0.0 else 0.0


class StepConstants(NamedTuple):
    """The scalars of one step of a population (:func:`step_constants`), shared by all its rows."""

    dt: float
    half: float         # each half step is a Strang step of dt/2
    multistep: bool     # a previous step exists (previous_dt > 0)
    half_ratio: float   # r/2 = dt / (2 previous_dt), the extrapolation to mid-step
    swim: float         # V_s dt
    q: float            # alignment factor exp(−dt/8B) of a quarter of the Strang step
    length: float


def step_constants(dt: float, previous_dt: float, swim_speed: float, reorientation_time: float,
                   length: float) -> StepConstants:
    """The scalars of a step of ``dt`` after one of ``previous_dt`` (0: none) for V_s, B and the box L."""
    if not (reorientation_time >= 0):
        raise ValueError("reorientation_time must be >= 0 (0: instant alignment, inf: none)")
    dt, previous_dt = float(dt), float(previous_dt)
    multistep = previous_dt > 0.0
    return StepConstants(dt, 0.5 * dt, multistep, 0.5 * dt / previous_dt if multistep else 0.0,
                         float(swim_speed) * dt, alignment_factor(0.5 * (0.5 * dt), float(reorientation_time)),
                         float(length))


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _advance_kernel(position: np.ndarray, direction: np.ndarray, previous_sample: np.ndarray,
                    has_history: np.ndarray, frozen: np.ndarray, velocity: np.ndarray,
                    vorticity: np.ndarray, control: np.ndarray, skip: np.ndarray,
                    constants: StepConstants, dims: tuple) -> None:
    # The loop body stays here: moved into a function of a row (inlined or not), the
    # loop ran 2-3x slower (the arrays passed per row).
    dt, half, multistep, half_ratio, swim, q, length = constants
    for i in numba.prange(position.shape[0]):
        if skip[i]:    # a slave that is its master (a twin, core/twins.py): not computed
            continue
        if frozen[i]:  # released at this iteration: sits still, first sampled at the next one
            frozen[i] = False
            continue
        u, w, o = midpoint_sample(velocity, vorticity, control, previous_sample, i,
                                  multistep and has_history[i], half_ratio, dims)
        store_sample(previous_sample, velocity, vorticity, control, i, dims)
        has_history[i] = True
        state = orientation_start(direction, i, w, o, half, q, dims)
        state = orientation_step(direction, i, w, o, state, q, dims)  # p̂(t + dt/2)
        position_step(position, direction, i, u, dt, swim, length, dims)
        orientation_step(direction, i, w, o, state, q, dims)  # p̂(t + dt)


ADVANCE = RowKernel(_advance_kernel)


def advance_population(position: np.ndarray, direction: np.ndarray, previous_sample: np.ndarray,
                       has_history: np.ndarray, frozen: np.ndarray, velocity: np.ndarray,
                       vorticity: np.ndarray, control_direction: np.ndarray, dt: float,
                       previous_dt: float, swim_speed: float, reorientation_time: float,
                       length: float, skip: np.ndarray | None = None, threads: int = 1) -> None:
    """One step of eqs. (3)–(4) for a population, in place: the scheme of the module docstring.

    ``velocity``, ``vorticity``: the flow sampled at the positions (u only,
    without the swimming term); ``control_direction``: ô (unit vectors);
    ``previous_sample``: ``(count, PREVIOUS_SAMPLE_WIDTH[dim])``, each row's
    u, ω, ô of the previous step, read where ``has_history`` (and
    ``previous_dt > 0``) and overwritten with this step's;
    ``reorientation_time``: B, ``0 <= B <= inf``. Frozen swimmers (released
    at this iteration) do not move and keep their history; every ``frozen``
    flag is cleared. ``position``, ``direction``, ``previous_sample``,
    ``has_history``, ``frozen`` are updated in place and must be C-contiguous
    float64 (bool for the flags). One numba loop with per-swimmer arithmetic
    only, so the result of a swimmer does not depend on the batch. Rows where
    ``skip`` (bool, optional) is set are left as they are, flags included: the
    slaves that are their master (twins, :mod:`.twins`), not computed.
    ``threads > 1``: the rows on that many of numba's threads, bitwise the
    same numbers (:mod:`.row_threads`).
    """
    constants = step_constants(dt, previous_dt, swim_speed, reorientation_time, length)
    dim = position.shape[1]
    if previous_sample.shape != (position.shape[0], PREVIOUS_SAMPLE_WIDTH[dim]):
        raise ValueError(f"previous_sample must have shape {(position.shape[0], PREVIOUS_SAMPLE_WIDTH[dim])} "
                         f"(u, ω, ô per swimmer), got {previous_sample.shape}")
    ADVANCE(threads, position, direction, previous_sample, has_history, frozen,
            np.asarray(velocity, dtype=np.float64), np.asarray(vorticity, dtype=np.float64),
            np.asarray(control_direction, dtype=np.float64),
            np.zeros(position.shape[0], dtype=np.bool_) if skip is None else skip, constants,
            dimension_tag(dim))


def release(uniforms: np.ndarray, dim: int, length: float,
            release_distance: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Targets, positions and swimming directions of newly released swimmers.

    ``uniforms``: ``(count, RELEASE_UNIFORMS[dim])`` in ``[0, 1)``; columns
    ``[0, dim)`` place the target uniformly in the box, the next ``dim − 1``
    give the direction from target to swimmer (uniform on the circle/sphere),
    the last ``dim − 1`` give p̂. The swimmer sits at ``release_distance``
    from its target, which is also its torus (minimum-image) distance because
    ``release_distance <= L/2``. Returns ``(target, position, direction)``.
    """
    u = np.asarray(uniforms, dtype=np.float64)
    if dim not in RELEASE_UNIFORMS or u.ndim != 2 or u.shape[1] != RELEASE_UNIFORMS[dim]:
        raise ValueError(f"release in {dim}D needs uniforms of shape (count, {RELEASE_UNIFORMS.get(dim)}), "
                         f"got {u.shape}")
    if not 0.0 <= release_distance <= 0.5 * length:
        raise ValueError(f"release_distance must lie in [0, L/2] = [0, {0.5 * length}] so that it is "
                         f"the torus distance, got {release_distance}")
    k = dim - 1
    target = geometry.wrap(u[:, :dim] * length, length)
    offset = release_distance * unit_vectors(u[:, dim:dim + k], dim)
    position = geometry.wrap(target + offset, length)
    direction = unit_vectors(u[:, dim + k:], dim)
    return target, position, direction


def arrived(position: np.ndarray, target: np.ndarray, length: float,
            target_radius: float) -> np.ndarray:
    """Arrival test ``|X − X_T| < r`` with the minimum-image distance: bool ``(count,)``."""
    return geometry.torus_distance(position, target, length) < target_radius
