"""The velocity gradient ∂u_i/∂x_j of the flow: exact on Fourier modes, consistent with u and ω.

* Taylor–Green (2D, 3D) and ABC (3D): the spectral gradient equals the
  analytic one at the collocation points to round-off.
* A random solenoidal field: the trace (∇·u) vanishes to round-off, the
  antisymmetric part is the flow's own vorticity, and a fourth-order finite
  difference of the velocity field converges to it like h⁴.
* Sampling interpolates the gradient fields like u (bilinear/trilinear).
"""

from __future__ import annotations

import numpy as np
import pytest

from turbswim_ros.core.flow import Flow
from turbswim_ros.core.sampling import interpolate


def make_flow(dim: int, n: int, initial: str, **extra) -> Flow:
    unforced = {"forcing_power": 0.0} if dim == 2 else {"injection_rate": 0.0}
    return Flow({"dimension": dim, "n": n, "initial_condition": initial, **unforced, **extra})


def analytic_gradient(dim: int, initial: str, coordinates, amplitude: float) -> np.ndarray:
    """(dim·dim, ...) rows i·dim + j of ∂u_i/∂x_j of the analytic initial conditions."""
    if dim == 2:
        x, y = coordinates
        grad = [np.cos(x) * np.cos(y), -np.sin(x) * np.sin(y), np.sin(x) * np.sin(y), -np.cos(x) * np.cos(y)]
    elif initial == "taylor_green":
        x, y, z = coordinates
        sx, cx, sy, cy, sz, cz = np.sin(x), np.cos(x), np.sin(y), np.cos(y), np.sin(z), np.cos(z)
        zero = np.zeros_like(x)
        grad = [cx * cy * cz, -sx * sy * cz, -sx * cy * sz,
                sx * sy * cz, -cx * cy * cz, cx * sy * sz,
                zero, zero, zero]
    else:                                              # abc: (sin z + cos y, sin x + cos z, sin y + cos x)
        x, y, z = coordinates
        zero = np.zeros_like(x)
        grad = [zero, -np.sin(y), np.cos(z),
                np.cos(x), zero, -np.sin(z),
                -np.sin(x), np.cos(y), zero]
    return amplitude * np.stack(grad)


@pytest.mark.parametrize("dim, n, initial", [(2, 16, "taylor_green"), (3, 8, "taylor_green"), (3, 8, "abc")])
def test_gradient_of_analytic_flows_is_exact(dim, n, initial):
    flow = make_flow(dim, n, initial)
    coordinates = flow.grid.coordinates()
    shape_only = analytic_gradient(dim, initial, coordinates, 1.0)
    # the flow rescales the analytic field to its initial energy: recover the amplitude from u itself
    u_unit = flow.equation.analytic_velocity(initial)
    amplitude = float(np.sum(flow.velocity() * u_unit) / np.sum(u_unit * u_unit))
    got = flow.velocity_gradient_fields()
    np.testing.assert_allclose(got, amplitude * shape_only, rtol=0, atol=1e-12 * max(1.0, amplitude),
                               err_msg=f"∂u_i/∂x_j of {initial} ({dim}D) must be exact on its Fourier modes")


@pytest.mark.parametrize("dim, n", [(2, 64), (3, 24)])
def test_gradient_of_a_random_field_is_solenoidal_carries_the_vorticity_and_matches_differences(dim, n):
    flow = make_flow(dim, n, "noise", initial_peak_wavenumber=1.5, seed=3)
    grad = flow.velocity_gradient_fields().reshape((dim, dim) + (n,) * dim)
    scale = float(np.sqrt(np.mean(grad ** 2)))
    trace = sum(grad[i, i] for i in range(dim))
    assert np.abs(trace).max() < 1e-11 * scale, "∇·u from the gradient must vanish (incompressible)"
    omega = flow.vorticity()
    if dim == 2:
        np.testing.assert_allclose(grad[1, 0] - grad[0, 1], omega, rtol=0, atol=1e-11 * scale,
                                   err_msg="ω = ∂x u_y − ∂y u_x")
    else:
        curl = np.stack([grad[2, 1] - grad[1, 2], grad[0, 2] - grad[2, 0], grad[1, 0] - grad[0, 1]])
        np.testing.assert_allclose(curl, omega, rtol=0, atol=1e-11 * scale, err_msg="ω = ∇ × u")
    u, h = flow.velocity(), flow.grid.dx

    def difference(j: int, m: int) -> np.ndarray:     # 4th-order central difference, spacing m·h
        return (8 * (np.roll(u, -m, axis=1 + j) - np.roll(u, m, axis=1 + j))
                - (np.roll(u, -2 * m, axis=1 + j) - np.roll(u, 2 * m, axis=1 + j))) / (12 * m * h)
    for j in range(dim):
        fine, coarse = (np.abs(difference(j, m) - grad[:, j]).max() / scale for m in (1, 2))
        assert fine < 2e-2, f"∂u/∂x_{j}: spectral and 4th-order differences differ by {fine:.2e} (rms units)"
        assert coarse / fine > 10, (f"∂u/∂x_{j}: the difference to finite differences must shrink like h⁴ "
                                    f"(×16 from 2h to h), got ×{coarse / fine:.1f}")


@pytest.mark.parametrize("dim, n", [(2, 16), (3, 8)])
def test_sampled_gradient_interpolates_the_gradient_fields(dim, n):
    flow = make_flow(dim, n, "noise", seed=1)
    positions = np.random.default_rng(4).uniform(-3.0, 10.0, size=(50, dim))
    got = flow.sample_velocity_gradient(positions)
    want = interpolate(flow.velocity_gradient_fields(), positions, flow.length).reshape(50, dim, dim)
    assert got.shape == (50, dim, dim) and np.array_equal(got, want)
    grid_point = np.zeros((1, dim))
    np.testing.assert_allclose(flow.sample_velocity_gradient(grid_point)[0].ravel(),
                               flow.velocity_gradient_fields()[(slice(None),) + (0,) * dim], atol=1e-14)


def test_the_gradient_follows_the_flow_from_step_to_step():
    flow = make_flow(2, 16, "noise", seed=2)
    before = flow.velocity_gradient_fields().copy()
    flow.step(0.01)
    after = flow.velocity_gradient_fields()
    assert not np.array_equal(before, after), "a step must invalidate the cached gradient"
