"""The vorticity-compensating heuristic (``core/compensation.py``) and its built-in controller.

* The formula: at p̂ = T̂ the alignment term of eq. (4) cancels the vorticity
  term exactly where |g B ω × T̂| ≤ 1 (2D and 3D); beyond, ô is the unit
  counter-turn perpendicular to T̂; B = 0, B = ∞ and g = 0 give T̂ bitwise.
* A compensating shard in uniform vorticity keeps p̂ on T̂, where a naive one
  settles asin(Bω) off it.
* With ``compensation_gain: 0`` the controller is bitwise the naive one.
"""

from __future__ import annotations

import numpy as np
import pytest

from turbswim_ros.core.compensation import compensating_directions
from turbswim_ros.core.engine import Engine
from turbswim_ros.core.shard import SwimmerShard
from turbswim_ros.core.states import state_space

L = 2 * np.pi


def unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def turn_rate(o, p, omega, b):
    """Eq. (4) of the paper: dp̂/dt = (1/2B)[ô − (ô·p̂)p̂] + ½ ω × p̂ (2D: ω = ω_z ẑ)."""
    if p.shape[1] == 2:
        cross = omega[:, :1] * np.stack([-p[:, 1], p[:, 0]], axis=1)
    else:
        cross = np.cross(omega, p)
    return (o - np.einsum("ij,ij->i", o, p)[:, None] * p) / (2 * b) + 0.5 * cross


@pytest.mark.parametrize("dim", [2, 3])
def test_the_alignment_cancels_the_vorticity_turn_at_the_target_direction(dim):
    rng = np.random.default_rng(dim)
    t = unit(rng.normal(size=(200, dim)))
    b = 0.7
    omega = rng.normal(size=(200, 1 if dim == 2 else 3))
    omega *= rng.uniform(0, 1, size=(200, 1)) / (b * np.linalg.norm(omega, axis=1, keepdims=True))  # |Bω| ≤ 1
    o = compensating_directions(omega, t, b)
    np.testing.assert_allclose(np.linalg.norm(o, axis=1), 1.0, rtol=0, atol=1e-14)
    np.testing.assert_allclose(turn_rate(o, t, omega, b), 0.0, rtol=0, atol=1e-14,
                               err_msg="p̂ = T̂ must be a fixed point of eq. (4) under this ô")
    assert (np.einsum("ij,ij->i", o, t) >= 0).all(), "within reach, ô keeps a forward component"


@pytest.mark.parametrize("dim", [2, 3])
def test_beyond_reach_the_counter_turn_is_perpendicular_and_opposes_the_vorticity(dim):
    rng = np.random.default_rng(10 + dim)
    t = unit(rng.normal(size=(50, dim)))
    b = 2.0
    omega = 5.0 * unit(rng.normal(size=(50, 1 if dim == 2 else 3)))
    if dim == 3:                                   # keep ω × T̂ large: ω away from ±T̂
        omega = 5.0 * unit(np.cross(t, unit(rng.normal(size=(50, 3)))))
    o = compensating_directions(omega, t, b)
    turn = omega[:, :1] * np.stack([-t[:, 1], t[:, 0]], axis=1) if dim == 2 else np.cross(omega, t)
    np.testing.assert_allclose(np.linalg.norm(o, axis=1), 1.0, rtol=0, atol=1e-14)
    np.testing.assert_allclose(np.einsum("ij,ij->i", o, t), 0.0, rtol=0, atol=1e-14)
    np.testing.assert_allclose(o, -unit(turn), rtol=0, atol=1e-14)


def test_no_turn_to_compensate_gives_the_target_direction_bitwise():
    rng = np.random.default_rng(7)
    t, omega = unit(rng.normal(size=(30, 2))), rng.normal(size=(30, 1))
    for b, gain in [(0.0, 1.0), (np.inf, 1.0), (0.5, 0.0)]:
        assert np.array_equal(compensating_directions(omega, t, b, gain), t), (b, gain)
    assert np.array_equal(compensating_directions(np.zeros((30, 1)), t, 0.5), t)
    with pytest.raises(ValueError, match="vorticity must have shape"):
        compensating_directions(np.zeros((30, 3)), t, 0.5)


def _shard(controller: str) -> SwimmerShard:
    return SwimmerShard({"num_swimmers": 40, "controller": controller, "reorientation_ratio": 0.5,
                         "swim_speed_ratio": 0.0}, state_space(2), dim=2, length=L, seed=5,
                         u_rms=1.0, omega_rms=1.0, epsilon=0.0)


def test_a_compensating_shard_holds_its_heading_in_uniform_vorticity():
    """u = 0, ω = 0.8 everywhere, B = 0.5, V_s = 0 (T̂ fixed): naive p̂ settles asin(Bω) = 23.6° off T̂,
    compensated it stays on T̂."""
    omega, dt = 0.8, 0.01
    heading = {}
    for controller in ("naive", "compensating"):
        shard = _shard(controller)
        cosines = []
        for step in range(1000):                   # 10 time units: ten alignment times 2B
            positions = shard.sample_positions()
            samples = np.hstack([np.zeros_like(positions), np.full((len(positions), 1), omega)])
            result = shard.sense(samples, step, step * dt, dt, None)
            if controller == "compensating":
                np.testing.assert_allclose(shard.master.control, compensating_directions(
                    np.full((40, 1), omega), result.observation.target_direction, 0.5), rtol=0, atol=0)
            shard.advance(dt)
            cosines.append(np.einsum("ij,ij->i", shard.master.direction, result.observation.target_direction))
        heading[controller] = np.median(np.concatenate(cosines[-50:]))
    assert abs(heading["naive"] - np.cos(np.arcsin(0.5 * omega))) < 0.01, heading
    assert heading["compensating"] > 0.999, f"a compensated p̂ must stay on T̂: {heading}"


def test_zero_gain_is_bitwise_the_naive_controller():
    base = {"run": {"seed": 2}, "flow": {"dimension": 2, "n": 16}}
    naive = Engine({**base, "swimmers": {"num_swimmers": 40, "controller": "naive"}})
    off = Engine({**base, "swimmers": {"num_swimmers": 40, "controller": "compensating",
                                       "compensation_gain": 0.0}})
    for _ in range(150):
        a, b = naive.step(), off.step()
        assert np.array_equal(a.arrivals.arrival_time, b.arrivals.arrival_time)
    assert np.array_equal(naive.shards[0].master.position, off.shards[0].master.position)

