"""3D physics: incompressible Navier–Stokes in rotational form (eq. (2) of the paper).

    ∂t u = P[u × ω] + ν ∇²u − α u + f,   ∇·u = 0,   ω = ∇ × u

pseudospectrally on the periodic box. ``P`` projects onto divergence-free
fields, ``P(a)_k = a_k − k (k·a_k)/k²``; it eliminates the pressure (which,
in rotational form, absorbs ``|u|²/2``). The state is ``velocity_hat``,
shape ``(3, n, n, n//2+1)``. The stiff part is diagonal,
``L = −(ν k² + α)`` (``α = 0`` in the paper's 3D runs), handled exactly by
the time scheme; :meth:`Velocity3D.explicit_terms` returns ``P[u × ω]``
(2/3-dealiased) plus the large-scale forcing ``f`` of
:class:`~.forcing.ConstantPowerForcing`.

One evaluation costs nine real FFTs: six inverse (u and ω, one batched plan)
and three forward (u × ω). The six physical fields ``[u_x, u_y, u_z, ω_x,
ω_y, ω_z]`` are exactly the swimmers' stacked sampling fields, so
:meth:`Velocity3D.explicit_terms_and_fields` hands them out with the explicit
terms at no extra cost.
"""

from __future__ import annotations

from typing import Any, ClassVar, Mapping

import numba
import numpy as np

from .fft import RealFFT, kept_index
from .forcing import ConstantPowerForcing
from .grid import SpectralGrid
from .params import Parameter

__all__ = ["Velocity3D"]


@numba.njit(cache=True, nogil=True)
def _spectral_fields(u_hat, kx, ky, kz, keep_x, keep_y, scale, out):
    """out ← scale · [u_x, u_y, u_z, ω_x, ω_y, ω_z] in spectral space, ω̂ = i k × û.

    Rows outside the 2/3 rule (where û is zero) are only zero-filled."""
    n0, n1, n2 = u_hat.shape[1], u_hat.shape[2], u_hat.shape[3]
    for i in range(n0):
        a = kx[i]
        for j in range(n1):
            b = ky[j]
            if not (keep_x[i] and keep_y[j]):
                for f in range(6):
                    for l in range(n2):
                        out[f, i, j, l] = 0.0
                continue
            for l in range(n2):
                c = kz[l]
                ux = u_hat[0, i, j, l] * scale
                uy = u_hat[1, i, j, l] * scale
                uz = u_hat[2, i, j, l] * scale
                out[0, i, j, l] = ux
                out[1, i, j, l] = uy
                out[2, i, j, l] = uz
                wx = b * uz - c * uy
                wy = c * ux - a * uz
                wz = a * uy - b * ux
                out[3, i, j, l] = complex(-wx.imag, wx.real)
                out[4, i, j, l] = complex(-wy.imag, wy.real)
                out[5, i, j, l] = complex(-wz.imag, wz.real)


@numba.njit(cache=True, nogil=True)
def _cross(fields, out):
    """out ← u × ω (physical)."""
    n0, n1, n2 = out.shape[1], out.shape[2], out.shape[3]
    for i in range(n0):
        for j in range(n1):
            for l in range(n2):
                ux = fields[0, i, j, l]
                uy = fields[1, i, j, l]
                uz = fields[2, i, j, l]
                wx = fields[3, i, j, l]
                wy = fields[4, i, j, l]
                wz = fields[5, i, j, l]
                out[0, i, j, l] = uy * wz - uz * wy
                out[1, i, j, l] = uz * wx - ux * wz
                out[2, i, j, l] = ux * wy - uy * wx


@numba.njit(cache=True, nogil=True)
def _project(c_hat, kx, ky, kz, keep_x, keep_y, kept_z, inv_k2, out):
    """out ← P(ĉ) on the modes kept by the 2/3 rule, 0 elsewhere and at k = 0.

    The last axis keeps its first ``kept_z`` wavenumbers (``3|k_z| < n``): the
    inner loop has no test, and 1/k² is read, not divided."""
    n0, n1, n2 = out.shape[1], out.shape[2], out.shape[3]
    for i in range(n0):
        a = kx[i]
        for j in range(n1):
            b = ky[j]
            stop = kept_z if (keep_x[i] and keep_y[j]) else 0
            for l in range(stop):
                c = kz[l]
                cx = c_hat[0, i, j, l]
                cy = c_hat[1, i, j, l]
                cz = c_hat[2, i, j, l]
                d = (a * cx + b * cy + c * cz) * inv_k2[i, j, l]
                out[0, i, j, l] = cx - a * d
                out[1, i, j, l] = cy - b * d
                out[2, i, j, l] = cz - c * d
            for l in range(stop, n2):
                out[0, i, j, l] = 0.0
                out[1, i, j, l] = 0.0
                out[2, i, j, l] = 0.0
    out[0, 0, 0, 0] = 0.0
    out[1, 0, 0, 0] = 0.0
    out[2, 0, 0, 0] = 0.0


class Velocity3D:
    """Linear operator and explicit terms of 3D incompressible Navier–Stokes, with its forcing.

    Implements :class:`~.time_stepping.Equation`; its own parameters are
    those of the forcing :class:`~.forcing.ConstantPowerForcing`
    (:attr:`PARAMETERS`), and :attr:`DEFAULTS` holds the paper's 3D column.
    """

    PARAMETERS: ClassVar[tuple[Parameter, ...]] = (
        Parameter("injection_rate", 0.004, "constant energy injection rate ε at |k| <= injection_k_max "
                  "(0: unforced)", unit="length²/time³", low=0.0),
        Parameter("injection_k_max", 3.0, "forced shells 0 < |k| <= injection_k_max",
                  unit="2π/L", low=1.0),
    )
    #: The paper's 3D table: 128³, no friction; a smaller Courant number for AB2 (docs/flow.md).
    DEFAULTS: ClassVar[Mapping[str, Any]] = {"n": 128, "alpha": 0.0, "cfl": 0.3, "dt_max": 0.02}
    DEFAULT_SCHEME: ClassVar[str] = "etd_ab2"
    ANALYTIC_FLOWS: ClassVar[tuple[str, ...]] = ("taylor_green", "abc")

    def __init__(self, grid: SpectralGrid, nu: float, alpha: float = 0.0,
                 forcing: ConstantPowerForcing | None = None, threads: int = 1) -> None:
        if grid.dim != 3:
            raise ValueError("Velocity3D needs a 3D grid")
        self.grid, self.nu, self.alpha, self.forcing = grid, float(nu), float(alpha), forcing
        self.linear = -(self.nu * grid.k2 + self.alpha)
        self.state_shape = (3,) + grid.spectral_shape
        self._k = grid.k_axes
        self._keep = grid.kept_axes
        self._scale = 1.0 / grid.normalisation
        self._kept_z = kept_index(grid.n) + 1                      # the last axis keeps k_z = 0 .. n/3
        self._inv_k2 = np.ascontiguousarray(grid.inv_k2)
        n = grid.n
        # truncated transforms: û is 2/3-dealiased, and P[u × ω] is dealiased right after
        self._fields_fft = RealFFT(n, 3, batch=6, threads=threads, truncated=True)
        self._product_fft = RealFFT(n, 3, batch=3, threads=threads, truncated=True)

    # ------------------------------------------------------------ parameters
    @classmethod
    def check_parameters(cls, values: Mapping[str, Any]) -> None:
        """Nothing to cross-check (each key has its own range)."""

    @classmethod
    def from_parameters(cls, grid: SpectralGrid, values: Mapping[str, Any]) -> "Velocity3D":
        """The equation and its constant-power forcing (none if ``injection_rate`` is 0)."""
        forcing = None if values["injection_rate"] == 0 else ConstantPowerForcing(
            grid, values["injection_rate"], values["injection_k_max"])
        return cls(grid, values["nu"], values["alpha"], forcing, values["threads"])

    # ----------------------------------------------------------- explicit terms
    def _fields(self, state_hat: np.ndarray) -> np.ndarray:
        fft = self._fields_fft
        _spectral_fields(state_hat, *self._k, self._keep[0], self._keep[1], self._scale, fft.spectral)
        fft.backward()
        return fft.physical

    def _finish(self, state_hat: np.ndarray, out: np.ndarray) -> np.ndarray:
        _cross(self._fields_fft.physical, self._product_fft.physical)
        self._product_fft.forward()
        _project(self._product_fft.spectral, *self._k, self._keep[0], self._keep[1], self._kept_z,
                 self._inv_k2, out)
        if self.forcing is not None:
            self.forcing.add_to(out, state_hat)
        return out

    def explicit_terms(self, state_hat: np.ndarray, t: float, out: np.ndarray) -> np.ndarray:
        """``out ← P[u × ω]`` (dealiased) ``+ f`` at ``state_hat``; ``t`` unused."""
        self._fields(state_hat)
        return self._finish(state_hat, out)

    def explicit_terms_and_fields(self, state_hat: np.ndarray, out: np.ndarray) -> np.ndarray:
        """``out ← N(state_hat)``; returns physical ``[u_x, u_y, u_z, ω_x, ω_y, ω_z]``.

        The fields are the inverse transforms ``N`` is made of (a view of a
        buffer, valid until the next evaluation): handing them out is free.
        """
        fields = self._fields(state_hat)
        self._finish(state_hat, out)
        return fields

    def vorticity_from_fields(self, fields: np.ndarray) -> np.ndarray:
        """``ω`` of the sampling fields ``[u, ω]``: shape ``(3, n, n, n)``."""
        return fields[3:]

    # ------------------------------------------------------------ conversions
    def velocity_hat(self, state_hat: np.ndarray) -> np.ndarray:
        """``û`` (the state itself)."""
        return state_hat

    def vorticity_hat(self, state_hat: np.ndarray) -> np.ndarray:
        """``ω̂ = i k × û``, shape ``(3, n, n, n//2+1)``."""
        kx, ky, kz = self.grid.k
        ux, uy, uz = state_hat
        return 1j * np.stack([ky * uz - kz * uy, kz * ux - kx * uz, kx * uy - ky * ux])

    def state_from_velocity_hat(self, velocity_hat: np.ndarray) -> np.ndarray:
        """Project ``û`` on solenoidal fields, dealias, zero mean."""
        g = self.grid
        k = g.k
        div = sum(k[i] * velocity_hat[i] for i in range(3)) * g.inv_k2
        u = np.stack([(velocity_hat[i] - k[i] * div) * g.dealias for i in range(3)])
        u[:, 0, 0, 0] = 0.0
        return u

    def analytic_velocity(self, name: str) -> np.ndarray:
        """``taylor_green`` ``(sin x cos y cos z, −cos x sin y cos z, 0)`` or ``abc``
        (Arnold–Beltrami–Childress, A = B = C = 1: ``(sin z + cos y, sin x + cos z, sin y + cos x)``, ω = u)."""
        x, y, z = self.grid.coordinates()
        if name == "taylor_green":
            return np.stack([np.sin(x) * np.cos(y) * np.cos(z), -np.cos(x) * np.sin(y) * np.cos(z),
                             np.zeros_like(x)])
        if name == "abc":
            return np.stack([np.sin(z) + np.cos(y), np.sin(x) + np.cos(z), np.sin(y) + np.cos(x)])
        raise ValueError(f"no analytic 3D flow {name!r}; known: {', '.join(self.ANALYTIC_FLOWS)}")

    def injection_rate(self, state_hat: np.ndarray) -> float:
        """``⟨u·f⟩`` (``ε`` when the forced shells carry energy, 0 without forcing)."""
        return 0.0 if self.forcing is None else self.forcing.injection_rate(state_hat)
