"""Integration of the swimmer equations (3)–(4) of the paper, for a batch, in 2D and 3D.

    dX/dt = u(X, t) + V_s p̂                                        (3)
    dp̂/dt = (1/2B) [ô − (ô·p̂) p̂] + ½ ω × p̂                          (4)

(Pedley & Kessler's gyrotactic swimmer with the gravity direction replaced by
the control direction ô.) The flow is sampled once per flow step, at the
swimmers' positions at the start of the step; u, ω and ô are then held fixed
over the step.

Positions: variable-step second-order Adams–Bashforth on the swimmer velocity
``v = u(X) + V_s p̂`` (the velocity of the previous step is kept by the caller),

    X_{n+1} = X_n + Δt [(1 + r/2) v_n − (r/2) v_{n−1}],   r = Δt / Δt_prev,

and forward Euler on the first step after a (re)release, when there is no
history. Orientation: Strang splitting (Strang 1968) of the two exactly
solvable parts of eq. (4) with u, ω, ô frozen over the step,

    p̂_{n+1} = A(Δt/2) ∘ R(Δt) ∘ A(Δt/2) p̂_n,

where ``R(t)`` is the rigid rotation ``dp̂/dt = ½ ω × p̂`` (by the angle
``|ω| t / 2`` about ω: a planar rotation in 2D, Rodrigues' formula in 3D) and
``A(t)`` the exact alignment with a fixed ô, ``dp̂/dt = (1/2B)[ô − (ô·p̂)p̂]``,
along which ``tan(θ/2)`` decays as ``exp(−t/2B)`` (θ the angle between p̂ and
ô). The alignment is the outer operator so that B → 0 is continuous: B = 0
gives p̂ = ô exactly, and B = ∞ leaves the pure rotation. Both parts preserve
|p̂| = 1; the result is renormalised against round-off.

In 2D the Strang step is evaluated in homogeneous half-angle coordinates
``u ∝ (cos θ/2, sin θ/2)`` of p̂ relative to ô, in which both exact flows are
linear: ``A(t)`` is ``diag(1, exp(−t/2B))`` and ``R(t)`` the rotation of u by
``ω t/4``. One step is then a 2×2 matrix (one sin/cos pair, shared by the two
half steps of :func:`advance_population`) and p̂ is read back as
``cos θ ô + sin θ ô⊥``: the same composition of exact flows, without the
square roots and divisions of the vector form (3D keeps the vector form).

Release and arrival (caption of the paper's trapping figure): targets uniform in the box, the
swimmer placed at torus distance ``r₀`` (default L/3) from its target in a
uniformly random direction, with a uniformly random p̂; it has arrived once
its minimum-image distance to the target is below the target radius
(default L/50). All randomness is passed in as uniforms
(:mod:`turbswim_ros.core.random_streams`).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from . import geometry
from .geometry import dimension_tag, wrap_one
from .params import ParameterError
from .random_streams import unit_vectors

__all__ = [
    "RELEASE_UNIFORMS", "physical_controls", "swimmer_velocity", "advance_positions",
    "advance_orientation", "instant_alignment", "rotate", "align", "release", "arrived",
    "alignment_factor", "advance_population", "cos_sin", "SMALL_ANGLE",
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


def swimmer_velocity(flow_velocity: np.ndarray, direction: np.ndarray, swim_speed: float) -> np.ndarray:
    """Right-hand side of eq. (3): ``u(X) + V_s p̂``, shape ``(count, dim)``."""
    return np.asarray(flow_velocity, dtype=np.float64) + swim_speed * np.asarray(direction, dtype=np.float64)


# -- per-swimmer kernels ------------------------------------------------------------------------
# Helpers take and return scalars (or work on one row ``i`` in place) and are
# inlined into the loops below; loops over components stay in the kernels
# themselves (an inlined helper holding a loop measured up to 2x slower). The
# arithmetic of a swimmer is the same in any batch (no fastmath, no
# reductions across swimmers), hence shard-independent.
@numba.njit(cache=True, error_model="numpy", inline="always")
def _ab2_increment(v: float, v_previous: float, history: bool, half_ratio: float) -> float:
    """Velocity of one AB2 step, ``(1 + r/2) v − (r/2) v_prev`` (``half_ratio = r/2``), or ``v`` (Euler)."""
    return (1.0 + half_ratio) * v - half_ratio * v_previous if history else v


@numba.njit(cache=True, error_model="numpy", inline="always")
def _normalise(p: np.ndarray, i: int, dim: int) -> None:
    norm = 0.0
    for k in range(dim):
        norm += p[i, k] * p[i, k]
    inverse = 1.0 / math.sqrt(norm if norm > 0.0 else 1.0)
    for k in range(dim):
        p[i, k] *= inverse


@numba.njit(cache=True, error_model="numpy", inline="always")
def _rotation(w: np.ndarray, i: int, h: float, dim: int) -> tuple[float, float, float]:
    """Coefficients of the rotation of row i by the angle |ω| h about ω (exact flow of ½ ω × p over 2h).

    2D (``w`` of width 1, the z component): ``(cos ωh, sin ωh, 0)``. 3D:
    Rodrigues, ``p cos a + (ω × p) sin(a)/|ω| + ω (ω·p)(1 − cos a)/|ω|²`` with
    ``a = |ω| h``, written with the half angle: ``sin(a)/|ω| = h sinc(a/2) cos(a/2)``,
    ``(1 − cos a)/|ω|² = ½ h² sinc(a/2)²``, ``cos a = 1 − 2 sin²(a/2)``
    (``sinc x = sin x / x``), so ω → 0 needs no division and one sin, one cos;
    returns ``(cos a, sin(a)/|ω|, (1 − cos a)/|ω|²)``. The coefficients depend
    on ω and h only, so the two half steps of :func:`advance_population`
    compute them once.
    """
    if dim == 2:
        angle = w[i, 0] * h
        return math.cos(angle), math.sin(angle), 0.0
    wx, wy, wz = w[i, 0], w[i, 1], w[i, 2]
    b = 0.5 * math.sqrt(wx * wx + wy * wy + wz * wz) * h  # half the rotation angle
    sb, cb = math.sin(b), math.cos(b)
    half = sb / (b if b != 0.0 else 1.0) if b != 0.0 else 1.0  # sin(a/2)/(a/2)
    return 1.0 - 2.0 * sb * sb, h * half * cb, 0.5 * h * h * half * half


@numba.njit(cache=True, error_model="numpy", inline="always")
def _rotate(p: np.ndarray, w: np.ndarray, i: int, ca: float, sa: float, ka: float, dim: int) -> None:
    """In place: the rotation of :func:`_rotation` applied to row i, renormalised against round-off."""
    if dim == 2:
        x, y = p[i, 0], p[i, 1]
        p[i, 0] = ca * x - sa * y
        p[i, 1] = sa * x + ca * y
    else:
        wx, wy, wz = w[i, 0], w[i, 1], w[i, 2]
        x, y, z = p[i, 0], p[i, 1], p[i, 2]
        cos_term = ka * (wx * x + wy * y + wz * z)
        p[i, 0] = ca * x + sa * (wy * z - wz * y) + cos_term * wx
        p[i, 1] = ca * y + sa * (wz * x - wx * z) + cos_term * wy
        p[i, 2] = ca * z + sa * (wx * y - wy * x) + cos_term * wz
    _normalise(p, i, dim)


@numba.njit(cache=True, error_model="numpy", inline="always")
def _align(p: np.ndarray, o: np.ndarray, i: int, q: float, dim: int) -> None:
    """In place: exact flow of ``(1/2B)[ô − (ô·p̂)p̂]`` on row i, ``q = exp(−t/2B)`` (see :func:`align`)."""
    c = 0.0
    for k in range(dim):
        c += o[i, k] * p[i, k]
    q2 = q * q
    denominator = (1.0 + c) + q2 * (1.0 - c)
    finite = (q > 0.0) & (denominator > 0.0)
    keep = q == 1.0  # B = ∞: identity, bit for bit
    inverse = 1.0 / (denominator if finite else 1.0)
    along = ((1.0 + c) - q2 * (1.0 - c)) * inverse
    across = 2.0 * q * inverse
    norm = 0.0
    for k in range(dim):
        v = along * o[i, k] + across * (p[i, k] - c * o[i, k])
        norm += v * v
    scale = 1.0 / math.sqrt(norm if norm > 0.0 else 1.0)
    for k in range(dim):
        v = (along * o[i, k] + across * (p[i, k] - c * o[i, k])) * scale
        v = v if finite else o[i, k]
        p[i, k] = p[i, k] if keep else v


@numba.njit(cache=True, error_model="numpy", inline="always")
def _strang_row(p: np.ndarray, o: np.ndarray, w: np.ndarray, i: int, q: float,
                ca: float, sa: float, ka: float, dim: int) -> None:
    """One Strang step ``A(t/2) R(t) A(t/2)`` of row i (module docstring), in place."""
    _align(p, o, i, q, dim)
    _rotate(p, w, i, ca, sa, ka, dim)
    _align(p, o, i, q, dim)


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
    """``M = D(q) R(angle) D(q)``: a Strang step ``A(t/2) R(t) A(t/2)`` in half-angle coordinates.

    In 2D both exact flows of eq. (4) are linear maps of ``u`` (module
    docstring): the alignment ``tan(θ/2) → q tan(θ/2)`` is ``D(q) = diag(1, q)``
    and the rotation of p̂ by ``ω t/2`` is the rotation of u by
    ``angle = ω t/4``. ``q = exp(−t/4B)`` is that of each alignment half.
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


@numba.njit(cache=True, error_model="numpy")
def alignment_factor(t: float, b: float) -> float:
    """q = exp(−t/2B): 0 for B = 0, exactly 1 for B = ∞, without dividing by zero."""
    return math.exp(-t / (2.0 * b)) if b > 0.0 else 0.0


@numba.njit(cache=True, error_model="numpy")
def _rotate_kernel(p: np.ndarray, w: np.ndarray, t: float) -> None:
    dim = p.shape[1]
    for i in range(p.shape[0]):
        ca, sa, ka = _rotation(w, i, 0.5 * t, dim)
        _rotate(p, w, i, ca, sa, ka, dim)


@numba.njit(cache=True, error_model="numpy")
def _align_kernel(p: np.ndarray, o: np.ndarray, t: float, b: np.ndarray) -> None:
    dim = p.shape[1]
    for i in range(p.shape[0]):
        _align(p, o, i, alignment_factor(t, b[i]), dim)


@numba.njit(cache=True, error_model="numpy")
def _orientation_kernel(p: np.ndarray, o: np.ndarray, w: np.ndarray, dt: float, b: np.ndarray,
                        dims: tuple) -> None:
    dim = len(dims)
    for i in range(p.shape[0]):
        q = alignment_factor(0.5 * dt, b[i])
        if dim == 2:
            ox, oy = o[i, 0], o[i, 1]
            u0, u1 = _half_angle_2d(p[i, 0], p[i, 1], ox, oy)
            m00, m01, m10, m11 = _strang_matrix_2d(w[i, 0] * (0.25 * dt), q)
            p[i, 0], p[i, 1] = _direction_2d(m00 * u0 + m01 * u1, m10 * u0 + m11 * u1, ox, oy, q)
        else:
            ca, sa, ka = _rotation(w, i, 0.5 * dt, dim)
            _strang_row(p, o, w, i, q, ca, sa, ka, dim)


@numba.njit(cache=True, error_model="numpy")
def _positions_kernel(x: np.ndarray, v: np.ndarray, v_previous: np.ndarray, history: np.ndarray,
                      dt: float, previous_dt: float, length: float) -> None:
    ab2 = previous_dt > 0.0
    half_ratio = 0.5 * dt / previous_dt if ab2 else 0.0
    for i in range(x.shape[0]):
        moving_history = ab2 and history[i]
        for k in range(x.shape[1]):
            increment = _ab2_increment(v[i, k], v_previous[i, k], moving_history, half_ratio)
            x[i, k] = wrap_one(x[i, k] + dt * increment, length)


@numba.njit(cache=True, error_model="numpy")
def _advance_kernel(position: np.ndarray, direction: np.ndarray, previous_velocity: np.ndarray,
                    has_history: np.ndarray, frozen: np.ndarray, velocity: np.ndarray,
                    vorticity: np.ndarray, control: np.ndarray, dt: float, previous_dt: float,
                    swim_speed: float, q: float, length: float, dims: tuple) -> None:
    dim = len(dims)  # a compile-time constant: one loop per dimension (geometry.dimension_tag)
    quarter = 0.5 * (0.5 * dt)  # each half step is a Strang step of dt/2: R over dt/2, A over dt/4
    ab2 = previous_dt > 0.0
    half_ratio = 0.5 * dt / previous_dt if ab2 else 0.0
    swim = swim_speed * dt
    for i in range(position.shape[0]):
        if frozen[i]:  # released at this iteration: sits still, first sampled at the next one
            frozen[i] = False
            continue
        # p̂(t + dt/2) by one Strang step of dt/2, written to the direction row
        if dim == 2:
            ox, oy = control[i, 0], control[i, 1]
            u0, u1 = _half_angle_2d(direction[i, 0], direction[i, 1], ox, oy)
            m00, m01, m10, m11 = _strang_matrix_2d(vorticity[i, 0] * (0.5 * quarter), q)
            u0, u1 = m00 * u0 + m01 * u1, m10 * u0 + m11 * u1
            direction[i, 0], direction[i, 1] = _direction_2d(u0, u1, ox, oy, q)
        else:
            ca, sa, ka = _rotation(vorticity, i, quarter, dim)
            _strang_row(direction, control, vorticity, i, q, ca, sa, ka, dim)
        # X(t + dt): AB2 (Euler without history) on u, midpoint rule on V_s p̂
        history = ab2 and has_history[i]
        for k in range(dim):
            v = velocity[i, k]
            x = wrap_one(position[i, k] + dt * _ab2_increment(v, previous_velocity[i, k], history, half_ratio),
                         length)
            position[i, k] = wrap_one(x + swim * direction[i, k], length)
            previous_velocity[i, k] = v
        has_history[i] = True
        # p̂(t + dt) by a second Strang step of dt/2 (same M / rotation coefficients)
        if dim == 2:
            direction[i, 0], direction[i, 1] = _direction_2d(m00 * u0 + m01 * u1, m10 * u0 + m11 * u1,
                                                             ox, oy, q)
        else:
            _strang_row(direction, control, vorticity, i, q, ca, sa, ka, dim)


# -- public functions ---------------------------------------------------------------------------
def _orientation_inputs(direction, vorticity=None, control_direction=None, reorientation_time=None):
    p = np.array(direction, dtype=np.float64, order="C", copy=True)
    if p.ndim != 2 or p.shape[1] not in (2, 3):
        raise ValueError(f"directions must have shape (count, 2|3), got {p.shape}")
    out = [p]
    if vorticity is not None:
        w = np.ascontiguousarray(vorticity, dtype=np.float64)
        if w.shape != (p.shape[0], 1 if p.shape[1] == 2 else 3):
            raise ValueError(f"vorticity must have shape {(p.shape[0], 1 if p.shape[1] == 2 else 3)} "
                             f"for {p.shape[1]}D directions, got {w.shape}")
        out.append(w)
    if control_direction is not None:
        o = np.ascontiguousarray(control_direction, dtype=np.float64)
        if o.shape != p.shape:
            raise ValueError(f"control directions must have shape {p.shape}, got {o.shape}")
        out.append(o)
    if reorientation_time is not None:
        b = np.ascontiguousarray(np.broadcast_to(np.asarray(reorientation_time, dtype=np.float64),
                                                 (p.shape[0],)))
        if np.isnan(b).any() or (b < 0).any():
            raise ValueError("reorientation_time must be >= 0 (0: instant alignment, inf: none)")
        out.append(b)
    return out


def advance_positions(position: np.ndarray, velocity: np.ndarray, previous_velocity: np.ndarray,
                      has_history: np.ndarray, dt: float, previous_dt: float,
                      length: float) -> np.ndarray:
    """One step of eq. (3): variable-step AB2 where ``has_history``, Euler elsewhere; wrapped.

    ``velocity`` is ``u(X_n) + V_s p̂_n``; ``previous_velocity`` the same at
    the previous step (ignored where ``has_history`` is false, and entirely
    when ``previous_dt <= 0``). Returns new positions (inputs unchanged).
    """
    x = np.array(position, dtype=np.float64, order="C", copy=True)
    v = np.ascontiguousarray(velocity, dtype=np.float64)
    v_previous = np.ascontiguousarray(np.broadcast_to(np.asarray(previous_velocity, dtype=np.float64), v.shape))
    history = np.ascontiguousarray(np.broadcast_to(np.asarray(has_history, dtype=np.bool_), (x.shape[0],)))
    if x.ndim != 2 or v.shape != x.shape:
        raise ValueError(f"positions and velocities must have the same shape (count, dim), "
                         f"got {x.shape} and {v.shape}")
    _positions_kernel(x, v, v_previous, history, float(dt), float(previous_dt), float(length))
    return x


def rotate(direction: np.ndarray, vorticity: np.ndarray, t: float) -> np.ndarray:
    """Exact flow of ``dp̂/dt = ½ ω × p̂`` over time ``t``: rotation by ``|ω| t/2`` about ω.

    2D: ``vorticity`` is ``(count, 1)`` (the z component) and p̂ turns
    counter-clockwise by ``ω t/2`` in the plane. 3D: Rodrigues' formula
    ``p' = p cos a + (k × p) sin a + k (k·p)(1 − cos a)`` with ``k = ω/|ω|``,
    ``a = |ω| t/2``, evaluated without dividing by |ω|.
    """
    p, w = _orientation_inputs(direction, vorticity)
    _rotate_kernel(p, w, float(t))
    return p


def align(direction: np.ndarray, control_direction: np.ndarray, t: float,
          reorientation_time: np.ndarray | float) -> np.ndarray:
    """Exact flow of ``dp̂/dt = (1/2B)[ô − (ô·p̂)p̂]`` over time ``t`` for a fixed unit ô.

    With ``c = ô·p̂`` and ``q = exp(−t/2B)``, ``tan(θ/2) → q tan(θ/2)`` gives
    ``p' = [((1 + c) − q²(1 − c)) ô + 2q (p̂ − c ô)] / ((1 + c) + q²(1 − c))``,
    which needs no angle and no division by sin θ. ``q = 0`` (B = 0, or an
    alignment so fast that q underflows) gives ``p' = ô`` exactly, the
    antiparallel case included; B = ∞ (q = 1) leaves p̂ bit for bit; the
    exactly antiparallel p̂ = −ô with B > 0 is the (unstable) fixed point of
    the equation and is kept.
    """
    p, o, b = _orientation_inputs(direction, control_direction=control_direction,
                                  reorientation_time=reorientation_time)
    _align_kernel(p, o, float(t), b)
    return p


def instant_alignment(direction: np.ndarray, control_direction: np.ndarray,
                      reorientation_time: np.ndarray | float) -> np.ndarray:
    """p̂ after a change of ô at an instant: ``ô`` where B = 0, p̂ unchanged elsewhere.

    B = 0 means p̂ = ô at once, so a swimmer that has just been given a new ô
    already swims along it during the step that follows (otherwise its first
    position step would use the stale p̂). Call it after choosing ô and before
    forming the velocity ``u + V_s p̂`` of :func:`advance_positions`.
    """
    p = np.asarray(direction, dtype=np.float64)
    b = np.broadcast_to(np.asarray(reorientation_time, dtype=np.float64), (p.shape[0],))
    return np.where((b == 0.0)[:, None], np.asarray(control_direction, dtype=np.float64), p)


def advance_orientation(direction: np.ndarray, control_direction: np.ndarray,
                        vorticity: np.ndarray, dt: float,
                        reorientation_time: np.ndarray | float) -> np.ndarray:
    """One step of eq. (4) by the Strang splitting ``A(dt/2) R(dt) A(dt/2)`` (module docstring).

    ``direction``, ``control_direction``: ``(count, dim)`` unit vectors;
    ``vorticity``: ``(count, 1)`` in 2D, ``(count, 3)`` in 3D;
    ``reorientation_time``: B, scalar or ``(count,)``, ``0 <= B <= inf``.
    Returns new unit vectors (the inputs are not modified); B = 0 gives ``ô``
    exactly. One numba loop over swimmers with per-swimmer arithmetic only,
    so the result of a swimmer does not depend on the batch.
    """
    p, w, o, b = _orientation_inputs(direction, vorticity, control_direction, reorientation_time)
    _orientation_kernel(p, o, w, float(dt), b, dimension_tag(p.shape[1]))
    return p


def advance_population(position: np.ndarray, direction: np.ndarray, previous_velocity: np.ndarray,
                       has_history: np.ndarray, frozen: np.ndarray, velocity: np.ndarray,
                       vorticity: np.ndarray, control_direction: np.ndarray, dt: float,
                       previous_dt: float, swim_speed: float, reorientation_time: float,
                       length: float) -> None:
    """One step of eqs. (3)–(4) for a population, in place (the scheme of the shard).

    ``velocity``, ``vorticity``: the flow sampled at the positions (u only,
    without the swimming term); ``control_direction``: ô. Per swimmer, in one
    pass: ``p̂(t + dt/2)`` by one Strang step of ``dt/2`` (:func:`advance_orientation`),
    the position by AB2 on the sampled fluid velocity (Euler without history,
    :func:`advance_positions`) plus the midpoint swimming term
    ``V_s dt p̂(t + dt/2)``, wrapped, then ``p̂(t + dt)`` by a second Strang
    step of ``dt/2``. B = 0 gives ``p̂ = ô`` at once, so such a swimmer swims
    exactly along ô. The fluid velocity becomes the history of the next step.
    Frozen swimmers (released at this iteration) do not move; every
    ``frozen`` flag is cleared. ``position``, ``direction``,
    ``previous_velocity``, ``has_history``, ``frozen`` are updated in place
    and must be C-contiguous float64 (bool for the flags).
    """
    if not (reorientation_time >= 0):
        raise ValueError("reorientation_time must be >= 0 (0: instant alignment, inf: none)")
    q = alignment_factor(0.5 * (0.5 * float(dt)), float(reorientation_time))
    _advance_kernel(position, direction, previous_velocity, has_history, frozen,
                    np.asarray(velocity, dtype=np.float64), np.asarray(vorticity, dtype=np.float64),
                    np.asarray(control_direction, dtype=np.float64),
                    float(dt), float(previous_dt), float(swim_speed), q, float(length),
                    dimension_tag(position.shape[1]))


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
