"""Large-scale forcing: random band forcing in 2D, constant energy injection in 3D.

2D — :class:`BandOUForcing` (random forcing of ``F_ω`` in eq. (1) of the paper).
Every Fourier mode of the vorticity forcing with ``k_min ≤ |k| ≤ k_max``
(and kept by the 2/3 rule) carries an independent complex
Ornstein–Uhlenbeck amplitude ``φ_k`` (normalised Fourier coefficient, so
``F_ω(x) = Σ_k φ_k e^{ik·x}``) with variance ``⟨|φ_k|²⟩ = s²`` and
correlation time ``τ_f``: ``⟨φ_k(t) φ_k*(t')⟩ = s² e^{-|t−t'|/τ_f}``
(as in e.g. Eswaran & Pope 1988, *Comput. Fluids* 16, 257, in 2D).
``φ_{-k} = φ_k*`` keeps the forcing real. The amplitude is set by the
*nominal power* ``P = s² τ_f Σ_band 1/k²``, the energy injection rate into a
flow that does not react within ``τ_f`` (white-noise limit): the measured
injection rate ``⟨u·f⟩ = Σ_k Re(ψ_k* φ_k)`` (with ``ψ_k = ω_k/k²``) is a
diagnostic and approaches ``P`` when ``τ_f`` is short compared with the
eddy time at the forcing scale.

The forcing is held constant during a time step: at the start of step ``n``
it equals the OU process at ``t_n``; after the step it is advanced by the
exact OU transition over the step just made,
``φ ← φ e^{−dt/τ_f} + s (1 − e^{−2dt/τ_f})^{½} ξ``, ``ξ`` complex normal of
unit variance. The process starts in its stationary distribution. Random
numbers come only from the ``numpy.random.Generator`` passed in (the same
number of draws every step).

3D — :class:`ConstantPowerForcing`: ``f_k = ε u_k / (2 E_f)`` on the shells
``0 < |k| ≤ k_f``, where ``E_f`` is the kinetic energy of those shells, so the
injection rate ``⟨u·f⟩ = ε`` exactly at every evaluation (e.g. Lamorgese,
Caughey & Pope 2005, *Phys. Fluids* 17, 015106). The force is solenoidal
because ``u`` is, and it is deterministic.

Both have the :class:`Forcing` interface the flow drives (start, advance,
state for save/load, measured injection rate); each equation builds its own
from its parameters (:meth:`~.flow2d.Vorticity2D.from_parameters`,
:meth:`~.flow3d.Velocity3D.from_parameters`).
"""

from __future__ import annotations

import math
from typing import Any, Protocol, runtime_checkable

import numpy as np

from .grid import SpectralGrid

__all__ = ["Forcing", "BandOUForcing", "ConstantPowerForcing"]


@runtime_checkable
class Forcing(Protocol):
    """What the flow asks of a forcing; its random numbers come only from the generator passed in."""

    def start(self, rng: np.random.Generator) -> None:
        """Draw the initial forcing (from its stationary distribution)."""

    def advance(self, dt: float, rng: np.random.Generator) -> None:
        """Advance the forcing over the step ``dt`` just made."""

    def injection_rate(self, state_hat: np.ndarray) -> float:
        """Energy injection rate ``⟨u·f⟩`` at the equation's spectral state."""

    def get_state(self) -> dict[str, Any]:
        """Arrays to save beside the flow for a bitwise restart."""

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`get_state` returned."""


class BandOUForcing:
    """Ornstein–Uhlenbeck forcing of the 2D vorticity on the band ``k_min ≤ |k| ≤ k_max``."""

    def __init__(self, grid: SpectralGrid, k_min: float, k_max: float, power: float,
                 correlation_time: float) -> None:
        if grid.dim != 2:
            raise ValueError("BandOUForcing forces the 2D vorticity equation")
        if not 0 < k_min <= k_max:
            raise ValueError(f"forcing band needs 0 < k_min <= k_max, got [{k_min}, {k_max}]")
        self.grid, self.k_min, self.k_max = grid, float(k_min), float(k_max)
        self.power, self.correlation_time = float(power), float(correlation_time)
        kabs = np.sqrt(grid.k2)
        band = grid.kept & (kabs >= k_min - 1e-12) & (kabs <= k_max + 1e-12)
        if not band.any():
            raise ValueError(f"forcing band [{k_min}, {k_max}] holds no resolved mode")
        kx = np.broadcast_to(grid.k[0], grid.spectral_shape)
        ky = np.broadcast_to(grid.k[1], grid.spectral_shape)
        # independent modes: k_y > 0, or k_y = 0 and k_x > 0; their mirrors (k_y = 0, k_x < 0)
        independent = band & ((ky > 0) | (kx > 0))
        mirror = band & (ky == 0) & (kx < 0)
        self._index = np.flatnonzero(independent)
        self._mirror = np.flatnonzero(mirror)
        self._band = np.flatnonzero(band)
        n = grid.n
        rows = (-np.rint(kx.ravel()[self._mirror]).astype(int)) % n
        self._mirror_source = np.searchsorted(self._index, rows * grid.spectral_shape[1])
        assert np.all(self._index[self._mirror_source] == rows * grid.spectral_shape[1])
        inv_k2_sum = grid.mode_sum(np.where(band, grid.inv_k2, 0.0))
        self.mode_variance = self.power / (self.correlation_time * inv_k2_sum)  # s²
        self.amplitude = np.zeros(self._index.size, dtype=complex)  # φ_k, independent modes
        self.vorticity_hat = np.zeros(grid.spectral_shape, dtype=complex)  # F_ω in rfft units

    @property
    def mode_count(self) -> int:
        """Number of independent complex amplitudes drawn per step."""
        return int(self._index.size)

    def _normal(self, rng: np.random.Generator) -> np.ndarray:
        z = rng.standard_normal((2, self._index.size))
        return (z[0] + 1j * z[1]) * math.sqrt(0.5)

    def _scatter(self) -> None:
        flat = self.vorticity_hat.reshape(-1)
        scale = self.grid.normalisation
        flat[self._index] = scale * self.amplitude
        flat[self._mirror] = np.conj(flat[self._index[self._mirror_source]])

    def start(self, rng: np.random.Generator) -> None:
        """Draw the amplitudes from the stationary distribution."""
        self.amplitude[:] = math.sqrt(self.mode_variance) * self._normal(rng)
        self._scatter()

    def advance(self, dt: float, rng: np.random.Generator) -> None:
        """Exact OU transition over ``dt`` (called after each step)."""
        decay = math.exp(-dt / self.correlation_time)
        kick = math.sqrt(self.mode_variance * (1.0 - decay * decay))
        self.amplitude *= decay
        self.amplitude += kick * self._normal(rng)
        self._scatter()

    def add_to(self, tendency_hat: np.ndarray) -> None:
        """``tendency += F_ω`` (constant during the step)."""
        tendency_hat += self.vorticity_hat

    def injection_rate(self, vorticity_hat: np.ndarray) -> float:
        """Energy injection rate ``⟨u·f⟩ = Σ_k Re(ψ_k* φ_k)`` at the current state."""
        g, band = self.grid, self._band
        flat_w = vorticity_hat.reshape(-1)[band]
        weights = g.weight.reshape(-1)[band] * g.inv_k2.reshape(-1)[band]
        total = np.sum(weights * (flat_w.conj() * self.vorticity_hat.reshape(-1)[band]).real)
        return float(total) / g.normalisation**2

    def get_state(self) -> dict[str, Any]:
        return {"forcing_amplitude": self.amplitude.copy()}

    def set_state(self, state: dict[str, Any]) -> None:
        self.amplitude[:] = state["forcing_amplitude"]
        self._scatter()


class ConstantPowerForcing:
    """``f_k = ε u_k / (2 E_f)`` on ``0 < |k| ≤ k_f``: injection rate exactly ``ε``."""

    def __init__(self, grid: SpectralGrid, injection_rate: float, k_f: float) -> None:
        if grid.dim != 3:
            raise ValueError("ConstantPowerForcing forces the 3D velocity equation")
        self.grid, self.rate, self.k_f = grid, float(injection_rate), float(k_f)
        forced = grid.kept & (grid.k2 > 0) & (grid.k2 <= k_f**2 + 1e-9)
        if not forced.any():
            raise ValueError(f"no resolved mode with 0 < |k| <= {k_f}")
        self._index = np.flatnonzero(forced)
        self._weight = grid.weight.reshape(-1)[self._index] / grid.normalisation**2

    def forced_energy(self, velocity_hat: np.ndarray) -> float:
        """Kinetic energy ``E_f`` of the forced shells."""
        u = velocity_hat.reshape(3, -1)[:, self._index]
        return 0.5 * float(np.sum(self._weight * (u.real**2 + u.imag**2)))

    def add_to(self, tendency_hat: np.ndarray, velocity_hat: np.ndarray) -> None:
        """``tendency += f`` evaluated on ``velocity_hat``."""
        energy = self.forced_energy(velocity_hat)
        if energy <= 0.0:
            return
        coefficient = self.rate / (2.0 * energy)
        flat_t = tendency_hat.reshape(3, -1)
        flat_t[:, self._index] += coefficient * velocity_hat.reshape(3, -1)[:, self._index]

    def injection_rate(self, velocity_hat: np.ndarray) -> float:
        """``⟨u·f⟩`` at ``velocity_hat``: ``ε`` unless the forced shells are at rest."""
        return self.rate if self.forced_energy(velocity_hat) > 0.0 else 0.0

    def start(self, rng: np.random.Generator) -> None:
        """Nothing to draw (deterministic forcing)."""

    def advance(self, dt: float, rng: np.random.Generator) -> None:
        """Nothing to advance (the force follows the flow)."""

    def get_state(self) -> dict[str, Any]:
        return {}

    def set_state(self, state: dict[str, Any]) -> None:
        """Nothing to restore."""
