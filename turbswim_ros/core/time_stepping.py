"""Time schemes written once for any equation with a diagonal stiff part.

An *equation* (:class:`Equation`; :class:`~.flow2d.Vorticity2D` and
:class:`~.flow3d.Velocity3D` implement it) writes ``du/dt = L u + N(u, t)``
with ``L`` diagonal. A scheme uses three of its members:

- ``linear``: real array over the spectral grid, the diagonal linear
  operator ``L`` (e.g. ``-(ν k² + α)``), broadcast over the components;
- ``state_shape``: shape of the spectral state (``L.shape`` or
  ``(components,) + L.shape``);
- ``explicit_terms(state_hat, t, out) -> out``: the explicit terms ``N(u, t)``
  (dealiased advection, projection, forcing) written into ``out``; they
  vanish outside the modes ``grid.kept`` of the 2/3 rule, and the schemes
  update those modes only (a dealiased state stays dealiased, bitwise).

The two schemes below treat ``L`` exactly, and are tested against every
equation of the package (``tests/test_time_stepping.py``):

- :class:`IntegratingFactorRK3`, the paper's 2D scheme: the three-stage,
  third-order strong-stability-preserving Runge–Kutta method of Shu & Osher
  (1988) applied to ``v = e^{-Lt} u`` (integrating factor, e.g. Canuto et
  al., *Spectral methods*). Order 3 in ``dt``; a linear mode (``N = 0``) is
  advanced exactly; self-starting.
- :class:`ExponentialAB2`, the paper's 3D scheme: the exponential
  (ETD) second-order Adams–Bashforth method of Cox & Matthews (2002,
  *J. Comput. Phys.* 176, 430, eq. (22)), generalised to a variable step:
  ``N`` is extrapolated linearly from the last two evaluations. Order 2; it
  starts with one step of exponential Euler (ETD1), whose local error is
  ``O(dt²)`` and so does not spoil second order globally. The φ-functions are
  evaluated by their Taylor series for ``|L dt| < 0.2`` (no cancellation).

Both update the state in place on preallocated buffers; the combination of
each stage is one fused numba loop (no temporaries) over the kept modes. A caller that already
holds ``N(u_n, t_n)`` (the flow gets it from
``Equation.explicit_terms_and_fields``, together with the fields it hands to
swimmers) passes it as ``tendency0``, ideally computed in the scheme's
``first_tendency`` buffer.
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Any, ClassVar, Mapping, Protocol, runtime_checkable

import numba
import numpy as np

from .fft import spectral_zeros
from .forcing import Forcing
from .grid import SpectralGrid
from .params import Parameter

__all__ = ["Equation", "IntegratingFactorRK3", "ExponentialAB2", "phi_functions", "SCHEMES"]


@runtime_checkable
class Equation(Protocol):
    """Everything a scheme or the :class:`~.flow.Flow` asks of an equation; nothing else is used.

    Declaration (class level, read before the equation is built):
    ``PARAMETERS`` are the equation's own keys (its forcing), ``DEFAULTS`` its
    defaults of shared flow keys, ``DEFAULT_SCHEME`` the scheme of
    ``scheme: auto``, ``ANALYTIC_FLOWS`` the closed-form initial conditions
    of :meth:`analytic_velocity`; :meth:`check_parameters` cross-checks
    resolved values and :meth:`from_parameters` builds the equation and its
    forcing from them.

    Time stepping: ``linear``, ``state_shape``, :meth:`explicit_terms`.

    Sampling: :meth:`explicit_terms_and_fields` computes, in one call, the
    explicit terms at the start of a step and the physical sampling fields
    ``[u_x, u_y(, u_z), vorticity…]`` they are made from (no hidden call
    order); :meth:`vorticity_from_fields` picks the vorticity out of them.

    Conversions and diagnostics: :meth:`velocity_hat`, :meth:`vorticity_hat`,
    :meth:`state_from_velocity_hat`, :meth:`injection_rate`, and ``forcing``
    (``None`` when unforced), which the flow starts, advances and saves.
    """

    PARAMETERS: ClassVar[tuple[Parameter, ...]]
    DEFAULTS: ClassVar[Mapping[str, Any]]
    DEFAULT_SCHEME: ClassVar[str]
    ANALYTIC_FLOWS: ClassVar[tuple[str, ...]]

    grid: SpectralGrid
    linear: np.ndarray
    state_shape: tuple[int, ...]
    forcing: Forcing | None

    @classmethod
    def check_parameters(cls, values: Mapping[str, Any]) -> None:
        """Raise :class:`~.params.ParameterError` if resolved ``values`` contradict each other."""

    @classmethod
    def from_parameters(cls, grid: SpectralGrid, values: Mapping[str, Any]) -> "Equation":
        """The equation and its forcing from resolved flow parameters on ``grid``."""

    def explicit_terms(self, state_hat: np.ndarray, t: float, out: np.ndarray) -> np.ndarray:
        """``out ← N(state_hat, t)``; returns ``out``."""

    def explicit_terms_and_fields(self, state_hat: np.ndarray, out: np.ndarray) -> np.ndarray:
        """``out ← N(state_hat)``; returns the physical sampling fields at ``state_hat``.

        The fields are a view of an internal buffer, valid until the next evaluation.
        """

    def vorticity_from_fields(self, fields: np.ndarray) -> np.ndarray:
        """The vorticity rows of sampling fields: ``(n, n)`` in 2D, ``(3, n, n, n)`` in 3D (a view)."""

    def velocity_hat(self, state_hat: np.ndarray) -> np.ndarray:
        """Spectral velocity ``(dim, *spectral_shape)`` of ``state_hat``."""

    def vorticity_hat(self, state_hat: np.ndarray) -> np.ndarray:
        """Spectral vorticity ``(components, *spectral_shape)`` of ``state_hat``."""

    def state_from_velocity_hat(self, velocity_hat: np.ndarray) -> np.ndarray:
        """The (projected, dealiased, zero-mean) state of spectral velocity ``velocity_hat``."""

    def analytic_velocity(self, name: str) -> np.ndarray:
        """Physical velocity ``(dim, n, …, n)`` of the closed-form flow ``name`` (one of ``ANALYTIC_FLOWS``)."""

    def injection_rate(self, state_hat: np.ndarray) -> float:
        """Energy injection rate ``⟨u·f⟩`` of the forcing at ``state_hat`` (0 unforced)."""


# ---------------------------------------------------------------- fused kernels
# State arrays are viewed as (components, M) and operator arrays as (M,). Every kernel visits the
# modes of the 2/3 rule only, given as runs [start, stop) of the flat index (kept_runs): outside
# them a dealiased state and its explicit terms are zero, and the update would leave them zero
# (e·0 + h·0); in 3D they are 70 % of the array, and the update is bound by memory traffic.

@numba.njit(cache=True, nogil=True)
def _scaled_euler(out, e, y, dt, z, runs):  # out = e (y + dt z)
    for c in range(out.shape[0]):
        for r in range(runs.shape[0]):
            for j in range(runs[r, 0], runs[r, 1]):
                out[c, j] = e[j] * (y[c, j] + dt * z[c, j])


@numba.njit(cache=True, nogil=True)
def _combine(out, a, ea, x, b, eb, y, dt, z, runs):  # out = a ea x + b eb (y + dt z)
    for c in range(out.shape[0]):
        for r in range(runs.shape[0]):
            for j in range(runs[r, 0], runs[r, 1]):
                out[c, j] = a * ea[j] * x[c, j] + b * eb[j] * (y[c, j] + dt * z[c, j])


@numba.njit(cache=True, nogil=True)
def _etd1(u, e, hphi1, n0, runs):  # u = e u + h φ1 N
    for c in range(u.shape[0]):
        for r in range(runs.shape[0]):
            for j in range(runs[r, 0], runs[r, 1]):
                u[c, j] = e[j] * u[c, j] + hphi1[j] * n0[c, j]


@numba.njit(cache=True, nogil=True)
def _etd2(u, e, hphi1, hphi2, rate, n0, n1, runs):  # u = e u + h φ1 N_n + r h φ2 (N_n − N_{n−1})
    for c in range(u.shape[0]):
        for r in range(runs.shape[0]):
            for j in range(runs[r, 0], runs[r, 1]):
                u[c, j] = e[j] * u[c, j] + hphi1[j] * n0[c, j] + rate * hphi2[j] * (n0[c, j] - n1[c, j])


def kept_runs(kept: np.ndarray) -> np.ndarray:
    """``(count, 2)`` int64: the runs ``[start, stop)`` of True in ``kept.ravel()`` (C order)."""
    flat = np.concatenate([[False], np.asarray(kept, dtype=bool).ravel(), [False]])
    edges = np.flatnonzero(flat[1:] != flat[:-1])
    return edges.reshape(-1, 2).astype(np.int64)


def _flat(a: np.ndarray, size: int) -> np.ndarray:
    """``(components, M)`` view of a state array (a padded batch's fields stay views: each is contiguous)."""
    flat = a.reshape(-1, size)
    if not np.may_share_memory(flat, a):          # (a reshape that must copy shares nothing: bounds suffice)
        raise ValueError("a state array must be viewable as (components, M): each field contiguous")
    return flat


# ------------------------------------------------------------------ φ functions

def phi_functions(z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``e^z``, ``φ1 = (e^z − 1)/z`` and ``φ2 = (e^z − 1 − z)/z²``, stable for small ``|z|``.

    Where ``|z| < 0.2`` the Taylor series ``φ_m = Σ_j z^j/(j+m)!`` (14 terms,
    truncation below 1e-19) replaces the formulas, whose cancellation would
    lose ~``log10(1/|z|²)`` digits.
    """
    z = np.asarray(z, dtype=float)
    ez = np.exp(z)
    small = np.abs(z) < 0.2
    zs = np.where(small, 1.0, z)  # formulas only where |z| >= 0.2
    phi1 = np.expm1(zs) / zs
    phi2 = (np.expm1(zs) - zs) / zs**2
    if np.any(small):
        zz = z[small]
        s1 = np.zeros_like(zz)
        s2 = np.zeros_like(zz)
        for j in range(13, -1, -1):  # Horner: coefficients 1/(j+1)! and 1/(j+2)!
            s1 = s1 * zz + 1.0 / _factorial(j + 1)
            s2 = s2 * zz + 1.0 / _factorial(j + 2)
        phi1[small] = s1
        phi2[small] = s2
    return ez, phi1, phi2


def _factorial(m: int) -> float:
    out = 1.0
    for i in range(2, m + 1):
        out *= i
    return out


class _Cache(OrderedDict):
    """A few operator arrays keyed by ``dt`` (the flow's dt takes few distinct values)."""

    def __init__(self, size: int = 4) -> None:
        super().__init__()
        self.size = size

    def get_or(self, key: float, build):
        if key in self:
            self.move_to_end(key)
            return self[key]
        value = build(key)
        self[key] = value
        if len(self) > self.size:
            self.popitem(last=False)
        return value


# ----------------------------------------------------------------------- schemes

def _bind(scheme: Any, equation: Equation) -> tuple[int, ...]:
    """Attach ``equation`` and its linear operator (contiguous, real) to a scheme; the state shape."""
    scheme.equation = equation
    scheme.linear = np.ascontiguousarray(equation.linear, dtype=float)
    scheme._size = scheme.linear.size
    scheme._dim = equation.grid.dim
    scheme._runs = kept_runs(equation.grid.kept)
    return tuple(equation.state_shape)


class IntegratingFactorRK3:
    """Integrating-factor SSP-RK3 (Shu & Osher 1988); order 3, self-starting.

    With ``E(τ) = e^{Lτ}`` and ``N_i = N(u_i, t_i)``, one step of size ``h``::

        u1 = E(h) (u0 + h N(u0, t))
        u2 = ¾ E(h/2) u0 + ¼ E(−h/2) (u1 + h N(u1, t + h))
        u  = ⅓ E(h) u0 + ⅔ E(h/2) (u2 + h N(u2, t + h/2))

    This is SSP-RK3 for ``v = e^{-Lt} u``; if ``N = 0`` every stage equals
    ``E(c h) u0`` and the step is exact.
    """

    order = 3
    stages = 3

    def __init__(self, equation: Equation) -> None:
        shape = _bind(self, equation)
        self._stage = spectral_zeros(shape, self._dim)
        self._tendency = spectral_zeros(shape, self._dim)
        self._factors = _Cache()

    @property
    def first_tendency(self) -> np.ndarray:
        """Buffer in which a caller may compute ``tendency0`` (saves a copy)."""
        return self._tendency

    def _build(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        L = self.linear.ravel()
        return np.exp(L * dt), np.exp(L * (0.5 * dt)), np.exp(L * (-0.5 * dt))

    def step(self, state: np.ndarray, t: float, dt: float, tendency0: np.ndarray | None = None) -> None:
        """Advance ``state`` (in place) from ``t`` to ``t + dt``."""
        e_full, e_half, e_back = self._factors.get_or(float(dt), self._build)
        m = self._size
        u0, u1, nl = _flat(state, m), _flat(self._stage, m), _flat(self._tendency, m)
        n0 = self.equation.explicit_terms(state, t, self._tendency) if tendency0 is None else tendency0
        runs = self._runs
        _scaled_euler(u1, e_full, u0, dt, _flat(n0, m), runs)
        self.equation.explicit_terms(self._stage, t + dt, self._tendency)
        _combine(u1, 0.75, e_half, u0, 0.25, e_back, u1, dt, nl, runs)
        self.equation.explicit_terms(self._stage, t + 0.5 * dt, self._tendency)
        _combine(u0, 1.0 / 3.0, e_full, u0, 2.0 / 3.0, e_half, u1, dt, nl, runs)

    def reset(self) -> None:
        """Forget any history (none: the scheme is one-step)."""

    def history(self) -> dict[str, Any]:
        """State to save beside the flow for a bitwise restart (none)."""
        return {}

    def set_history(self, history: dict[str, Any]) -> None:
        """Restore :meth:`history` (nothing to restore)."""


class ExponentialAB2:
    """Exponential Adams–Bashforth of order 2 (Cox & Matthews 2002), variable step.

    With ``h`` the step, ``h_p`` the previous one and ``r = h/h_p``::

        u_{n+1} = e^{Lh} u_n + h φ1(Lh) N_n + r h φ2(Lh) (N_n − N_{n−1})

    (for ``r = 1`` this is Cox & Matthews' ETD2). The first step after
    construction or :meth:`reset` is ETD1, ``u_1 = e^{Lh} u_0 + h φ1 N_0``.
    """

    order, stages = 2, 1

    def __init__(self, equation: Equation) -> None:
        self._factors = _Cache()
        self._previous_dt: float | None = None
        shape = _bind(self, equation)
        self._current = spectral_zeros(shape, self._dim)
        self._previous = spectral_zeros(shape, self._dim)

    @property
    def first_tendency(self) -> np.ndarray:
        """Buffer in which a caller may compute ``tendency0`` (then no copy is made)."""
        return self._current

    def _build(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        e, phi1, phi2 = phi_functions(self.linear.ravel() * dt)
        return e, dt * phi1, dt * phi2

    def step(self, state: np.ndarray, t: float, dt: float, tendency0: np.ndarray | None = None) -> None:
        """Advance ``state`` (in place) from ``t`` to ``t + dt``."""
        e, hphi1, hphi2 = self._factors.get_or(float(dt), self._build)
        m = self._size
        if tendency0 is None:
            n0 = self.equation.explicit_terms(state, t, self._current)
        else:
            n0 = tendency0
        if self._previous_dt is None:
            _etd1(_flat(state, m), e, hphi1, _flat(n0, m), self._runs)
        else:
            r = float(dt) / self._previous_dt
            _etd2(_flat(state, m), e, hphi1, hphi2, r, _flat(n0, m), _flat(self._previous, m), self._runs)
        if n0 is self._current:
            self._current, self._previous = self._previous, self._current
        else:
            np.copyto(self._previous, n0)
        self._previous_dt = float(dt)

    def reset(self) -> None:
        """Forget the previous tendency: the next step is ETD1 again."""
        self._previous_dt = None

    def history(self) -> dict[str, Any]:
        """``N_{n−1}`` and ``h_{n−1}``, saved beside the flow for a bitwise restart."""
        if self._previous_dt is None:
            return {}
        return {"previous_tendency": self._previous.copy(), "previous_dt": self._previous_dt}

    def set_history(self, history: dict[str, Any]) -> None:
        """Restore what :meth:`history` returned."""
        if not history or "previous_dt" not in history:
            self.reset()
            return
        np.copyto(self._previous, history["previous_tendency"])
        self._previous_dt = float(history["previous_dt"])


#: Scheme classes by name (the flow's ``scheme`` parameter).
SCHEMES = {"rk3": IntegratingFactorRK3, "etd_ab2": ExponentialAB2}
