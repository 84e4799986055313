"""Flow diagnostics from the spectral state, with the paper's definitions.

With ``û_k`` and ``ω̂_k`` the rfft coefficients on an ``n^d`` grid and
``w_k`` the rfft multiplicity (:attr:`~.grid.SpectralGrid.weight`), sums run
over the full spectrum (``Σ_k → Σ w_k`` on the stored half):

- energy ``E = ½⟨|u|²⟩ = ½ Σ_k |û_k|² / n^{2d}``; shell spectrum
  ``E(k) = ½ Σ_{round|k'| = k} |û_{k'}|² / n^{2d}``, so ``Σ_k E(k) = E``;
- enstrophy ``Z = ½⟨|ω|²⟩``;
- ``u_rms = ⟨|u|²⟩^½ = (2E)^½`` (all components, as in the paper),
  ``ω_rms = ⟨|ω|²⟩^½``, ``τ_Ω = 1/ω_rms``;
- Taylor microscale ``λ = [Σ_k k² E(k) / Σ_k E(k)]^{-½}`` (the paper's
  definition; the sums use each mode's exact ``|k|²``), Reynolds number
  ``R_λ = u_rms λ / ν``. For incompressible periodic flow ``Σ k² E = Z``,
  so ``λ = u_rms/ω_rms`` and ``R_λ = u_rms²/(ω_rms ν)``;
- dissipation: viscous ``ε_ν = 2ν Σ k² E = ν⟨|ω|²⟩``, friction
  ``ε_α = 2αE``; in 2D also the enstrophy dissipation ``β_ν = ν⟨|∇ω|²⟩``,
  ``β_α = 2αZ``;
- Kolmogorov length ``η = (ν³/ε_ν)^{1/4}`` and resolution ``k_max η`` with
  ``k_max = n/3`` (2/3 rule); in 2D also the enstrophy-cascade dissipation
  length ``η_ω = (ν³/β_ν)^{1/6}`` and ``k_max η_ω``.
"""

from __future__ import annotations

import math

import numpy as np

from .grid import SpectralGrid

__all__ = ["energy", "spectrum", "flow_statistics", "RunningAverage", "AVERAGED_KEYS"]


def _power(grid: SpectralGrid, field_hat: np.ndarray) -> np.ndarray:
    """``Σ_components w |f̂|² / n^{2d}`` per stored mode (so that the sum is ⟨|f|²⟩)."""
    f = field_hat.reshape((-1,) + grid.spectral_shape)
    p = np.sum(f.real**2 + f.imag**2, axis=0)
    return grid.weight * p / grid.normalisation**2


def energy(grid: SpectralGrid, velocity_hat: np.ndarray) -> float:
    """Kinetic energy ``½⟨|u|²⟩`` of ``velocity_hat`` (shape ``(dim, *spectral_shape)``)."""
    return 0.5 * float(np.sum(_power(grid, velocity_hat)))


def spectrum(grid: SpectralGrid, velocity_hat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Shell-summed energy spectrum ``(k, E(k))``, ``k = 0, 1, …``; ``Σ E(k) = E``."""
    e = 0.5 * _power(grid, velocity_hat)
    e_k = np.bincount(grid.shell.ravel(), weights=e.ravel())
    return np.arange(e_k.size, dtype=float), e_k


def flow_statistics(grid: SpectralGrid, velocity_hat: np.ndarray, vorticity_hat: np.ndarray,
                    nu: float, alpha: float) -> dict[str, float]:
    """The scalar diagnostics of the module docstring (without injection rate, time, dt)."""
    pu = _power(grid, velocity_hat)
    pw = _power(grid, vorticity_hat)
    e = 0.5 * float(np.sum(pu))
    z = 0.5 * float(np.sum(pw))
    k2e = 0.5 * float(np.sum(grid.k2 * pu))
    u_rms = math.sqrt(2.0 * e)
    omega_rms = math.sqrt(2.0 * z)
    lam = math.sqrt(e / k2e) if k2e > 0 else math.inf
    eps_nu = 2.0 * nu * k2e
    eta = (nu**3 / eps_nu) ** 0.25 if eps_nu > 0 else math.inf
    out = {
        "energy": e,
        "enstrophy": z,
        "u_rms": u_rms,
        "omega_rms": omega_rms,
        "tau_omega": 1.0 / omega_rms if omega_rms > 0 else math.inf,
        "taylor_microscale": lam,
        "reynolds_lambda": u_rms * lam / nu,
        "dissipation_viscous": eps_nu,
        "dissipation_friction": 2.0 * alpha * e,
        "kolmogorov_length": eta,
        "kmax_eta": grid.k_max * eta,
    }
    if grid.dim == 2:
        beta_nu = nu * float(np.sum(grid.k2 * pw))
        eta_w = (nu**3 / beta_nu) ** (1.0 / 6.0) if beta_nu > 0 else math.inf
        out.update({
            "enstrophy_dissipation_viscous": beta_nu,
            "enstrophy_dissipation_friction": 2.0 * alpha * z,
            "kmax_eta_enstrophy": grid.k_max * eta_w,
        })
    else:
        w = grid.weight / grid.normalisation**2
        helicity = float(np.sum(w * np.sum((velocity_hat.conj() * vorticity_hat).real, axis=0)))
        out["helicity"] = helicity
    return out


#: Diagnostics averaged into a flow's reference statistics.
AVERAGED_KEYS = ("u_rms", "omega_rms", "reynolds_lambda", "taylor_microscale", "energy",
                 "enstrophy", "injection_rate", "dissipation_viscous", "dissipation_friction",
                 "kmax_eta", "dt")


class RunningAverage:
    """Time-weighted means of scalar diagnostics over an averaging window.

    Each sample is weighted by the time elapsed since the previous one (the
    first by the step it follows), so unequal steps are accounted for.
    """

    def __init__(self, keys: tuple[str, ...] = AVERAGED_KEYS) -> None:
        self.keys = keys
        self.sums = dict.fromkeys(keys, 0.0)
        self.squares = dict.fromkeys(keys, 0.0)
        self.weight = 0.0
        self.samples = 0

    def add(self, values: dict[str, float], weight: float) -> None:
        for key in self.keys:
            v = float(values[key])
            self.sums[key] += weight * v
            self.squares[key] += weight * v * v
        self.weight += weight
        self.samples += 1

    def result(self) -> dict[str, float]:
        """Means, standard deviations (``<key>_std``), the window length and sample count."""
        if self.weight <= 0:
            raise ValueError("no samples averaged")
        out: dict[str, float] = {}
        for key in self.keys:
            mean = self.sums[key] / self.weight
            var = max(self.squares[key] / self.weight - mean * mean, 0.0)
            out[key] = mean
            out[key + "_std"] = math.sqrt(var)
        out["tau_omega"] = 1.0 / out["omega_rms"]
        out["averaging_time"] = self.weight
        out["samples"] = float(self.samples)
        return out
