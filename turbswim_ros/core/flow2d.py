"""2D physics: the vorticity–stream-function equation (eq. (1) of the paper).

    ∂t ω + u·∇ω = ν ∇²ω − α ω + F_ω,   ω = −∇²ψ,   u = (∂y ψ, −∂x ψ)

on the periodic box, pseudospectrally (Canuto et al., *Spectral methods*).
The state is ``vorticity_hat`` (rfft of ω, shape ``(n, n//2+1)``). The
stiff part is diagonal, ``L = −(ν k² + α)``, and handled exactly by the time
scheme; :meth:`Vorticity2D.nonlinear` returns the explicit terms
``−(u·∇ω)`` (2/3-dealiased) ``+ F_ω``.

One evaluation costs five real FFTs: four inverse (u, v, ∂xω, ∂yω, one
batched plan) and one forward (u ∂xω + v ∂yω). The evaluation at the start
of a step uses a five-field plan ``u, v, ω, ∂xω, ∂yω`` instead, whose first
three fields are exactly the stacked sampling fields the swimmers need
(:meth:`Vorticity2D.physical_fields`), so handing them out costs one FFT per
step instead of three.
"""

from __future__ import annotations

import numba
import numpy as np

from .fft import RealFFT
from .forcing import BandOUForcing
from .grid import SpectralGrid

__all__ = ["Vorticity2D"]


@numba.njit(cache=True)
def _spectral_fields(w_hat, kx, ky, inv_k2, scale, out, with_vorticity):
    """out ← scale · [u, v, (ω,) ∂xω, ∂yω] in spectral space, from ω̂."""
    n, m = w_hat.shape
    o = 3 if with_vorticity else 2
    for i in range(n):
        a = kx[i]
        for j in range(m):
            b = ky[j]
            w = w_hat[i, j] * scale
            p = w * inv_k2[i, j]
            out[0, i, j] = complex(-b * p.imag, b * p.real)        # i ky ψ
            out[1, i, j] = complex(a * p.imag, -a * p.real)        # −i kx ψ
            if with_vorticity:
                out[2, i, j] = w
            out[o, i, j] = complex(-a * w.imag, a * w.real)        # i kx ω
            out[o + 1, i, j] = complex(-b * w.imag, b * w.real)    # i ky ω


@numba.njit(cache=True)
def _advection(fields, o, out):
    """out ← u ∂xω + v ∂yω (physical), ∂ω stored at fields[o], fields[o + 1]."""
    n0, n1 = out.shape
    for i in range(n0):
        for j in range(n1):
            out[i, j] = fields[0, i, j] * fields[o, i, j] + fields[1, i, j] * fields[o + 1, i, j]


@numba.njit(cache=True)
def _tendency(product_hat, keep_x, keep_y, forcing_hat, with_forcing, out):
    """out ← −P(u·∇ω) (2/3 rule, zero mean) + F_ω."""
    n, m = out.shape
    for i in range(n):
        for j in range(m):
            if keep_x[i] and keep_y[j]:
                v = -product_hat[i, j]
                if with_forcing:
                    v += forcing_hat[i, j]
                out[i, j] = v
            else:
                out[i, j] = 0.0
    out[0, 0] = 0.0


class Vorticity2D:
    """Linear operator and explicit terms of the 2D vorticity equation."""

    n_vorticity = 1

    def __init__(self, grid: SpectralGrid, nu: float, alpha: float,
                 forcing: BandOUForcing | None = None, threads: int = 1) -> None:
        if grid.dim != 2:
            raise ValueError("Vorticity2D needs a 2D grid")
        self.grid, self.nu, self.alpha, self.forcing = grid, float(nu), float(alpha), forcing
        self.linear = -(self.nu * grid.k2 + self.alpha)
        self.state_shape = grid.spectral_shape
        self._kx = np.ascontiguousarray(grid.k[0].ravel())
        self._ky = np.ascontiguousarray(grid.k[1].ravel())
        self._inv_k2 = np.ascontiguousarray(grid.inv_k2)
        n = grid.n
        idx = np.abs(np.fft.fftfreq(n, 1.0 / n))
        self._keep_x = 3 * idx < n
        self._keep_y = 3 * np.arange(n // 2 + 1) < n
        self._scale = 1.0 / grid.normalisation
        self._stage_fft = RealFFT(n, 2, batch=4, threads=threads)
        self._start_fft = RealFFT(n, 2, batch=5, threads=threads)
        self._product_fft = RealFFT(n, 2, batch=1, threads=threads)
        self._no_forcing = np.zeros((1, 1), dtype=complex)

    # ----------------------------------------------------------- explicit terms
    def _finish(self, fields: np.ndarray, o: int, out: np.ndarray) -> np.ndarray:
        _advection(fields, o, self._product_fft.physical[0])
        self._product_fft.forward()
        forcing = self.forcing
        _tendency(self._product_fft.spectral[0], self._keep_x, self._keep_y,
                  forcing.vorticity_hat if forcing is not None else self._no_forcing,
                  forcing is not None, out)
        return out

    def nonlinear(self, state_hat: np.ndarray, t: float, out: np.ndarray) -> np.ndarray:
        """``out ← −(u·∇ω)`` (dealiased) ``+ F_ω`` at ``state_hat``; ``t`` unused (F_ω is step-constant)."""
        fft = self._stage_fft
        _spectral_fields(state_hat, self._kx, self._ky, self._inv_k2, self._scale, fft.spectral, False)
        fft.backward()
        return self._finish(fft.physical, 2, out)

    def physical_fields(self, state_hat: np.ndarray) -> np.ndarray:
        """Physical ``[u, v, ω]`` (a view of an internal buffer, valid until the next call)."""
        fft = self._start_fft
        _spectral_fields(state_hat, self._kx, self._ky, self._inv_k2, self._scale, fft.spectral, True)
        fft.backward()
        return fft.physical[:3]

    def nonlinear_from_fields(self, state_hat: np.ndarray, out: np.ndarray) -> np.ndarray:
        """Explicit terms at ``state_hat``, whose fields the last :meth:`physical_fields` computed."""
        return self._finish(self._start_fft.physical, 3, out)

    # ------------------------------------------------------------ conversions
    def velocity_hat(self, state_hat: np.ndarray) -> np.ndarray:
        """``(û, v̂)`` from ``ω̂``: ``û = i k_y ψ̂``, ``v̂ = −i k_x ψ̂``, ``ψ̂ = ω̂/k²``."""
        g = self.grid
        psi = state_hat * g.inv_k2
        return np.stack([1j * g.k[1] * psi, -1j * g.k[0] * psi])

    def vorticity_hat(self, state_hat: np.ndarray) -> np.ndarray:
        """``ω̂`` (the state itself, shape ``(1, n, n//2+1)``)."""
        return state_hat[np.newaxis]

    def state_from_velocity_hat(self, velocity_hat: np.ndarray) -> np.ndarray:
        """``ω̂ = i k_x v̂ − i k_y û``, dealiased, zero mean."""
        g = self.grid
        w = (1j * g.k[0] * velocity_hat[1] - 1j * g.k[1] * velocity_hat[0]) * g.dealias
        w[0, 0] = 0.0
        return w

    def injection_rate(self, state_hat: np.ndarray) -> float:
        """``⟨u·f⟩`` of the forcing at ``state_hat`` (0 without forcing)."""
        return 0.0 if self.forcing is None else self.forcing.injection_rate(state_hat)
