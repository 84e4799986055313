"""Both time schemes against both equations: exact linear decay, design order, φ functions;
and every equation against the whole :class:`Equation` protocol."""

from __future__ import annotations

import math

import numpy as np
import pytest

from turbswim_ros.core.flow2d import Vorticity2D
from turbswim_ros.core.flow3d import Velocity3D
from turbswim_ros.core.grid import SpectralGrid
from turbswim_ros.core.params import Parameter
from turbswim_ros.core.time_stepping import (SCHEMES as SCHEME_CLASSES, Equation, ExponentialAB2,
                                             IntegratingFactorRK3, phi_functions)

SCHEMES = {"rk3": (IntegratingFactorRK3, 3), "etd_ab2": (ExponentialAB2, 2)}

#: Every member of the protocol: its annotated attributes and its methods.
EQUATION_MEMBERS = sorted(set(Equation.__annotations__)
                          | {name for name in vars(Equation) if not name.startswith("_")})


def _equation(dim: int, nu: float, alpha: float):
    if dim == 2:
        return Vorticity2D(SpectralGrid(32, 2), nu, alpha)
    return Velocity3D(SpectralGrid(16, 3), nu, alpha)


def _single_mode(eq) -> np.ndarray:
    """One Fourier mode: an exact solution of the nonlinear equations (N = 0)."""
    g = eq.grid
    c = g.coordinates()
    if g.dim == 2:
        w = np.cos(3 * c[0] + 2 * c[1])
        return np.fft.rfftn(w)
    phase = c[0] + 2 * c[1] + 2 * c[2]  # k = (1, 2, 2), amplitude a = (2, −1, 0) ⊥ k
    u = np.stack([2 * np.sin(phase), -np.sin(phase), np.zeros_like(phase)])
    return eq.state_from_velocity_hat(np.fft.rfftn(u, axes=(1, 2, 3)))


def _smooth_field(eq, seed: int = 5) -> np.ndarray:
    """A random field on |k| <= 3, of O(1) velocity: a smooth nonlinear problem."""
    g = eq.grid
    rng = np.random.default_rng(seed)
    shape = (g.dim,) + g.physical_shape
    u_hat = np.fft.rfftn(rng.standard_normal(shape), axes=tuple(range(1, g.dim + 1)))
    u_hat *= (g.k2 <= 9) / g.normalisation**0.5 * 3
    return eq.state_from_velocity_hat(u_hat)


def _integrate(scheme_cls, eq, state, dt, steps):
    scheme = scheme_cls(eq)
    u = state.copy()
    for i in range(steps):
        scheme.step(u, i * dt, dt)
    return u


@pytest.mark.parametrize("nu,dt,steps", [(0.01, 0.01, 400), (0.5, 0.05, 40)], ids=["mild", "stiff"])
@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("name", list(SCHEMES))
def test_single_mode_decays_exactly(dim, name, nu, dt, steps):
    alpha = 0.05
    eq = _equation(dim, nu, alpha)
    u0 = _single_mode(eq)
    u = _integrate(SCHEMES[name][0], eq, u0, dt, steps)
    expected = u0 * np.exp(eq.linear * dt * steps)
    err = np.abs(u - expected).max() / np.abs(expected).max()
    assert err < 1e-8, (f"{name} in {dim}D: a single Fourier mode must decay as exp(−(νk²+α)t); "
                        f"relative error {err:.2e} after {steps} steps")


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("name", list(SCHEMES))
def test_design_order_on_smooth_nonlinear_problem(dim, name):
    scheme_cls, order = SCHEMES[name]
    eq = _equation(dim, 0.05, 0.0)
    u0 = _smooth_field(eq)
    t_end = 0.4
    reference = _integrate(IntegratingFactorRK3, eq, u0, t_end / 320, 320)
    errors = []
    for steps in (20, 40, 80):
        u = _integrate(scheme_cls, eq, u0, t_end / steps, steps)
        errors.append(np.abs(u - reference).max() / np.abs(reference).max())
    rates = [math.log2(errors[i] / errors[i + 1]) for i in range(2)]
    assert all(abs(r - order) < 0.35 for r in rates), \
        f"{name} in {dim}D must converge with order {order}: errors {errors}, observed orders {rates}"


def test_variable_step_adams_bashforth_keeps_second_order():
    eq = _equation(2, 0.05, 0.0)
    u0 = _smooth_field(eq)
    t_end = 0.4
    reference = _integrate(IntegratingFactorRK3, eq, u0, t_end / 320, 320)
    errors = []
    for pairs in (10, 20, 40):
        h = t_end / (2.5 * pairs)  # alternate steps h and 1.5 h
        scheme, u, t = ExponentialAB2(eq), u0.copy(), 0.0
        for _ in range(pairs):
            for dt in (h, 1.5 * h):
                scheme.step(u, t, dt)
                t += dt
        errors.append(np.abs(u - reference).max() / np.abs(reference).max())
    rates = [math.log2(errors[i] / errors[i + 1]) for i in range(2)]
    assert all(abs(r - 2) < 0.35 for r in rates), \
        f"variable-step ETD-AB2 must stay second order: errors {errors}, orders {rates}"


def test_phi_functions_are_accurate_near_zero():
    z = np.array([-1e-12, -1e-6, -1e-3, -0.199, -0.2, -0.5, -3.0, 0.0, 0.1])
    e, p1, p2 = phi_functions(z)
    # reference from math.expm1 in extended form: φ1 = expm1(z)/z; φ2 series by exact rationals
    for zi, a, b in zip(z, p1, p2):
        if abs(zi) > 0.05:
            r1 = math.expm1(zi) / zi
            r2 = (math.expm1(zi) - zi) / zi**2
        else:
            r1 = sum(zi**j / math.factorial(j + 1) for j in range(20))
            r2 = sum(zi**j / math.factorial(j + 2) for j in range(20))
        assert a == pytest.approx(r1, rel=1e-13) and b == pytest.approx(r2, rel=1e-12), \
            f"φ1, φ2 must be evaluated without cancellation at z = {zi}"
    assert np.array_equal(e, np.exp(z)), "e^z"


def test_protocol_lists_what_the_schemes_and_the_flow_use():
    for member in ("linear", "state_shape", "explicit_terms", "explicit_terms_and_fields", "forcing",
                   "velocity_hat", "vorticity_hat", "state_from_velocity_hat", "vorticity_from_fields",
                   "injection_rate", "analytic_velocity", "from_parameters", "PARAMETERS", "DEFAULTS"):
        assert member in EQUATION_MEMBERS, f"the Equation protocol must declare {member!r}"


@pytest.mark.parametrize("dim", [2, 3])
def test_every_equation_provides_every_protocol_member(dim):
    eq = _equation(dim, 0.01, 0.05)
    missing = [name for name in EQUATION_MEMBERS if not hasattr(eq, name)]
    assert not missing and isinstance(eq, Equation), \
        f"{type(eq).__name__} must implement the whole Equation protocol; missing {missing}"
    assert all(isinstance(p, Parameter) for p in eq.PARAMETERS) and eq.DEFAULT_SCHEME in SCHEME_CLASSES, \
        "an equation declares its own parameters and an existing default scheme"
    for name in eq.ANALYTIC_FLOWS:
        assert eq.analytic_velocity(name).shape == (dim,) + eq.grid.physical_shape, \
            f"analytic flow {name!r} is a physical velocity field (dim, n, …, n)"

    class Incomplete:  # the check must be able to fail: one member short
        pass

    stub = Incomplete()
    for name in EQUATION_MEMBERS[1:]:
        setattr(stub, name, getattr(eq, name))
    assert not isinstance(stub, Equation), f"an object without {EQUATION_MEMBERS[0]!r} is no Equation"


@pytest.mark.parametrize("dim", [2, 3])
def test_start_of_step_explicit_terms_and_fields_agree_with_their_definitions(dim):
    """explicit_terms_and_fields = explicit_terms, plus the physical velocity and vorticity."""
    eq = _equation(dim, 0.01, 0.05)
    g, u = eq.grid, _smooth_field(eq)
    axes = tuple(range(1, dim + 1))
    expected = eq.explicit_terms(u, 0.0, np.empty(eq.state_shape, dtype=complex))
    tendency = np.empty(eq.state_shape, dtype=complex)
    fields = eq.explicit_terms_and_fields(u, tendency).copy()
    assert np.allclose(tendency, expected, rtol=0, atol=1e-13 * np.abs(expected).max()), \
        "the start-of-step explicit terms must be N(u) of explicit_terms"
    velocity = np.fft.irfftn(eq.velocity_hat(u), s=g.physical_shape, axes=axes)
    vorticity = np.fft.irfftn(eq.vorticity_hat(u), s=g.physical_shape, axes=axes)
    assert np.allclose(fields[:dim], velocity, rtol=0, atol=1e-13 * np.abs(velocity).max()), \
        "the sampling fields start with the physical velocity"
    assert np.allclose(eq.vorticity_from_fields(fields), vorticity.reshape(eq.vorticity_from_fields(fields).shape),
                       rtol=0, atol=1e-13 * np.abs(vorticity).max()), "and end with the physical vorticity"
