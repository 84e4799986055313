"""The surfing strategy ô ∝ exp(τ∇u)ᵀT̂ (Monthiller et al., PRL 2022) and its built-in controller.

* The formula: τ = 0 gives T̂; in a pure strain the stretching axis is
  favoured by e^{sτ}; in a solid-body rotation ô is T̂ turned back by Ωτ; 3D
  rows equal scipy's expm one matrix at a time.
* A swimmer of a ``surfing`` shard in a steady linear flow steers where the
  formula says and turns its p̂ toward that ô.
* With ``surfing_time: 0`` the surfing controller is bitwise the naive one.
* The batched exponential equals scipy's matrix by matrix, and is exact on a
  rotation, a diagonal and zero.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm

from turbswim_ros.core.engine import Engine
from turbswim_ros.core.shard import SwimmerShard, sample_width
from turbswim_ros.core.states import state_space
from turbswim_ros.core.surfing import batched_expm, surfing_directions

L = 2 * np.pi


def unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def test_zero_horizon_is_naive():
    t = unit(np.random.default_rng(0).normal(size=(20, 2)))
    g = np.random.default_rng(1).normal(size=(20, 2, 2))
    assert np.array_equal(surfing_directions(g, t, 0.0), t), "τ = 0 must give T̂ exactly"


def test_pure_strain_favours_the_stretching_axis():
    s, tau = 0.7, 1.3
    t = unit([[1.0, 1.0], [0.3, -1.0]])
    g = np.broadcast_to(np.diag([s, -s]), (2, 2, 2))
    want = unit(t * np.array([np.exp(s * tau), np.exp(-s * tau)]))
    np.testing.assert_allclose(surfing_directions(g, t, tau), want, rtol=0, atol=1e-14)


def test_solid_body_rotation_turns_the_target_direction_back():
    omega, tau = 0.9, 0.8                      # u = Ω(−y, x): A = [[0, −Ω], [Ω, 0]]
    t = unit(np.random.default_rng(2).normal(size=(10, 2)))
    g = np.broadcast_to(np.array([[0.0, -omega], [omega, 0.0]]), (10, 2, 2))
    angle = -omega * tau                       # exp(τA)ᵀ = rotation by −Ωτ
    rotation = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    np.testing.assert_allclose(surfing_directions(g, t, tau), t @ rotation.T, rtol=0, atol=1e-14)


def test_3d_rows_equal_the_one_matrix_formula():
    rng = np.random.default_rng(3)
    g, t = rng.normal(size=(15, 3, 3)), unit(rng.normal(size=(15, 3)))
    got = surfing_directions(g, t, 0.6)
    for i in range(15):
        want = expm(0.6 * g[i]).T @ t[i]
        np.testing.assert_allclose(got[i], want / np.linalg.norm(want), rtol=0, atol=1e-13)


def test_a_surfing_shard_steers_by_the_formula_in_a_steady_linear_flow():
    """u = A(X − X₀) near each swimmer: the shard's ô is the formula's, and p̂ turns toward it."""
    # traceless (incompressible), strain-dominated: ω = −0.1 lags p̂ behind ô by asin(B|ω|) ≈ 3°
    a = np.array([[0.4, 0.2], [0.1, -0.4]])
    shard = SwimmerShard({"num_swimmers": 30, "controller": "surfing", "surfing_time": 2.0,
                          "reorientation_ratio": 0.5}, state_space(2), dim=2, length=L, seed=4,
                         u_rms=1.0, omega_rms=1.0, epsilon=0.0)
    assert shard.sample_width == sample_width(2, "surfing") == 3 + 4

    def samples(positions):
        u = (positions - positions.mean(axis=0)) @ a.T
        omega = np.full((len(positions), 1), a[1, 0] - a[0, 1])
        return np.hstack([u, omega, np.broadcast_to(a.ravel(), (len(positions), 4))])
    dt = 0.01
    for step in range(400):                    # 4 time units: several alignment times 2B = 1
        result = shard.sense(samples(shard.sample_positions()), step, step * dt, dt, None)
        want = surfing_directions(np.broadcast_to(a, (30, 2, 2)), result.observation.target_direction, 2.0)
        np.testing.assert_allclose(shard.master.control, want, rtol=0, atol=1e-15,
                                   err_msg="a surfing master's ô must be exp(τA)ᵀT̂/|·| of its sample")
        shard.advance(dt)
    after = np.einsum("ij,ij->i", shard.master.direction, shard.master.control)
    assert np.median(after) > 0.95, "p̂ must have turned toward the surfing ô (B̃ = 0.5)"
    assert result.observation.velocity_gradient.shape == (30, 2, 2)


def test_zero_surfing_time_is_bitwise_the_naive_controller():
    base = {"run": {"seed": 2}, "flow": {"dimension": 2, "n": 16}, "swimmers": {"num_swimmers": 40}}
    naive = Engine({**base, "swimmers": {"num_swimmers": 40, "controller": "naive"}})
    surf = Engine({**base, "swimmers": {"num_swimmers": 40, "controller": "surfing", "surfing_time": 0.0}})
    for _ in range(150):
        a, b = naive.step(), surf.step()
        assert np.array_equal(a.arrivals.arrival_time, b.arrivals.arrival_time)
    assert np.array_equal(naive.shards[0].master.position, surf.shards[0].master.position), (
        "surfing with τ = 0 must be bitwise the naive controller")


@pytest.mark.parametrize("dim, swimmers, steps", [
    (2, {"controller": "surfing", "surfing_time": 1.0}, 200),
    (3, {"controller": "compensating", "reorientation_ratio": 1.0}, 60)])
def test_a_continuous_controller_in_a_turbulent_flow_records_the_nearest_actions(dim, swimmers, steps):
    """surfing and compensating steer by a continuous ô: each transition records its nearest action."""
    engine = Engine({"run": {"seed": 3}, "flow": {"dimension": dim, "n": 16},
                     "swimmers": {"num_swimmers": 60, **swimmers}, "learning": {"update_rule": "all"}})
    actions = np.concatenate([engine.step().state_changes.action for _ in range(steps)])
    assert actions.size > 20 and np.unique(actions).size > 1, (
        f"{swimmers['controller']} directions differ from T̂: the recorded nearest actions must not all be T̂")


def test_a_surfing_graph_equals_the_surfing_engine(run_built, ros_built, tmp_path):
    """Over DDS the flow solver sends the gradient columns and the shards surf exactly as in process."""
    from test_graph import assert_same_learning, engine_reference, extract, run_graph

    folder = run_graph(run_built, tmp_path, "surfing", "--shards", "2", "--controller", "surfing")
    got, _ = extract(run_built, tmp_path, folder)
    assert_same_learning(got, engine_reference("surfing"), "surfing graph (2 shards) vs engine")


@pytest.mark.parametrize("dim", [2, 3])
def test_the_batched_exponential_equals_scipy_matrix_by_matrix(dim):
    """batched_expm (scaling and squaring, Taylor) against scipy.linalg.expm one matrix at a time."""
    rng = np.random.default_rng(20 + dim)
    for scale, tolerance in [(1e-6, 1e-15), (0.3, 1e-14), (1.0, 1e-12), (5.0, 1e-11)]:
        m = scale * rng.normal(size=(300, dim, dim))
        want = np.stack([expm(a) for a in m])
        got = batched_expm(m)
        size = np.abs(want).max(axis=(1, 2))[:, None, None]
        assert np.max(np.abs(got - want) / size) < tolerance, f"scale {scale}"
    angle = 0.7                                                   # exact: a rotation, a diagonal
    rotation = batched_expm(np.array([[[0.0, -angle], [angle, 0.0]]]))[0]
    np.testing.assert_allclose(rotation, [[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]],
                               rtol=0, atol=1e-15)
    np.testing.assert_allclose(batched_expm(np.diag([1.5, -2.0, 0.1])[None])[0], np.diag(np.exp([1.5, -2.0, 0.1])),
                               rtol=1e-15, atol=0)
    assert np.array_equal(batched_expm(np.zeros((4, dim, dim))), np.broadcast_to(np.eye(dim), (4, dim, dim)))
    assert batched_expm(np.zeros((0, dim, dim))).shape == (0, dim, dim)
    with pytest.raises(ValueError, match="non-finite"):
        batched_expm(np.full((1, dim, dim), np.nan))
