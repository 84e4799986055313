"""Diagnostics on fields with a known spectrum: energy, E(k), λ, R_λ, rms values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from turbswim_ros.core.diagnostics import RunningAverage, energy, flow_statistics, spectrum
from turbswim_ros.core.grid import SpectralGrid


def _hat(field: np.ndarray, dim: int) -> np.ndarray:
    return np.fft.rfftn(field, axes=tuple(range(1, dim + 1)))


def test_two_dimensional_known_spectrum():
    """ψ = a cos(3x) + b sin(4x + 3y): shells 3 and 5 hold a²·9/4 and b²·25/4."""
    n, nu = 32, 0.01
    g = SpectralGrid(n, 2)
    x, y = g.coordinates()
    a, b = 0.7, 0.4
    u = np.stack([3 * b * np.cos(4 * x + 3 * y), 3 * a * np.sin(3 * x) - 4 * b * np.cos(4 * x + 3 * y)])
    # u = (∂yψ, −∂xψ); ω = −∇²ψ
    omega = 9 * a * np.cos(3 * x) + 25 * b * np.sin(4 * x + 3 * y)
    u_hat, w_hat = _hat(u, 2), _hat(omega[None], 2)
    k, e_k = spectrum(g, u_hat)
    expected = np.zeros_like(e_k)
    expected[3], expected[5] = a**2 * 9 / 4, b**2 * 25 / 4
    assert np.allclose(e_k, expected, atol=1e-13), "E(k) must put each mode's energy in its |k| shell"
    stats = flow_statistics(g, u_hat, w_hat, nu, 0.1)
    mean_u2 = float(np.mean(np.sum(u**2, axis=0)))
    assert stats["energy"] == pytest.approx(0.5 * mean_u2, rel=1e-13), "Parseval: E = ½⟨|u|²⟩"
    assert stats["u_rms"] == pytest.approx(math.sqrt(mean_u2), rel=1e-13), "u_rms = ⟨|u|²⟩^½"
    assert stats["omega_rms"] == pytest.approx(math.sqrt(np.mean(omega**2)), rel=1e-13), "ω_rms = ⟨ω²⟩^½"
    lam = math.sqrt(np.sum(e_k) / np.sum(k**2 * e_k))
    assert stats["taylor_microscale"] == pytest.approx(lam, rel=1e-12), "λ = [Σk²E/ΣE]^(-½)"
    assert stats["reynolds_lambda"] == pytest.approx(stats["u_rms"] * lam / nu, rel=1e-12), "R_λ = u_rms λ/ν"
    assert stats["taylor_microscale"] == pytest.approx(stats["u_rms"] / stats["omega_rms"], rel=1e-12), \
        "incompressible periodic flow: λ = u_rms/ω_rms"
    assert stats["dissipation_viscous"] == pytest.approx(nu * np.mean(omega**2), rel=1e-12), \
        "viscous dissipation ε = ν⟨ω²⟩"
    assert stats["dissipation_friction"] == pytest.approx(2 * 0.1 * stats["energy"], rel=1e-13), \
        "friction dissipation = 2αE"
    eta = (nu**3 / stats["dissipation_viscous"]) ** 0.25
    assert stats["kmax_eta"] == pytest.approx(n / 3 * eta, rel=1e-12), "k_max η with k_max = n/3"


def test_three_dimensional_abc_flow_statistics():
    """ABC flow (A = B = C = 1, k = 1): all energy in shell 1, ω = u, helicity 2E."""
    n = 16
    g = SpectralGrid(n, 3)
    x, y, z = g.coordinates()
    u = np.stack([np.sin(z) + np.cos(y), np.sin(x) + np.cos(z), np.sin(y) + np.cos(x)])
    u_hat = _hat(u, 3)
    k, e_k = spectrum(g, u_hat)
    assert e_k[1] == pytest.approx(1.5, rel=1e-13) and abs(e_k.sum() - 1.5) < 1e-13, \
        "ABC energy (3/2) must sit in shell 1"
    stats = flow_statistics(g, u_hat, u_hat, 0.002, 0.0)
    assert stats["helicity"] == pytest.approx(3.0, rel=1e-13), "Beltrami flow ω = u: helicity ⟨u·ω⟩ = 2E"
    assert stats["taylor_microscale"] == pytest.approx(1.0, rel=1e-13), "λ = 1 for a k = 1 field"
    assert stats["u_rms"] == pytest.approx(math.sqrt(3.0), rel=1e-13), "u_rms = ⟨|u|²⟩^½ (all components)"
    assert energy(g, u_hat) == pytest.approx(1.5, rel=1e-13), "energy() = ½⟨|u|²⟩"


def test_running_average_weights_by_time():
    avg = RunningAverage(keys=("u_rms", "omega_rms"))
    avg.add({"u_rms": 1.0, "omega_rms": 2.0}, 1.0)
    avg.add({"u_rms": 4.0, "omega_rms": 2.0}, 3.0)
    out = avg.result()
    assert out["u_rms"] == pytest.approx(3.25), "averages must be weighted by the time each sample spans"
    assert out["u_rms_std"] == pytest.approx(math.sqrt(0.25 * 1 + 0.75 * 16 - 3.25**2)), "weighted std"
    assert out["tau_omega"] == pytest.approx(0.5) and out["averaging_time"] == 4.0, \
        "τ_Ω = 1/⟨ω_rms⟩ and the window length"
