"""Convergence order of the swimmer step against DOP853 solutions of eqs. (3)–(4).

Law: X and p̂ of the production step (:func:`swimmers.advance_population`, the
fused kernel :meth:`SwimmerShard.advance` runs for every population) converge
at order 2 in Δt along trajectories through non-uniform flows — a frozen 2D
cellular flow (``Flow`` ``taylor_green``, ψ ∝ sin x sin y, ω = 2 sin x sin y)
and a frozen 3D ABC flow (ω = u) — with ô fixed and with ô = T̂ (naive), and
in time-dependent versions of both. The time steps vary smoothly
(``r = Δt/Δt_prev ≠ 1``) and the first step of each run has no history (the
first-order start), as in a run.

Sampling. The frozen flows are sampled through :meth:`Flow.sample` (bilinear /
trilinear interpolation of the spectral solution) on a fine grid, 1024² and
128³, as the shard is. The same steps fed with the analytic field at the
positions give the time error alone, so the interpolation's share of the error
is measured, not assumed: it must stay below half of the time error at every
Δt, otherwise the observed order would measure the grid. The reference solves
eqs. (3)–(4) in the analytic flow with DOP853 (rtol = atol = 1e-12); naive
swimmers whose reference path comes within 0.5 of the target or near the
minimum-image boundary (where T̂ jumps) are left out.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from turbswim_ros.core import geometry, swimmers
from turbswim_ros.core.flow import Flow

L = 2.0 * np.pi
MIN_ORDER = 1.9


class Case(NamedTuple):
    """One order test: grid, integration time, V_s, B, step counts, |X_T − X(0)|, number of swimmers."""

    dim: int
    n: int
    total_time: float
    swim_speed: float
    reorientation_time: float
    steps: tuple[int, ...]
    target_distance: float
    count: int


CASES = {2: Case(2, 1024, 2.0, 1.0, 0.5, (32, 64, 128), 2.0, 40),
         3: Case(3, 128, 1.0, 4.0, 1.0, (12, 24, 48), 2.5, 80)}
# Flow normalises ½⟨|u|²⟩ to initial_energy: these give unit amplitudes.
ENERGY = {2: 0.25, 3: 1.5}


def analytic_field(dim, x, t=0.0, unsteady=False):
    """u and ω at positions x, time t: the cellular (2D) or ABC (3D) flow; unsteady: drifting, pulsing."""
    amplitude = 1.0 + 0.5 * np.sin(2.0 * t) if unsteady else 1.0
    shift = 0.7 * t if unsteady else 0.0
    if dim == 2:
        a, y = x[:, 0] - shift, x[:, 1]
        u = amplitude * np.stack([np.sin(a) * np.cos(y), -np.cos(a) * np.sin(y)], axis=1)
        return u, (2.0 * amplitude * np.sin(a) * np.sin(y))[:, None]
    a, y, z = x[:, 0], x[:, 1], x[:, 2] - shift
    u = amplitude * np.stack([np.sin(z) + np.cos(y), np.sin(a) + np.cos(z), np.sin(y) + np.cos(a)], axis=1)
    return u, u.copy()  # a translated, rescaled ABC flow is still Beltrami: ω = u


def _control(mode, x, target, fixed):
    return fixed if mode == "fixed" else geometry.unit(geometry.torus_separation(x, target, L))


def _cross_half(w, p, dim):
    """½ ω × p̂ (2D: ω along z)."""
    if dim == 2:
        return 0.5 * w[:, :1] * np.stack([-p[:, 1], p[:, 0]], axis=1)
    return 0.5 * np.cross(w, p)


def _swimmers(case, seed):
    rng = np.random.default_rng(seed)
    dim, count = case.dim, case.count
    x0 = rng.uniform(0, L, (count, dim))
    p0 = geometry.unit(rng.standard_normal((count, dim)))
    target = geometry.wrap(x0 + case.target_distance * geometry.unit(rng.standard_normal((count, dim))), L)
    fixed = geometry.unit(rng.standard_normal((count, dim)))
    return x0, p0, target, fixed


def reference(case, mode, x0, p0, target, fixed, unsteady):
    """DOP853 solution of eqs. (3)–(4) at the end time, and which swimmers' T̂ stays smooth."""
    dim, count, b = case.dim, case.count, case.reorientation_time

    def rhs(t, y):
        x, p = y[:count * dim].reshape(count, dim), y[count * dim:].reshape(count, dim)
        u, w = analytic_field(dim, x, t, unsteady)
        o = _control(mode, x, target, fixed)
        dp = (o - np.einsum("ij,ij->i", o, p)[:, None] * p) / (2.0 * b) + _cross_half(w, p, dim)
        return np.concatenate([(u + case.swim_speed * p).ravel(), dp.ravel()])

    sol = solve_ivp(rhs, (0.0, case.total_time), np.concatenate([x0.ravel(), p0.ravel()]),
                    method="DOP853", rtol=1e-12, atol=1e-12, dense_output=True)
    assert sol.success, sol.message
    path = sol.sol(np.linspace(0.0, case.total_time, 400))[:count * dim].T.reshape(-1, count, dim)
    separation = geometry.minimum_image(target[None] - path, L)
    smooth = ((np.linalg.norm(separation, axis=2).min(axis=0) > 0.5)
              & (np.abs(separation).max(axis=(0, 2)) < 0.5 * L - 0.3))
    end = sol.y[:, -1]
    return end[:count * dim].reshape(count, dim), end[count * dim:].reshape(count, dim), smooth


def integrate(case, mode, steps, x0, p0, target, fixed, sample):
    """The production step over smoothly varying steps t_k = T φ(k/N); ``sample(x, t)`` gives [u, ω]."""
    dim = case.dim
    s = np.linspace(0.0, 1.0, steps + 1)
    times = case.total_time * (s + 0.15 * np.sin(2.0 * np.pi * s) / (2.0 * np.pi))
    x, p = geometry.wrap(x0, L), p0.copy()
    previous = np.zeros((len(x), swimmers.PREVIOUS_SAMPLE_WIDTH[dim]))
    has_history, frozen = np.zeros(len(x), bool), np.zeros(len(x), bool)
    previous_dt = 0.0
    for t, dt in zip(times[:-1], np.diff(times)):
        samples = sample(x, t)
        swimmers.advance_population(x, p, previous, has_history, frozen,
                                    np.ascontiguousarray(samples[:, :dim]),
                                    np.ascontiguousarray(samples[:, dim:]),
                                    np.ascontiguousarray(_control(mode, x, target, fixed)),
                                    dt, previous_dt, case.swim_speed, case.reorientation_time, L)
        previous_dt = dt
    return x, p


def _errors(runs, x_ref, p_ref, rows):
    x_error = [np.abs(geometry.minimum_image(x - x_ref, L))[rows].max() for x, _ in runs]
    p_error = [np.abs(p - p_ref)[rows].max() for _, p in runs]
    return np.array(x_error), np.array(p_error)


def _show(values):
    return "[" + ", ".join(f"{v:.3g}" for v in values) + "]"


def _orders(errors):
    return np.log2(errors[:-1] / errors[1:])


def _check_orders(label, steps, x_error, p_error):
    x_order, p_order = _orders(x_error), _orders(p_error)
    table = (f"{label}: steps {list(steps)}, |ΔX| {_show(x_error)} (orders {_show(x_order)}), "
             f"|Δp̂| {_show(p_error)} (orders {_show(p_order)})")
    print(table)
    assert np.all(x_order >= MIN_ORDER) and np.all(p_order >= MIN_ORDER), \
        f"the swimmer step must converge at order 2 for X and p̂ — {table}"


def _frozen_flow(dim):
    """The frozen analytic flow of dimension ``dim`` on its case's grid (never stepped)."""
    return Flow({"dimension": dim, "n": CASES[dim].n, "initial_energy": ENERGY[dim],
                 "initial_condition": "taylor_green" if dim == 2 else "abc"})


@pytest.fixture(scope="module")
def frozen_flow():
    """``frozen_flow(dim)``: each flow built once for this module, freed after it (3D: ≈ 0.5 GB)."""
    flows: dict[int, Flow] = {}

    def get(dim):
        if dim not in flows:
            flows[dim] = _frozen_flow(dim)
        return flows[dim]

    yield get
    flows.clear()


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("mode", ["fixed", "naive"])
def test_step_is_second_order_in_a_frozen_sampled_flow(dim, mode, frozen_flow):
    """Order ≥ 1.9 for X and p̂ through Flow.sample, with the interpolation below the time error."""
    case = CASES[dim]
    flow = frozen_flow(dim)
    probe = np.random.default_rng(1).uniform(0, L, (2000, dim))
    u, w = analytic_field(dim, probe)
    interpolation = np.abs(flow.sample(probe) - np.hstack([u, w])).max()
    assert interpolation < 2.0 * (L / case.n) ** 2, \
        f"Flow.sample must be the analytic {dim}D flow to O(h²) (off by {interpolation:.2e})"

    x0, p0, target, fixed = _swimmers(case, seed=dim)
    x_ref, p_ref, smooth = reference(case, mode, x0, p0, target, fixed, unsteady=False)
    rows = smooth if mode == "naive" else np.ones(case.count, bool)
    assert rows.sum() >= 10, "too few swimmers with a smooth T̂ for the naive reference"
    sampled = [integrate(case, mode, n, x0, p0, target, fixed, lambda x, t: flow.sample(x))
               for n in case.steps]
    exact = [integrate(case, mode, n, x0, p0, target, fixed,
                       lambda x, t: np.hstack(analytic_field(dim, x))) for n in case.steps]
    x_error, p_error = _errors(sampled, x_ref, p_ref, rows)
    x_time, p_time = _errors(exact, x_ref, p_ref, rows)
    x_grid = np.array([np.abs(geometry.minimum_image(a[0] - b[0], L))[rows].max()
                       for a, b in zip(sampled, exact)])
    p_grid = np.array([np.abs(a[1] - b[1])[rows].max() for a, b in zip(sampled, exact)])
    print(f"{dim}D {mode}: time error alone |ΔX| {_show(x_time)}, |Δp̂| {_show(p_time)}; "
          f"interpolation share |ΔX| {_show(x_grid)}, |Δp̂| {_show(p_grid)}")
    assert np.all(x_grid < 0.5 * x_time) and np.all(p_grid < 0.5 * p_time), (
        f"the interpolation of Flow.sample ({x_grid}, {p_grid}) must stay below the time error "
        f"({x_time}, {p_time}), or the order measures the grid")
    _check_orders(f"{dim}D {mode}, Flow.sample on {case.n}^{dim}", case.steps, x_error, p_error)


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("mode", ["fixed", "naive"])
def test_step_is_second_order_in_a_time_dependent_flow(dim, mode):
    """Drifting, pulsing versions of the same flows, sampled exactly: u, ω vary along paths and in time."""
    case = CASES[dim]
    x0, p0, target, fixed = _swimmers(case, seed=10 + dim)
    x_ref, p_ref, smooth = reference(case, mode, x0, p0, target, fixed, unsteady=True)
    rows = smooth if mode == "naive" else np.ones(case.count, bool)
    assert rows.sum() >= 10, "too few swimmers with a smooth T̂ for the naive reference"
    runs = [integrate(case, mode, n, x0, p0, target, fixed,
                      lambda x, t: np.hstack(analytic_field(dim, x, t, unsteady=True)))
            for n in case.steps]
    _check_orders(f"{dim}D {mode}, time-dependent", case.steps, *_errors(runs, x_ref, p_ref, rows))
