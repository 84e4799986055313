"""The periodic spectral grid: wavenumbers in rfft layout, k², 2/3 mask, shells.

``SpectralGrid(n, dim)`` describes the box ``[0, L)^dim`` with ``n``
collocation points per side and the rfft layout of its spectral fields: the
last axis holds ``k_last = 0 … n/2``, the others ``0 … n/2-1, -n/2 … -1``
(``numpy.fft`` order). The side is the constant :data:`BOX_LENGTH`
``L = 2π`` (the paper's box), so wavenumbers are integers. Everything is
computed once, when the grid is built, and shared by the equations, the
forcing and the diagnostics.

Dealiasing (Orszag's 2/3 rule): a mode is kept when every component obeys
``|k_i| < n/3``. A quadratic product of two kept
fields then aliases only onto discarded modes, so truncating the product
gives the exact Galerkin projection (which is what makes the discrete
nonlinear term conserve energy, enstrophy and helicity).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["BOX_LENGTH", "SpectralGrid"]

#: Side ``L`` of the periodic box, fixed at 2π (not a parameter): wavenumbers are integers.
BOX_LENGTH = 2.0 * math.pi


class SpectralGrid:
    """Wavenumber arrays, ``k2``, ``inv_k2``, dealias mask, shell index and coordinates.

    Attributes (spectral arrays have ``spectral_shape``, the k-component arrays
    broadcast to it):

    - ``k``: tuple of ``dim`` arrays ``k_x, k_y(, k_z)``; ``k_axes``: the same
      wavenumbers as contiguous 1D arrays (what the numba kernels loop over);
    - ``k2``: ``|k|²``; ``inv_k2``: ``1/|k|²`` with the zero mode set to 0;
    - ``dealias``: float 0/1 mask of the kept modes; ``kept``: its boolean form;
      ``kept_axes``: the 1D boolean masks ``3|k_i| < n`` per axis, whose outer
      product is ``kept``;
    - ``shell``: integer shell ``round(|k|)`` used for E(k);
    - ``weight``: multiplicity of each stored mode in the full spectrum
      (2 for ``0 < k_last < n/2``, else 1), so sums over the rfft half equal sums
      over all modes;
    - ``k_max``: the largest kept wavenumber magnitude per component, ``n/3``;
    - ``length``: the box side, :data:`BOX_LENGTH`; ``dx = L/n``.
    """

    def __init__(self, n: int, dim: int) -> None:
        if dim not in (2, 3):
            raise ValueError(f"dim must be 2 or 3, got {dim}")
        if n < 4 or n % 2:
            raise ValueError(f"n must be an even integer >= 4, got {n}")
        self.n, self.dim, self.length = n, dim, BOX_LENGTH
        self.dx = self.length / n
        self.physical_shape = (n,) * dim
        self.spectral_shape = (n,) * (dim - 1) + (n // 2 + 1,)
        full = np.fft.fftfreq(n, 1.0 / n)
        half = np.arange(n // 2 + 1, dtype=float)
        self.k_axes = tuple(half if axis == dim - 1 else full for axis in range(dim))
        self.kept_axes = tuple(3 * np.abs(values) < n for values in self.k_axes)
        components, kept = [], np.ones(self.spectral_shape, dtype=bool)
        for axis, (values, keep) in enumerate(zip(self.k_axes, self.kept_axes)):
            shape = [1] * dim
            shape[axis] = values.size
            components.append(values.reshape(shape))
            kept &= keep.reshape(shape)
        self.k = tuple(components)
        self.k2 = sum(c**2 for c in self.k) * np.ones(self.spectral_shape)
        self.inv_k2 = np.divide(1.0, self.k2, out=np.zeros_like(self.k2), where=self.k2 > 0)
        self.kept = kept
        self.dealias = self.kept.astype(float)
        self.k_max = n / 3.0
        self.shell = np.rint(np.sqrt(self.k2)).astype(np.int64)
        weight = np.full(n // 2 + 1, 2.0)
        weight[0] = 1.0
        weight[-1] = 1.0
        self.weight = np.broadcast_to(weight, self.spectral_shape).copy()
        self.x = np.arange(n) * self.dx

    def coordinates(self) -> tuple[np.ndarray, ...]:
        """Physical coordinates ``x, y(, z)`` of the collocation points, ``indexing='ij'``."""
        return tuple(np.meshgrid(*([self.x] * self.dim), indexing="ij"))

    @property
    def normalisation(self) -> float:
        """``n^dim``: ``physical = irfftn(hat)`` and ``mean(f²) = Σ weight |hat|² / n^(2 dim)``."""
        return float(self.n**self.dim)

    def mode_sum(self, values: np.ndarray) -> float:
        """Sum over the full spectrum of a real spectral array given on the rfft half."""
        return float(np.sum(self.weight * values))
