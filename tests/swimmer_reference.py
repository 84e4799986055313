"""Reference compositions of the swimmer equations (3)–(4), for the tests only.

Production runs one fused pass per population (:func:`turbswim_ros.core.swimmers.advance_population`).
The tests check its parts one by one with the functions here:

- over the same per-swimmer steps as the fused kernel (so they test the code
  that runs): :func:`advance_orientation`, one Strang step with ω and ô
  frozen (``swimmers.orientation_start`` + ``swimmers.orientation_step``),
  and :func:`advance_positions`, AB2 on a given velocity
  (``swimmers.extrapolate`` to mid-step + ``swimmers.position_step`` without
  the swimming term);
- independent numpy references (a check of the production form):
  :func:`midpoint_fields`, the mid-step ω and ô the fused kernel freezes over
  a step; :func:`rotate` and :func:`align`, the two exact flows in vector
  form, which the 2D half-angle step must compose to; :func:`instant_alignment`
  and :func:`swimmer_velocity`, the pieces of an unfused step.
"""

from __future__ import annotations

import numba
import numpy as np

from turbswim_ros.core import swimmers
from turbswim_ros.core.geometry import dimension_tag


def swimmer_velocity(flow_velocity: np.ndarray, direction: np.ndarray, swim_speed: float) -> np.ndarray:
    """Right-hand side of eq. (3): ``u(X) + V_s p̂``, shape ``(count, dim)``."""
    return np.asarray(flow_velocity, dtype=np.float64) + swim_speed * np.asarray(direction, dtype=np.float64)


@numba.njit(error_model="numpy")  # not cached: it inlines swimmers.py, whose edits a cache would miss
def _positions_kernel(x, v, v_previous, history, dt, previous_dt, length, dims):
    ab2 = previous_dt > 0.0
    half_ratio = 0.5 * dt / previous_dt if ab2 else 0.0
    no_swimming = np.zeros_like(x)
    for i in range(x.shape[0]):
        h = ab2 and history[i]
        u = (swimmers.extrapolate(v[i, 0], v_previous[i, 0], h, half_ratio),
             swimmers.extrapolate(v[i, 1], v_previous[i, 1], h, half_ratio),
             swimmers.extrapolate(v[i, 2], v_previous[i, 2], h, half_ratio) if len(dims) == 3 else 0.0)
        swimmers.position_step(x, no_swimming, i, u, dt, 0.0, length, dims)


def advance_positions(position: np.ndarray, velocity: np.ndarray, previous_velocity: np.ndarray,
                      has_history: np.ndarray, dt: float, previous_dt: float,
                      length: float) -> np.ndarray:
    """One step of eq. (3) on ``velocity``: variable-step AB2 where ``has_history``, Euler elsewhere; wrapped.

    ``previous_velocity`` is ignored where ``has_history`` is false, and
    entirely when ``previous_dt <= 0``. Returns new positions (inputs unchanged).
    """
    x = np.array(position, dtype=np.float64, order="C", copy=True)
    v = np.ascontiguousarray(velocity, dtype=np.float64)
    v_previous = np.array(np.broadcast_to(np.asarray(previous_velocity, dtype=np.float64), v.shape))
    history = np.ascontiguousarray(np.broadcast_to(np.asarray(has_history, dtype=np.bool_), (x.shape[0],)))
    if x.ndim != 2 or v.shape != x.shape:
        raise ValueError(f"positions and velocities must have the same shape (count, dim), "
                         f"got {x.shape} and {v.shape}")
    _positions_kernel(x, v, v_previous, history, float(dt), float(previous_dt), float(length),
                      dimension_tag(x.shape[1]))
    return x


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


@numba.njit(error_model="numpy")  # not cached: it inlines swimmers.py, whose edits a cache would miss
def _orientation_kernel(p, o, w, dt, b, dims):
    for i in range(p.shape[0]):
        q = swimmers.alignment_factor(0.5 * dt, b[i])
        if len(dims) == 2:
            wi, oi = (w[i, 0], 0.0, 0.0), (o[i, 0], o[i, 1], 0.0)
        else:
            wi, oi = (w[i, 0], w[i, 1], w[i, 2]), (o[i, 0], o[i, 1], o[i, 2])
        state = swimmers.orientation_start(p, i, wi, oi, dt, q, dims)
        swimmers.orientation_step(p, i, wi, oi, state, q, dims)


def advance_orientation(direction: np.ndarray, control_direction: np.ndarray,
                        vorticity: np.ndarray, dt: float,
                        reorientation_time: np.ndarray | float) -> np.ndarray:
    """One Strang step ``A(dt/2) R(dt) A(dt/2)`` of eq. (4): the production step, alone.

    ``direction``, ``control_direction``: ``(count, dim)`` unit vectors;
    ``vorticity``: ``(count, 1)`` in 2D, ``(count, 3)`` in 3D;
    ``reorientation_time``: B, scalar or ``(count,)``, ``0 <= B <= inf``.
    Returns new unit vectors (the inputs are not modified).
    """
    p, w, o, b = _orientation_inputs(direction, vorticity, control_direction, reorientation_time)
    _orientation_kernel(p, o, w, float(dt), b, dimension_tag(p.shape[1]))
    return p


def midpoint_fields(vorticity: np.ndarray, previous_vorticity: np.ndarray, control: np.ndarray,
                    previous_control: np.ndarray, has_history: np.ndarray, dt: float,
                    previous_dt: float) -> tuple[np.ndarray, np.ndarray]:
    """ω and ô at mid-step, as the fused kernel freezes them over a step (numpy, independent form).

    ``f + (r/2)(f − f_prev)`` with ``r = dt/previous_dt`` where the swimmer
    has history (and ``previous_dt > 0``); ô renormalised, and held where it
    turned by 60° or more (``ô·ô_prev < swimmers.CONTROL_CONTINUITY``) or has
    no history.
    """
    w, o = np.asarray(vorticity, dtype=np.float64), np.asarray(control, dtype=np.float64)
    history = np.asarray(has_history, dtype=bool) & (previous_dt > 0.0)
    h = 0.5 * dt / previous_dt if previous_dt > 0.0 else 0.0
    w_mid = np.where(history[:, None], w + h * (w - previous_vorticity), w)
    continuous = history & (_dot(o, previous_control) >= swimmers.CONTROL_CONTINUITY)
    o_mid = np.where(continuous[:, None], _unit_rows(o + h * (o - previous_control)), o)
    return w_mid, o_mid


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise dot product summed in axis order (as the kernels: near p̂ = −ô the last bit matters)."""
    total = a[:, 0] * b[:, 0]
    for k in range(1, a.shape[1]):
        total = total + a[:, k] * b[:, k]
    return total


def _unit_rows(v: np.ndarray) -> np.ndarray:
    norm = np.sqrt(_dot(v, v))
    return v / np.where(norm > 0.0, norm, 1.0)[:, None]


def rotate(direction: np.ndarray, vorticity: np.ndarray, t: float) -> np.ndarray:
    """Exact flow of ``dp̂/dt = ½ ω × p̂`` over time ``t``: rotation by ``|ω| t/2`` about ω (numpy).

    2D: ``vorticity`` is ``(count, 1)`` (the z component), p̂ turns
    counter-clockwise by ``ω t/2``. 3D: Rodrigues' formula
    ``p' = p cos a + (k × p) sin a + k (k·p)(1 − cos a)``, ``k = ω/|ω|``, ``a = |ω| t/2``.
    """
    p, w = _orientation_inputs(direction, vorticity)
    if p.shape[1] == 2:
        a = 0.5 * t * w[:, 0]
        c, s = np.cos(a), np.sin(a)
        return _unit_rows(np.stack([c * p[:, 0] - s * p[:, 1], s * p[:, 0] + c * p[:, 1]], axis=1))
    magnitude = np.sqrt(_dot(w, w))
    a = 0.5 * t * magnitude
    k = w / np.where(magnitude > 0.0, magnitude, 1.0)[:, None]
    rotated = (np.cos(a)[:, None] * p + np.sin(a)[:, None] * np.cross(k, p)
               + ((1.0 - np.cos(a)) * _dot(k, p))[:, None] * k)
    return _unit_rows(rotated)


def align(direction: np.ndarray, control_direction: np.ndarray, t: float,
          reorientation_time: np.ndarray | float) -> np.ndarray:
    """Exact flow of ``dp̂/dt = (1/2B)[ô − (ô·p̂)p̂]`` over time ``t`` for a fixed unit ô (numpy).

    With ``c = ô·p̂`` and ``q = exp(−t/2B)``, ``tan(θ/2) → q tan(θ/2)`` gives
    ``p' = [((1 + c) − q²(1 − c)) ô + 2q (p̂ − c ô)] / ((1 + c) + q²(1 − c))``;
    ``q = 0`` (B = 0) gives ô, B = ∞ leaves p̂, and p̂ = −ô with B > 0 (the
    unstable fixed point) is kept.
    """
    p, o, b = _orientation_inputs(direction, control_direction=control_direction,
                                  reorientation_time=reorientation_time)
    with np.errstate(divide="ignore"):
        q = np.where(b > 0.0, np.exp(-t / (2.0 * b)), 0.0)
    c = _dot(o, p)
    denominator = (1.0 + c) + q * q * (1.0 - c)
    finite = (q > 0.0) & (denominator > 0.0)
    safe = np.where(finite, denominator, 1.0)
    along, across = ((1.0 + c) - q * q * (1.0 - c)) / safe, 2.0 * q / safe
    aligned = _unit_rows(along[:, None] * o + across[:, None] * (p - c[:, None] * o))
    return np.where((q == 1.0)[:, None], p, np.where(finite[:, None], aligned, o))


def instant_alignment(direction: np.ndarray, control_direction: np.ndarray,
                      reorientation_time: np.ndarray | float) -> np.ndarray:
    """p̂ after a change of ô at an instant: ``ô`` where B = 0, p̂ unchanged elsewhere.

    B = 0 means p̂ = ô at once, so a swimmer just given a new ô already swims
    along it during the step that follows (the fused kernel does this by its
    midpoint p̂); for an unfused step, call it before forming ``u + V_s p̂``.
    """
    p = np.asarray(direction, dtype=np.float64)
    b = np.broadcast_to(np.asarray(reorientation_time, dtype=np.float64), (p.shape[0],))
    return np.where((b == 0.0)[:, None], np.asarray(control_direction, dtype=np.float64), p)
