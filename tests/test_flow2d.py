"""2D DNS (eq. 1): decay law, conservation by the nonlinear term, incompressibility,
forcing power, energy budget, seeds, save/load, the 2D equation's own parameters,
and the paper's R_λ (slow)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from turbswim_ros.core.flow import Flow
from turbswim_ros.core.forcing import BandOUForcing
from turbswim_ros.core.grid import BOX_LENGTH, SpectralGrid
from turbswim_ros.core.params import ParameterError

UNFORCED = {"n": 32, "forcing_power": 0.0}


def test_taylor_green_vortex_decays_as_exp_minus_nu_k2_plus_alpha():
    nu, alpha = 0.01, 0.05
    flow = Flow({**UNFORCED, "nu": nu, "alpha": alpha, "initial_condition": "taylor_green",
                 "initial_energy": 0.25})
    w0 = flow.vorticity()
    for _ in range(300):
        flow.step()
    decay = math.exp(-(nu * 2 + alpha) * flow.time)  # k² = 2
    err = np.abs(flow.vorticity() - w0 * decay).max() / np.abs(w0 * decay).max()
    assert flow.step_index == 300 and err < 1e-8, \
        f"Taylor–Green ω must decay as exp(−(νk²+α)t): relative error {err:.2e} at t = {flow.time:.3f}"


def _random_dealiased_state(flow: Flow, seed: int = 2) -> np.ndarray:
    rng = np.random.default_rng(seed)
    g = flow.grid
    w = np.fft.rfftn(rng.standard_normal(g.physical_shape)) * g.dealias
    w[0, 0] = 0
    return w


def test_nonlinear_term_conserves_energy_and_enstrophy():
    flow = Flow(UNFORCED)
    g, eq = flow.grid, flow.equation
    w = _random_dealiased_state(flow)
    tendency = eq.explicit_terms(w, 0.0, np.empty_like(w))
    weight = g.weight
    energy_rate = np.sum(weight * (np.conj(w * g.inv_k2) * tendency).real)
    enstrophy_rate = np.sum(weight * (np.conj(w) * tendency).real)
    scale_e = np.sum(weight * np.abs(w * g.inv_k2) * np.abs(tendency))
    scale_z = np.sum(weight * np.abs(w) * np.abs(tendency))
    assert abs(energy_rate) < 1e-13 * scale_e, \
        f"the dealiased advection term must conserve energy: dE/dt = {energy_rate:.3e} (scale {scale_e:.3e})"
    assert abs(enstrophy_rate) < 1e-13 * scale_z, \
        f"the dealiased advection term must conserve enstrophy: dZ/dt = {enstrophy_rate:.3e}"
    assert np.all(tendency[~g.kept] == 0), "the 2/3 rule: no tendency outside the kept modes"


def test_nonlinear_term_is_the_dealiased_advection_computed_independently():
    """Basdevant's form of the solver equals −P[u ∂xω + v ∂yω] (numpy FFTs, advective form) to
    rounding on a random dealiased field, in both of its evaluations (the start's and the stages')."""
    flow = Flow({**UNFORCED, "n": 48})
    g, eq = flow.grid, flow.equation
    w = _random_dealiased_state(flow, seed=7)
    psi = w * g.inv_k2
    shape = g.physical_shape

    def physical(a: np.ndarray) -> np.ndarray:
        return np.fft.irfftn(a, s=shape, axes=tuple(range(len(shape))))

    u, v = physical(1j * g.k[1] * psi), physical(-1j * g.k[0] * psi)
    wx, wy = physical(1j * g.k[0] * w), physical(1j * g.k[1] * w)
    expected = -np.fft.rfftn(u * wx + v * wy) * g.dealias
    expected[0, 0] = 0
    stage = eq.explicit_terms(w, 0.0, np.empty_like(w))
    start = np.empty_like(w)
    fields = eq.explicit_terms_and_fields(w, start)
    size = np.abs(expected).max()
    assert np.abs(stage - expected).max() < 1e-12 * size, (
        f"u·∇ω: {np.abs(stage - expected).max() / size:.2e} from the advective form (relative)")
    assert np.array_equal(stage, start), "the start's and the stages' evaluations must agree bitwise"
    assert np.allclose(fields, np.stack([u, v, physical(w)]), rtol=0, atol=1e-13 * np.abs(u).max()), (
        "the start's evaluation hands out [u, v, ω]")


def test_velocity_is_divergence_free_and_its_curl_is_the_vorticity():
    flow = Flow({"n": 32})
    for _ in range(5):
        flow.step()
    g = flow.grid
    u_hat = np.fft.rfftn(flow.velocity(), axes=(1, 2))
    div = 1j * g.k[0] * u_hat[0] + 1j * g.k[1] * u_hat[1]
    curl = np.fft.irfftn(1j * g.k[0] * u_hat[1] - 1j * g.k[1] * u_hat[0], s=g.physical_shape, axes=(0, 1))
    size = np.abs(np.sqrt(g.k2) * u_hat).max()
    assert np.abs(div).max() < 1e-13 * size, "incompressibility: ∇·u must vanish to round-off"
    assert np.abs(curl - flow.vorticity()).max() < 1e-12 * np.abs(flow.vorticity()).max(), \
        "the sampled vorticity must be the curl of the sampled velocity"
    assert flow.sampling_fields().shape == (3, 32, 32) and flow.sampling_fields().flags.c_contiguous, \
        "sampling fields are [u_x, u_y, ω], C-contiguous"


def test_sample_at_grid_points_returns_the_sampling_fields():
    flow = Flow({"n": 32, "seed": 1})
    rng = np.random.default_rng(0)
    index = rng.integers(0, 32, size=(20, 2))
    samples = flow.sample(index * flow.grid.dx + flow.length * rng.integers(-1, 2, size=(20, 1)))
    expected = flow.sampling_fields()[:, index[:, 0], index[:, 1]].T
    assert samples.shape == (20, 3) and np.allclose(samples, expected, rtol=0, atol=1e-12), \
        "sample() at (periodic images of) grid points must return [u_x, u_y, ω] there"


def test_cfl_time_step_obeys_courant_bound_and_cap():
    flow = Flow({"n": 64, "cfl": 0.4, "dt_max": 0.05})
    speed = np.sqrt(np.sum(flow.velocity() ** 2, axis=0)).max()
    dt = flow.cfl_dt()
    limit = 0.4 * flow.grid.dx / speed
    assert dt <= min(limit, 0.05) and dt > limit * 2 ** (-1 / 8) * 0.999, \
        f"CFL: dt = {dt} must be the ladder rung just below min(cfl·Δx/max|u|, dt_max) = {limit}"
    assert Flow({"n": 64, "dt_max": 1e-4}).cfl_dt() == 1e-4, "dt is capped by dt_max"


def test_band_forcing_injects_its_nominal_power():
    """Forcing alone, dω/dt = F_ω from ω = 0: the injection diagnostic is exactly dE/dt, and E(T)
    matches the OU process's exact expectation, which tends to P·T (nominal power) for T ≫ τ_f."""
    g = SpectralGrid(128, 2)
    power, tau, dt, steps = 0.1, 0.02, 0.002, 500
    forcing = BandOUForcing(g, 10.0, 20.0, power, tau)
    rng = np.random.default_rng(7)
    forcing.start(rng)
    w = np.zeros(g.spectral_shape, dtype=complex)
    energy = lambda v: 0.5 * g.mode_sum(g.inv_k2 * np.abs(v) ** 2) / g.normalisation**2  # noqa: E731
    for _ in range(steps):
        e_before, rate, e_force = energy(w), forcing.injection_rate(w), energy(forcing.vorticity_hat)
        w += dt * forcing.vorticity_hat
        assert energy(w) - e_before == pytest.approx(dt * rate + dt**2 * e_force, rel=1e-9, abs=1e-15), \
            "the injection-rate diagnostic ⟨u·f⟩ must be the forcing's rate of work dE/dt"
        forcing.advance(dt, rng)
    rho = math.exp(-dt / tau)
    walk = dt**2 * (steps * (1 + rho) / (1 - rho) - 2 * rho * (1 - rho**steps) / (1 - rho) ** 2)
    expected = 0.5 * forcing.mode_variance * walk * g.mode_sum(
        np.where(np.abs(forcing.vorticity_hat) > 0, g.inv_k2, 0.0))
    sigma = expected / math.sqrt(forcing.mode_count)
    assert abs(energy(w) - expected) < 4 * sigma, \
        f"band forcing: E(T) = {energy(w):.4f} must match the OU expectation {expected:.4f} ± {sigma:.4f}"
    assert expected / (steps * dt) == pytest.approx(power, rel=0.1), \
        "the nominal power P is the injection rate for T ≫ τ_f"
    phys = np.fft.irfftn(forcing.vorticity_hat, s=g.physical_shape, axes=(0, 1))
    assert np.allclose(np.fft.rfftn(phys), forcing.vorticity_hat, atol=1e-9 * np.abs(forcing.vorticity_hat).max()), \
        "the forcing must be a real field (Hermitian symmetry of its k_y = 0 column)"


def test_energy_budget_dE_dt_equals_injection_minus_dissipation():
    flow = Flow({"n": 64, "nu": 0.01, "seed": 4, "dt_max": 0.002})
    e0, budget = flow.diagnostics()["energy"], 0.0
    d_prev = flow.diagnostics()
    for _ in range(400):
        dt = flow.step()
        d = flow.diagnostics()
        rate = lambda x: x["injection_rate"] - x["dissipation_viscous"] - x["dissipation_friction"]  # noqa: E731
        budget += 0.5 * dt * (rate(d_prev) + rate(d))
        d_prev = d
    change = d_prev["energy"] - e0
    scale = abs(budget) + 0.1 * e0
    assert abs(change - budget) < 0.03 * scale, \
        f"energy budget: ΔE = {change:.5f} must equal ∫(injection − ε_ν − ε_α)dt = {budget:.5f}"


def test_same_seed_same_flow_and_different_seed_different_flow():
    runs = {}
    for seed in (11, 11, 12):
        flow = Flow({"n": 32, "seed": seed})
        for _ in range(20):
            flow.step()
        runs.setdefault(seed, []).append(flow.state_hat.copy())
    assert np.array_equal(runs[11][0], runs[11][1]), "same seed must give a bitwise identical flow"
    assert not np.allclose(runs[11][0], runs[12][0]), "different seeds must give different flows"
    flow = Flow({"n": 32}, rng=np.random.default_rng(11))
    for _ in range(20):
        flow.step()
    assert np.array_equal(flow.state_hat, runs[11][0]), "a passed-in Generator equals the seed's default"


def test_sampling_does_not_change_the_flow():
    a, b = Flow({"n": 32, "seed": 3}), Flow({"n": 32, "seed": 3})
    for _ in range(10):
        a.sampling_fields()
        a.step(a.cfl_dt())
        b.step()
    assert np.array_equal(a.state_hat, b.state_hat), "asking for sampling fields must not change the flow"


def test_save_load_round_trip_is_bitwise(tmp_path):
    flow = Flow({"n": 32, "seed": 8})
    for _ in range(10):
        flow.step()
    flow.measure_reference_statistics(0.05, every=2)
    path = tmp_path / "flow.npz"
    flow.save(path)
    loaded = Flow.load(path, overrides={"n": 32, "initial_condition": "noise"})
    assert np.array_equal(loaded.state_hat, flow.state_hat) and loaded.time == flow.time \
        and loaded.step_index == flow.step_index, "load must restore state, time and step exactly"
    assert loaded.reference_statistics == flow.reference_statistics, "reference statistics survive save/load"
    for _ in range(10):
        flow.step()
        loaded.step()
    assert np.array_equal(loaded.state_hat, flow.state_hat), \
        "a loaded flow must continue bitwise like the original (state, forcing and RNG restored)"
    with pytest.raises(ValueError, match="'n'"):
        Flow.load(path, overrides={"n": 64})


def test_invalid_parameter_is_rejected_with_its_name():
    with pytest.raises(ValueError, match="'nu'"):
        Flow({"nu": -1.0})
    with pytest.raises(ValueError, match="'forcing_k_min'"):
        Flow({"forcing_k_min": 6.0, "forcing_k_max": 5.0})


def test_small_forced_flow_reaches_a_finite_forced_state():
    """64² sanity run of the default forcing: the flow stays finite and the forcing does work."""
    flow = Flow({"n": 64, "nu": 0.01})
    stats = flow.measure_reference_statistics(3.0, every=5)
    assert all(math.isfinite(v) for v in stats.values()), "a forced run must stay finite"
    assert stats["injection_rate"] > 0, "the random forcing must inject energy on average"
    assert 0.2 < stats["u_rms"] < 5, f"u_rms = {stats['u_rms']:.3g} out of a plausible range"


def test_a_3d_key_in_a_2d_flow_section_is_rejected_naming_it():
    with pytest.raises(ParameterError, match=r"parameter 'injection_rate' is invalid: it belongs to the 3D "
                       r"equation; this flow has dimension 2 \(2D keys: forcing_k_min, forcing_k_max, "):
        Flow.resolve_parameters({"n": 32, "injection_rate": 0.004})
    assert "injection_rate" not in Flow.resolve_parameters({}), \
        "a 2D flow's parameters are the shared keys and the 2D equation's own, not the 3D forcing's"


def test_length_is_refused_the_box_side_is_fixed_at_two_pi():
    with pytest.raises(ParameterError, match=r"parameter 'length' = .* is invalid: the box side is fixed at L = 2π"):
        Flow({"n": 32, "length": 2 * math.pi})
    flow = Flow({"n": 32})
    assert flow.length == flow.grid.length == BOX_LENGTH == 2 * math.pi and flow.grid.dx == BOX_LENGTH / 32, \
        "the periodic box is [0, 2π)² with Δx = 2π/n"


def test_unknown_key_is_rejected_with_the_allowed_names():
    with pytest.raises(ParameterError, match=r"unknown parameter\(s\) in section 'flow': visocity; "
                       r"known: .*forcing_power.*\bnu\b"):
        Flow({"n": 32, "visocity": 0.01})


def _rewrite_saved_params(path, **extra) -> None:
    """Add keys to the parameters of a saved flow, as older versions wrote them."""
    with np.load(path, allow_pickle=False) as data:
        arrays = {key: data[key] for key in data.files}
    arrays["params"] = json.dumps({**json.loads(str(arrays["params"])), **extra})
    np.savez(path, **arrays)


def test_load_drops_length_and_3d_keys_of_an_older_file_but_refuses_them_as_overrides(tmp_path):
    flow = Flow({"n": 32, "seed": 2})
    for _ in range(4):
        flow.step()
    path = tmp_path / "old.npz"
    flow.save(path)
    _rewrite_saved_params(path, length=2 * math.pi, injection_rate=0.004, injection_k_max=3.0)
    loaded = Flow.load(path)
    assert "length" not in loaded.params and "injection_rate" not in loaded.params, \
        "a saved flow's obsolete keys (length, the other dimension's) are dropped on load"
    for _ in range(4):
        flow.step()
        loaded.step()
    assert np.array_equal(loaded.state_hat, flow.state_hat), "an older file must still continue bitwise"
    with pytest.raises(ParameterError, match="'length'.*fixed at L = 2π"):
        Flow.load(path, overrides={"length": 2 * math.pi})
    with pytest.raises(ParameterError, match="'injection_k_max'.*belongs to the 3D equation"):
        Flow.load(path, overrides={"injection_k_max": 3.0})


@pytest.mark.slow
def test_paper_table_gives_steady_reynolds_lambda_between_100_and_160():
    """256², ν = 0.002, α = 0.05 with the default forcing: R_λ in [100, 160] (paper: 130)."""
    flow = Flow({"n": 256})
    flow.run(50.0)
    stats = flow.measure_reference_statistics(30.0, every=20)
    assert 100 <= stats["reynolds_lambda"] <= 160, \
        f"steady 2D flow must have R_λ in [100, 160] (paper 130): got {stats['reynolds_lambda']:.1f}"
