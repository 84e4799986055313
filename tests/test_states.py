"""States and actions: the paper's 12 2D states / 4 actions, the 13 3D states / 6 actions."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from turbswim_ros.core import geometry
from turbswim_ros.core.params import ParameterError
from turbswim_ros.core.states import StateSpace2D, StateSpace3D, orthonormal_triad, state_space


def _rotated(angle):
    return np.array([np.cos(angle), np.sin(angle)])


# -- 2D ------------------------------------------------------------------------------------------
def test_2d_vorticity_bins_at_their_boundaries():
    space = StateSpace2D(omega0_ratio=1.0)
    omega_rms = 2.0  # ω₀ = 2
    omega = np.array([2.0, np.nextafter(2.0, 3.0), -2.0, np.nextafter(-2.0, -3.0), 0.0, 5.0, -5.0])
    t = np.tile([1.0, 0.0], (len(omega), 1))
    states = space.classify(omega[:, None], t, t, omega_rms)
    assert list(states // 4) == [1, 0, 1, 2, 1, 0, 2], \
        "S_ω: ω > ω₀ → 0, −ω₀ ≤ ω ≤ ω₀ → 1 (both ends included), ω < −ω₀ → 2"


def test_2d_angle_bins_at_every_boundary_and_inside():
    space = StateSpace2D()
    a = np.sqrt(0.5)
    # (p̂ relative to T̂ = x̂, expected S_θ) with the caption's inclusive lower ends.
    cases = [((a, -a), 0),   # θ = −π/4: included in [−π/4, π/4)
             ((a, a), 1),    # θ = π/4: included in [π/4, 3π/4)
             ((-a, a), 3),   # θ = 3π/4: included in [3π/4, 5π/4)
             ((-a, -a), 2),  # θ = −3π/4 (≡ 5π/4): included in [−3π/4, −π/4)
             ((1, 0), 0), ((0, 1), 1), ((-1, 0), 3), ((0, -1), 2)]
    p = np.array([c[0] for c in cases], dtype=float)
    expected = np.array([c[1] for c in cases])
    for turn in (0.0, np.pi / 2, np.pi, -np.pi / 2):  # rotate T̂ and p̂ together by exact quarter turns
        rot = np.round(np.array([[np.cos(turn), -np.sin(turn)], [np.sin(turn), np.cos(turn)]]))
        t = np.tile(rot @ [1.0, 0.0], (len(p), 1))
        states = space.classify(np.zeros((len(p), 1)), p @ rot.T, t, 1.0)
        assert np.array_equal(states % 4, expected), \
            f"S_θ must follow the caption's inclusive/exclusive boundaries (T̂ turned by {turn:.2f})"
    # Away from the boundaries the bins agree with the signed angle θ = atan2(T̂×p̂, T̂·p̂).
    rng = np.random.default_rng(0)
    theta = rng.uniform(-np.pi, np.pi, 4000)
    theta = theta[np.min(np.abs(np.subtract.outer(theta, np.pi / 4 * np.array([-3, -1, 1, 3]))), axis=1) > 1e-9]
    base = rng.uniform(-np.pi, np.pi, len(theta))
    t = np.stack([np.cos(base), np.sin(base)], axis=1)
    p = np.stack([np.cos(base + theta), np.sin(base + theta)], axis=1)
    reference = np.select([np.abs(theta) < np.pi / 4, (theta >= np.pi / 4) & (theta < 3 * np.pi / 4),
                           (theta >= -3 * np.pi / 4) & (theta < -np.pi / 4)], [0, 1, 2], 3)
    assert np.array_equal(space.classify(np.zeros((len(theta), 1)), p, t, 1.0) % 4, reference), \
        "S_θ must bin the counter-clockwise angle from T̂ to p̂"


def test_2d_has_twelve_states_all_reachable():
    space = StateSpace2D()
    assert (space.num_states, space.num_actions, space.n_omega) == (12, 4, 1)
    assert len(set(space.state_labels)) == 12 and len(space.action_labels) == 4
    omega = np.repeat([3.0, 0.0, -3.0], 4)[:, None]
    p = np.tile([_rotated(k * np.pi / 2) for k in (0, 1, 3, 2)], (3, 1))
    t = np.tile([1.0, 0.0], (12, 1))
    assert list(space.classify(omega, p, t, 1.0)) == list(range(12)), "state = 4·S_ω + S_θ covers 0..11"


def test_2d_actions_are_the_papers_four_directions():
    space = StateSpace2D()
    rng = np.random.default_rng(1)
    t = geometry.unit(rng.standard_normal((50, 2)))
    w = rng.standard_normal((50, 1))
    o = np.stack([space.control_direction(np.full(50, a), t, w) for a in range(4)], axis=1)
    np.testing.assert_array_equal(o[:, 0], t, err_msg="action 0 is the naive one, ô = T̂")
    np.testing.assert_array_equal(o[:, 1], -t, err_msg="action 1 is −T̂")
    np.testing.assert_array_equal(o[:, 3], -o[:, 2], err_msg="action 3 is −T̂⊥")
    np.testing.assert_allclose(np.einsum("ij,ij->i", o[:, 2], t), 0, atol=1e-15,
                               err_msg="T̂⊥ must be perpendicular to T̂")
    np.testing.assert_allclose(t[:, 0] * o[:, 2, 1] - t[:, 1] * o[:, 2, 0], 1.0, atol=1e-15,
                               err_msg="T̂⊥ is T̂ turned by +π/2 (counter-clockwise)")


# -- 3D ------------------------------------------------------------------------------------------
# Hand-built frame: T̂ = ẑ, ω along x̂, hence T̂⊥ = x̂ and T̂×ω̂ = ŷ.
_DIRECTIONS_3D = {0: (0, 0, 1), 1: (0, 0, -1), 2: (0, 1, 0), 3: (0, -1, 0), 4: (1, 0, 0), 5: (-1, 0, 0)}


def _hand_built_13():
    omega_rms = 3.0  # ω₀ = 1, ω₁ = 3 with the default ratios
    rows = [((0.5, 0.0, 0.0), (0, 0, 1), 0)]  # weak vorticity: one state whatever p̂
    for magnitude, first in ((2.0, 1), (10.0, 7)):
        for d, p in _DIRECTIONS_3D.items():
            rows.append(((magnitude, 0.0, 0.0), p, first + d))
    w = np.array([r[0] for r in rows], dtype=float)
    p = geometry.unit(np.array([r[1] for r in rows], dtype=float))
    return w, p, np.tile([0.0, 0.0, 1.0], (len(rows), 1)), np.array([r[2] for r in rows]), omega_rms


def test_3d_every_one_of_the_13_states_by_hand():
    space = StateSpace3D()
    assert (space.num_states, space.num_actions, space.n_omega) == (13, 6, 3)
    assert len(set(space.state_labels)) == 13 and len(space.action_labels) == 6
    w, p, t, expected, omega_rms = _hand_built_13()
    assert sorted(expected) == list(range(13))
    np.testing.assert_array_equal(space.classify(w, p, t, omega_rms), expected,
                                  err_msg="hand-built p̂, T̂, ω must give each of the 13 states")


def test_3d_states_are_observer_independent():
    """The triad is built from T̂ and ω alone: rotating everything leaves the state unchanged."""
    space = StateSpace3D()
    w, p, t, expected, omega_rms = _hand_built_13()
    # Tilt p̂ off the bin boundaries so round-off of the rotation cannot move it across one.
    p = geometry.unit(p + 0.05 * np.array([1.0, 1.0, 1.0]) * (np.abs(p).sum(1, keepdims=True) > 0))
    reference = space.classify(w, p, t, omega_rms)
    for rot in Rotation.random(5, random_state=3):
        np.testing.assert_array_equal(space.classify(rot.apply(w), rot.apply(p), rot.apply(t), omega_rms),
                                      reference, err_msg="3D states must not depend on the observer's axes")


def test_3d_bin_boundaries():
    space = StateSpace3D()
    a = np.sqrt(0.5)
    # Moderate band: state 1 + d, d = 0 toward, 1 away, 2 +T̂×ω̂, 3 −T̂×ω̂, 4 +T̂⊥, 5 −T̂⊥.
    cases = [((a, 0, a), 5),    # θ = π/4 exactly: not "toward" (θ < π/4); φ = 0 → +T̂⊥
             ((a, 0, -a), 5),   # θ = 3π/4 exactly: not "away" (θ > 3π/4)
             ((a, a, 0), 3),    # φ = π/4: included in [π/4, 3π/4) → +T̂×ω̂
             ((-a, a, 0), 6),   # φ = 3π/4: included in [3π/4, 5π/4) → −T̂⊥
             ((-a, -a, 0), 4),  # φ = −3π/4: included in [−3π/4, −π/4) → −T̂×ω̂
             ((a, -a, 0), 5)]   # φ = −π/4: included in [−π/4, π/4) → +T̂⊥
    expected = np.array([c[1] for c in cases])
    p = np.array([c[0] for c in cases], dtype=float)
    t = np.tile([0.0, 0.0, 1.0], (len(p), 1))
    w = np.tile([2.0, 0.0, 0.0], (len(p), 1))
    np.testing.assert_array_equal(space.classify(w, p, t, 3.0), expected,
                                  err_msg="θ, φ bins must follow their inclusive/exclusive boundaries")
    magnitudes = np.array([1.0, np.nextafter(1.0, 0.0), 3.0, np.nextafter(3.0, 0.0)])
    w = magnitudes[:, None] * np.array([[1.0, 0.0, 0.0]])
    t, p = np.tile([0.0, 0.0, 1.0], (4, 1)), np.tile([0.0, 0.0, 1.0], (4, 1))
    np.testing.assert_array_equal(space.classify(w, p, t, 3.0), [1, 0, 7, 1],
                                  err_msg="|ω| = ω₀ is moderate, |ω| = ω₁ is strong (lower ends included)")


def test_3d_degenerate_triads_are_deterministic_and_orthonormal():
    space = StateSpace3D(omega0_ratio=0.0)
    t = geometry.unit(np.array([[0.0, 0.0, 1.0], [1.0, 2.0, -2.0], [0.3, -0.4, 0.5], [1.0, 0.0, 0.0]]))
    cases = {
        "ω = 0": np.zeros_like(t),
        "ω ∥ T̂": 2.5 * t,
        "ω antiparallel to T̂": -0.7 * t,
        "ω ∥ T̂ up to round-off": 3.0 * t + 1e-13 * np.array([1.0, -1.0, 0.5]),
    }
    x_ref, y_ref, _, _ = orthonormal_triad(t, np.zeros_like(t))
    for name, w in cases.items():
        x, y, z, degenerate = orthonormal_triad(t, w)
        assert degenerate.all(), f"the triad with {name} must be flagged ill-defined"
        np.testing.assert_array_equal(x, x_ref, err_msg=f"the fallback T̂⊥ ({name}) must depend on T̂ alone")
        basis = np.stack([x, y, z], axis=1)
        np.testing.assert_allclose(basis @ basis.transpose(0, 2, 1), np.broadcast_to(np.eye(3), (4, 3, 3)),
                                   atol=1e-14, err_msg=f"the fallback triad ({name}) must be orthonormal")
        np.testing.assert_allclose(np.linalg.det(basis), 1.0, atol=1e-14,
                                   err_msg=f"the fallback triad ({name}) must be right-handed")
        states = space.classify(w, t, t, 1.0)
        assert np.all((states >= 0) & (states < 13)), f"{name}: states must stay in range"
        o = np.stack([space.control_direction(np.full(4, k), t, w) for k in range(6)], axis=1)
        assert np.all(np.isfinite(o)), f"{name}: control directions must be finite"
    # The weak-vorticity state needs no triad, so ω = 0 with the default ω₀ is simply state 0.
    assert np.all(StateSpace3D().classify(np.zeros_like(t), t, t, 1.0) == 0), "|ω| < ω₀ is state 0"
    # A tiny but well-defined ω is not degenerate: its direction, not its size, sets the triad.
    tiny = orthonormal_triad(np.array([[0.0, 0.0, 1.0]]), np.array([[1e-300, 1e-300, 0.0]]))
    assert not tiny[3][0] and np.allclose(tiny[0][0], [np.sqrt(0.5), np.sqrt(0.5), 0.0]), \
        "a tiny ω that is not parallel to T̂ still defines the triad"


def test_3d_control_directions_are_the_orthonormal_triad():
    space = StateSpace3D()
    rng = np.random.default_rng(4)
    t = geometry.unit(rng.standard_normal((200, 3)))
    w = rng.standard_normal((200, 3))
    o = np.stack([space.control_direction(np.full(200, a), t, w) for a in range(6)], axis=1)
    np.testing.assert_array_equal(o[:, 0], t, err_msg="action 0 is the naive one, ô = T̂")
    for k in (1, 3, 5):
        np.testing.assert_array_equal(o[:, k], -o[:, k - 1], err_msg=f"action {k} is minus action {k - 1}")
    basis = o[:, [4, 2, 0]]  # (T̂⊥, T̂×ω̂, T̂)
    np.testing.assert_allclose(basis @ basis.transpose(0, 2, 1), np.broadcast_to(np.eye(3), (200, 3, 3)),
                               atol=1e-14, err_msg="{T̂⊥, T̂×ω̂, T̂} must be orthonormal")
    np.testing.assert_allclose(o[:, 2], geometry.unit(np.cross(t, w)), atol=1e-14,
                               err_msg="action 2 must be T̂×ω̂ (normalised)")
    mixed = space.control_direction(np.arange(200) % 6, t, w)
    np.testing.assert_array_equal(mixed, o[np.arange(200), np.arange(200) % 6],
                                  err_msg="each swimmer must get the direction of its own action")


# -- factory -------------------------------------------------------------------------------------
def test_factory_defaults_and_validation():
    s2, s3 = state_space(2), state_space(3)
    assert isinstance(s2, StateSpace2D) and s2.omega0_ratio == 1.0, "2D default ω₀ = ω_rms"
    assert isinstance(s3, StateSpace3D) and (s3.omega0_ratio, s3.omega1_ratio) == (1 / 3, 1.0), \
        "3D defaults ω₀ = ω_rms/3, ω₁ = ω_rms"
    assert state_space(2, omega0_ratio=0.5).omega0_ratio == 0.5
    with pytest.raises(ParameterError, match="omega0_ratio"):
        state_space(2, omega0_ratio=-1.0)
    with pytest.raises(ParameterError, match="omega1_ratio"):
        state_space(2, omega1_ratio=1.0)
    with pytest.raises(ValueError):
        state_space(3, omega0_ratio=2.0, omega1_ratio=1.0)


@pytest.mark.parametrize("dim", [2, 3])
def test_classify_and_control_do_not_depend_on_the_batch(dim):
    rng = np.random.default_rng(9)
    space = state_space(dim)
    count = 2001
    w = rng.normal(0, 1.5, (count, space.n_omega))
    p = geometry.unit(rng.normal(size=(count, dim)))
    t = geometry.unit(rng.normal(size=(count, dim)))
    a = rng.integers(0, space.num_actions, count)
    states, control = space.classify(w, p, t, 1.2), space.control_direction(a, t, w)
    for lo, hi in [(0, 1), (3, 40), (40, count)]:
        assert np.array_equal(space.classify(w[lo:hi], p[lo:hi], t[lo:hi], 1.2), states[lo:hi]), \
            f"{dim}D states must not depend on the batch"
        assert np.array_equal(space.control_direction(a[lo:hi], t[lo:hi], w[lo:hi]), control[lo:hi]), \
            f"{dim}D control directions must not depend on the batch"
