"""3D DNS (eq. 2): ABC decay, conservation of energy and helicity, incompressibility,
constant-power forcing, energy budget, seeds, save/load with the Adams–Bashforth history,
the 3D equation's own parameters."""

from __future__ import annotations

import math

import numpy as np
import pytest

from turbswim_ros.core.flow import Flow
from turbswim_ros.core.flow3d import Velocity3D
from turbswim_ros.core.params import ParameterError

SMALL = {"dimension": 3, "n": 16}


def _divergence(flow: Flow) -> tuple[float, float]:
    g = flow.grid
    u = flow.state_hat
    div = sum(1j * g.k[i] * u[i] for i in range(3))
    return float(np.abs(div).max()), float(np.abs(np.sqrt(g.k2) * u).max())


def test_abc_flow_decays_as_exp_minus_nu_k2_and_stays_solenoidal():
    nu = 0.05
    flow = Flow({**SMALL, "nu": nu, "injection_rate": 0.0, "initial_condition": "abc",
                 "initial_energy": 1.5})
    u0 = flow.velocity()
    for _ in range(300):
        flow.step()
    decay = math.exp(-nu * flow.time)  # k = 1
    err = np.abs(flow.velocity() - decay * u0).max() / (decay * np.abs(u0).max())
    assert flow.step_index == 300 and err < 1e-8, \
        f"ABC flow must decay as exp(−νk²t): relative error {err:.2e} at t = {flow.time:.3f}"
    div, size = _divergence(flow)
    assert div < 1e-13 * size, "ABC flow must stay divergence-free to round-off"
    w = flow.vorticity()
    assert np.abs(w - flow.velocity()).max() < 1e-12 * np.abs(w).max(), "ABC is Beltrami: ω = u for k = 1"


def test_nonlinear_term_conserves_energy_and_helicity():
    flow = Flow({**SMALL, "injection_rate": 0.0})
    rng = np.random.default_rng(3)
    g, eq = flow.grid, flow.equation
    u = eq.state_from_velocity_hat(np.fft.rfftn(rng.standard_normal((3, 16, 16, 16)), axes=(1, 2, 3)))
    w = eq.vorticity_hat(u)
    tendency = eq.explicit_terms(u, 0.0, np.empty_like(u))
    weight = g.weight
    energy_rate = np.sum(weight * np.sum((u.conj() * tendency).real, axis=0))
    helicity_rate = np.sum(weight * np.sum((w.conj() * tendency).real, axis=0))  # dH/dt = 2⟨ω·N⟩
    scale_e = np.sum(weight * np.sqrt(np.sum(np.abs(u) ** 2, 0) * np.sum(np.abs(tendency) ** 2, 0)))
    scale_h = np.sum(weight * np.sqrt(np.sum(np.abs(w) ** 2, 0) * np.sum(np.abs(tendency) ** 2, 0)))
    assert abs(energy_rate) < 1e-13 * scale_e, \
        f"the dealiased nonlinear term must conserve energy: {energy_rate:.3e} (scale {scale_e:.3e})"
    assert abs(helicity_rate) < 1e-13 * scale_h, \
        f"the dealiased nonlinear term must conserve helicity: {helicity_rate:.3e} (scale {scale_h:.3e})"
    k_dot = sum(g.k[i] * tendency[i] for i in range(3))
    assert np.abs(k_dot).max() < 1e-12 * np.abs(tendency).max(), "the projected tendency must be solenoidal"


def test_forced_flow_is_divergence_free_and_injects_exactly_epsilon():
    eps = 0.05
    flow = Flow({**SMALL, "injection_rate": eps, "nu": 0.01})
    for _ in range(20):
        flow.step()
    div, size = _divergence(flow)
    assert div < 1e-13 * size, "incompressibility: ∇·u must vanish to round-off"
    g, u = flow.grid, flow.state_hat
    force = np.zeros_like(u)
    flow.forcing.add_to(force, u)
    work = np.sum(g.weight * np.sum((u.conj() * force).real, axis=0)) / g.normalisation**2
    assert work == pytest.approx(eps, rel=1e-12), "constant-power forcing must inject exactly ε: ⟨u·f⟩ = ε"
    assert np.all(force[:, g.k2 > 3.0**2 + 1e-9] == 0), "forcing only at large scales |k| <= k_f"
    # the force the scheme integrates: the explicit terms minus those of the unforced equation,
    # and its work ⟨u·f⟩ measured on the collocation points
    eq = flow.equation
    forced = eq.explicit_terms(u, flow.time, np.empty_like(u))
    unforced = Velocity3D(g, eq.nu, eq.alpha).explicit_terms(u, flow.time, np.empty_like(u))
    f = np.fft.irfftn(forced - unforced, s=g.physical_shape, axes=(1, 2, 3))
    measured = float(np.mean(np.sum(flow.velocity() * f, axis=0)))
    assert measured == pytest.approx(eps, rel=1e-10), \
        f"the explicit terms must inject ε: ⟨u·f⟩ on the grid = {measured:.12g}, ε = {eps}"
    assert flow.diagnostics()["injection_rate"] == pytest.approx(measured, rel=1e-10), \
        "the injection_rate diagnostic must be the measured ⟨u·f⟩"


def test_sampling_fields_are_velocity_and_vorticity():
    flow = Flow(SMALL)
    fields = flow.sampling_fields()
    g = flow.grid
    assert fields.shape == (6, 16, 16, 16) and fields.flags.c_contiguous, "sampling fields [u, ω] (6, n, n, n)"
    w_hat = flow.equation.vorticity_hat(flow.state_hat)
    w = np.fft.irfftn(w_hat, s=g.physical_shape, axes=(1, 2, 3))
    assert np.allclose(fields[3:], w, atol=1e-12 * np.abs(w).max()), "ω = ∇ × u"


def test_same_seed_same_flow_and_save_load_continues_bitwise(tmp_path):
    a, b, c = Flow({**SMALL, "seed": 5}), Flow({**SMALL, "seed": 5}), Flow({**SMALL, "seed": 6})
    for _ in range(6):
        a.step(), b.step(), c.step()
    assert np.array_equal(a.state_hat, b.state_hat), "same seed must give a bitwise identical 3D flow"
    assert not np.allclose(a.state_hat, c.state_hat), "different seeds must give different 3D flows"
    a.save(tmp_path / "f3.npz")
    loaded = Flow.load(tmp_path / "f3.npz")
    for _ in range(5):
        a.step(), loaded.step()
    assert np.array_equal(a.state_hat, loaded.state_hat), \
        "a loaded 3D flow must continue bitwise (the Adams–Bashforth history is saved)"


def test_default_3d_parameters_follow_the_paper_table():
    params = Flow.resolve_parameters({"dimension": 3})
    assert params["n"] == 128 and params["alpha"] == 0.0 and params["nu"] == 0.002, \
        "3D defaults: 128³, ν = 0.002, α = 0 (paper's table)"
    declared = {p.name: p.default for p in Flow.parameters(3)}
    assert set(params) == set(declared) and declared["cfl"] == 0.3 and "forcing_power" not in declared, \
        "Flow.parameters(3) declares exactly what a 3D flow resolves, with the 3D defaults"
    assert Flow(SMALL).scheme_name == "etd_ab2", "3D uses the exponential Adams–Bashforth scheme"


def test_small_forced_3d_flow_stays_finite_and_obeys_the_energy_budget():
    """dE/dt = ε − 2νZ − 2αE, integrated by the trapezoid rule over the run's steps: a second-order
    scheme leaves a residual of relative size O((dt·ω_rms)²) of the dissipated energy."""
    flow = Flow({"dimension": 3, "n": 32, "nu": 0.01, "injection_rate": 0.1})
    rate = lambda d: d["injection_rate"] - d["dissipation_viscous"] - d["dissipation_friction"]  # noqa: E731
    previous, e0 = flow.diagnostics(), flow.diagnostics()["energy"]
    budget, dissipated, worst = 0.0, 0.0, 0.0

    def integrate(f: Flow) -> None:
        nonlocal previous, budget, dissipated, worst
        d, dt = f.diagnostics(), f.last_dt
        budget += 0.5 * dt * (rate(previous) + rate(d))
        dissipated += 0.5 * dt * (previous["dissipation_viscous"] + d["dissipation_viscous"])
        worst = max(worst, dt * d["omega_rms"])
        previous = d

    stats = flow.measure_reference_statistics(1.0, every=5, callback=integrate)
    assert all(math.isfinite(v) for v in stats.values()), "a forced 3D run must stay finite"
    change = previous["energy"] - e0
    tolerance = worst**2 * dissipated
    assert abs(change - budget) < tolerance, \
        (f"energy budget: ΔE = {change:.6f} must equal ∫(ε − 2νZ − 2αE)dt = {budget:.6f} "
         f"within (dt·ω_rms)²·∫2νZ dt = {tolerance:.2e}")


def test_a_2d_key_in_a_3d_flow_section_is_rejected_naming_it():
    with pytest.raises(ParameterError, match=r"parameter 'forcing_power' is invalid: it belongs to the 2D "
                       r"equation; this flow has dimension 3 \(3D keys: injection_rate, injection_k_max\)"):
        Flow({**SMALL, "forcing_power": 0.0})
    with pytest.raises(ParameterError, match="'initial_condition' = 'abc' is invalid"):
        Flow({"n": 16, "initial_condition": "abc"})  # ABC is a 3D flow
