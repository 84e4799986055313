"""2D physics: the vorticity–stream-function equation (eq. (1) of the paper).

    ∂t ω + u·∇ω = ν ∇²ω − α ω + F_ω,   ω = −∇²ψ,   u = (∂y ψ, −∂x ψ)

on the periodic box, pseudospectrally (Canuto et al., *Spectral methods*).
The state is ``vorticity_hat`` (rfft of ω, shape ``(n, n//2+1)``). The
stiff part is diagonal, ``L = −(ν k² + α)``, and handled exactly by the time
scheme; :meth:`Vorticity2D.explicit_terms` returns the explicit terms
``−(u·∇ω)`` (2/3-dealiased) ``+ F_ω``.

The advection is taken in Basdevant's form (J. Comput. Phys. 50, 209, 1983),

    u·∇ω = ∂x∂y (v² − u²) + (∂x² − ∂y²)(u v),

which follows from ∇·u = 0 and ω = ∂x v − ∂y u. The 2/3 rule makes the grid
products alias-free on the kept modes, so this form, the flux form ∇·(u ω)
and the advective form give the same truncated term up to rounding. It needs
the fewest transforms: two inverse (u, v) and two forward (u v, v² − u²) an
evaluation. The first evaluation of a step also transforms ω, because the
swimmers sample [u, v, ω] at the start of each step
(:meth:`Vorticity2D.explicit_terms_and_fields` returns those fields with the
explicit terms): 5 + 4 + 4 = 13 real FFTs an RK3 step, against 15 in flux form
(3 inverse u, v, ω and 2 forward u ω, v ω at every stage) and 16 in advective
form (u, v, ∂xω, ∂yω inverse at every stage, plus ω for the swimmers).
"""

from __future__ import annotations

from typing import Any, ClassVar, Mapping

import numba
import numpy as np

from .fft import RealFFT
from .forcing import BandOUForcing
from .grid import SpectralGrid
from .params import Parameter, ParameterError

__all__ = ["Vorticity2D"]


@numba.njit(cache=True, nogil=True)
def _spectral_fields(w_hat, kx, ky, inv_k2, scale, out):
    """out ← scale · [u, v(, ω)] in spectral space, from ω̂ (u = ∂y ψ, v = −∂x ψ, ψ̂ = ω̂/k²);
    ω only where ``out`` holds three fields."""
    n, m = w_hat.shape
    with_vorticity = out.shape[0] > 2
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


@numba.njit(cache=True, nogil=True)
def _shear_spectra(w_hat, kx, ky, inv_k2, scale, out):
    """out ← scale · [∂x u_x, ∂y u_x] in spectral space: −kx ky ψ̂, −ky² ψ̂ (ψ̂ = ω̂/k², u_x = ∂y ψ)."""
    n, m = w_hat.shape
    for i in range(n):
        a = kx[i]
        for j in range(m):
            b = ky[j]
            p = w_hat[i, j] * inv_k2[i, j] * scale
            out[0, i, j] = -a * b * p
            out[1, i, j] = -b * b * p


@numba.njit(cache=True, nogil=True)
def _products(fields, out):
    """out ← [u v, v² − u²] (physical): the products whose derivatives make u·∇ω (Basdevant)."""
    n0, n1 = out.shape[1], out.shape[2]
    for i in range(n0):
        for j in range(n1):
            u, v = fields[0, i, j], fields[1, i, j]
            out[0, i, j] = u * v
            out[1, i, j] = (v - u) * (v + u)


@numba.njit(cache=True, nogil=True)
def _tendency(products_hat, kx, ky, keep_x, keep_y, forcing_hat, with_forcing, out):
    """out ← −P[(ky² − kx²)(u v)^ − kx ky (v² − u²)^] (2/3 rule, zero mean) + F_ω.

    (u·∇ω)^ = −kx ky (v² − u²)^ − (kx² − ky²)(u v)^, the transform of Basdevant's form.
    """
    n, m = out.shape
    for i in range(n):
        a = kx[i]
        for j in range(m):
            if keep_x[i] and keep_y[j]:
                b = ky[j]
                v = (a * a - b * b) * products_hat[0, i, j] + (a * b) * products_hat[1, i, j]
                if with_forcing:
                    v += forcing_hat[i, j]
                out[i, j] = v
            else:
                out[i, j] = 0.0
    out[0, 0] = 0.0


class Vorticity2D:
    """Linear operator and explicit terms of the 2D vorticity equation, with its band forcing.

    Implements :class:`~.time_stepping.Equation`; its own parameters are
    those of the forcing :class:`~.forcing.BandOUForcing` (:attr:`PARAMETERS`).
    """

    PARAMETERS: ClassVar[tuple[Parameter, ...]] = (
        Parameter("forcing_k_min", 3.0, "lowest forced wavenumber |k| of the random band forcing",
                  unit="2π/L", low=1.0),
        Parameter("forcing_k_max", 5.0, "highest forced wavenumber |k| of the random band forcing",
                  unit="2π/L", low=1.0),
        Parameter("forcing_power", 0.04, "nominal energy injection rate P of the band forcing "
                  "(white-noise limit; the measured rate is the diagnostic injection_rate; 0: unforced)",
                  unit="length²/time³", low=0.0),
        Parameter("forcing_correlation_time", 0.05, "Ornstein–Uhlenbeck correlation time τ_f "
                  "of the band forcing", unit="time", low=0.0, low_open=True),
    )
    #: The paper's 2D table is the shared defaults themselves.
    DEFAULTS: ClassVar[Mapping[str, Any]] = {}
    DEFAULT_SCHEME: ClassVar[str] = "rk3"
    ANALYTIC_FLOWS: ClassVar[tuple[str, ...]] = ("taylor_green",)

    def __init__(self, grid: SpectralGrid, nu: float, alpha: float,
                 forcing: BandOUForcing | None = None, threads: int = 1) -> None:
        if grid.dim != 2:
            raise ValueError("Vorticity2D needs a 2D grid")
        self.grid, self.nu, self.alpha, self.forcing = grid, float(nu), float(alpha), forcing
        self.linear = -(self.nu * grid.k2 + self.alpha)
        self.state_shape = grid.spectral_shape
        self._kx, self._ky = grid.k_axes
        self._keep_x, self._keep_y = grid.kept_axes
        self._inv_k2 = np.ascontiguousarray(grid.inv_k2)
        self._scale = 1.0 / grid.normalisation
        n = grid.n
        # u, v, ω at the start of a step (the sampling fields, kept until the next step), u, v at the
        # later stages (truncated transforms: every field here is 2/3-dealiased, or dealiased right after)
        self._start_fft = RealFFT(n, 2, batch=3, threads=threads, truncated=True)
        self._stage_fft = RealFFT(n, 2, batch=2, threads=threads, truncated=True)
        self._products_fft = RealFFT(n, 2, batch=2, threads=threads, truncated=True)  # u v, v² − u²
        self._no_forcing = np.zeros((1, 1), dtype=complex)
        self._gradient_fft: RealFFT | None = None       # planned on first use (velocity_gradient)

    # ------------------------------------------------------------ parameters
    @classmethod
    def check_parameters(cls, values: Mapping[str, Any]) -> None:
        """The forcing band must not be empty: ``forcing_k_min <= forcing_k_max``."""
        if values["forcing_k_min"] > values["forcing_k_max"]:
            raise ParameterError(f"parameter 'forcing_k_min' = {values['forcing_k_min']} is invalid: "
                                 f"allowed at most forcing_k_max = {values['forcing_k_max']}")

    @classmethod
    def from_parameters(cls, grid: SpectralGrid, values: Mapping[str, Any]) -> "Vorticity2D":
        """The equation and its band forcing (none if ``forcing_power`` is 0) from resolved flow parameters.

        The band must start below the dealiasing cut-off ``n/3``, which only
        the grid knows (hence checked here, not in :meth:`check_parameters`).
        """
        k_cut = grid.k_max
        if values["forcing_k_min"] >= k_cut:
            raise ParameterError(f"parameter 'forcing_k_min' = {values['forcing_k_min']} is invalid: "
                                 f"allowed below the dealiasing cut-off n/3 = {k_cut:g}")
        forcing = None if values["forcing_power"] == 0 else BandOUForcing(
            grid, values["forcing_k_min"], values["forcing_k_max"], values["forcing_power"],
            values["forcing_correlation_time"])
        return cls(grid, values["nu"], values["alpha"], forcing, values["threads"])

    # ----------------------------------------------------------- explicit terms
    def explicit_terms(self, state_hat: np.ndarray, t: float, out: np.ndarray) -> np.ndarray:
        """``out ← −u·∇ω`` (dealiased) ``+ F_ω`` at ``state_hat``; ``t`` unused (F_ω is step-constant)."""
        self._evaluate(self._stage_fft, state_hat, out)
        return out

    def explicit_terms_and_fields(self, state_hat: np.ndarray, out: np.ndarray) -> np.ndarray:
        """``out ← N(state_hat)``; returns physical ``[u, v, ω]`` (a view of a buffer of its own, valid
        until the next call: the stages' :meth:`explicit_terms` leave it alone).

        Two of the three inverse transforms (u, v) are the ones the advection needs; ω is for the swimmers.
        """
        return self._evaluate(self._start_fft, state_hat, out)

    def _evaluate(self, fft: RealFFT, state_hat: np.ndarray, out: np.ndarray) -> np.ndarray:
        products = self._products_fft
        _spectral_fields(state_hat, self._kx, self._ky, self._inv_k2, self._scale, fft.spectral)
        fields = fft.backward()
        _products(fields, products.physical)
        products.forward()
        forcing = self.forcing
        _tendency(products.spectral, self._kx, self._ky, self._keep_x, self._keep_y,
                  forcing.vorticity_hat if forcing is not None else self._no_forcing,
                  forcing is not None, out)
        return fields

    def velocity_gradient(self, state_hat: np.ndarray, vorticity: np.ndarray) -> np.ndarray:
        """Physical ``∂u_i/∂x_j`` ``(4, n, n)``, row ``2i + j``, from two inverse transforms.

        ``∂x u_x`` and ``∂y u_x`` are transformed; incompressibility and the
        physical ``vorticity`` (ω = ∂x u_y − ∂y u_x) give ``∂y u_y = −∂x u_x``
        and ``∂x u_y = ω + ∂y u_x``.
        """
        if self._gradient_fft is None:
            self._gradient_fft = RealFFT(self.grid.n, 2, batch=2, truncated=True)
        fft = self._gradient_fft
        _shear_spectra(state_hat, self._kx, self._ky, self._inv_k2, self._scale, fft.spectral)
        shear = fft.backward()
        gradient = np.empty((4, *shear.shape[1:]))
        gradient[0], gradient[1] = shear[0], shear[1]
        np.add(vorticity, shear[1], out=gradient[2])
        np.negative(shear[0], out=gradient[3])
        return gradient

    def vorticity_from_fields(self, fields: np.ndarray) -> np.ndarray:
        """``ω`` of the sampling fields ``[u, v, ω]``: shape ``(n, n)``."""
        return fields[2]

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

    def analytic_velocity(self, name: str) -> np.ndarray:
        """``taylor_green``: ``u = (sin x cos y, −cos x sin y)``, a steady Euler flow (k² = 2)."""
        if name != "taylor_green":
            raise ValueError(f"no analytic 2D flow {name!r}; known: {', '.join(self.ANALYTIC_FLOWS)}")
        x, y = self.grid.coordinates()
        return np.stack([np.sin(x) * np.cos(y), -np.cos(x) * np.sin(y)])

    def injection_rate(self, state_hat: np.ndarray) -> float:
        """``⟨u·f⟩`` of the forcing at ``state_hat`` (0 without forcing)."""
        return 0.0 if self.forcing is None else self.forcing.injection_rate(state_hat)
