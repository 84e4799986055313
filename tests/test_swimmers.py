"""Swimmer equations (3)–(4): AB2 positions, Strang-split orientation, release and arrival.

The convergence order of the whole step in non-uniform flows is in ``test_swimmer_order.py``.

The parts of the fused production step are checked one by one through
``swimmer_reference`` (a test helper over the same per-swimmer steps, plus
numpy references of the exact flows); the fused step itself at the end.
"""

import warnings

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

from turbswim_ros.core import geometry, random_streams, swimmers
from turbswim_ros.core.params import ParameterError
from turbswim_ros.core.sampling import interpolate

import swimmer_reference as reference

L = 2.0 * np.pi


def _random_units(rng, count, dim):
    return geometry.unit(rng.standard_normal((count, dim)))


# -- physical controls -------------------------------------------------------------------------
def test_physical_controls_scale_with_flow_statistics():
    vs, b = swimmers.physical_controls(1.5, 0.5, u_rms=2.0, omega_rms=4.0)
    assert vs == 3.0 and b == 0.125, "V_s = Ṽ_s u_rms and B = B̃/ω_rms"
    assert swimmers.physical_controls(1.0, 0.0, 1.0, 1.0)[1] == 0.0, "B̃ = 0 gives B = 0"
    assert swimmers.physical_controls(1.0, np.inf, 1.0, 1.0)[1] == np.inf, "B̃ = ∞ gives B = ∞"
    with pytest.raises(ParameterError, match="reorientation_ratio"):
        swimmers.physical_controls(1.0, -1.0, 1.0, 1.0)
    with pytest.raises(ParameterError, match="omega_rms"):
        swimmers.physical_controls(1.0, 1.0, 1.0, 0.0)


# -- positions ---------------------------------------------------------------------------------
def test_first_step_is_euler_and_positions_are_wrapped():
    rng = np.random.default_rng(0)
    x = rng.uniform(0, L, (100, 2))
    v = rng.standard_normal((100, 2))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        new = reference.advance_positions(x, v, np.full_like(v, np.nan), np.zeros(100, bool), 0.7, 0.0, L)
    np.testing.assert_allclose(new, geometry.wrap(x + 0.7 * v, L), atol=1e-14,
                               err_msg="without history (fresh release) the step is forward Euler")
    assert np.all((new >= 0) & (new < L)), "advanced positions must be wrapped into [0, L)"
    same = reference.advance_positions(x, v, v, np.ones(100, bool), 0.3, 0.1, L)
    np.testing.assert_allclose(same, geometry.wrap(x + 0.3 * v, L), atol=1e-14,
                               err_msg="AB2 must be exact for a constant velocity")


def _analytic_velocity(x):
    """A smooth periodic steady flow (not divergence-free; it need not be for the ODE test)."""
    return np.stack([0.6 + np.sin(x[:, 1]), 0.8 * np.cos(x[:, 0]) + 0.3 * np.sin(x[:, 0] + x[:, 1])], axis=1)


def _ab2_error(num_steps, x0, total_time, exact):
    # Smoothly varying steps t_k = φ(k/N), φ' > 0, so the variable-step formula is exercised.
    s = np.linspace(0.0, 1.0, num_steps + 1)
    times = total_time * (s + 0.15 * np.sin(2 * np.pi * s) / (2 * np.pi))
    x, previous_v = x0.copy(), np.zeros_like(x0)
    history = np.zeros(len(x0), bool)
    previous_dt = 0.0
    for dt in np.diff(times):
        v = _analytic_velocity(x)
        x = reference.advance_positions(x, v, previous_v, history, dt, previous_dt, L)
        previous_v, previous_dt, history = v, dt, np.ones(len(x0), bool)
    return np.abs(geometry.minimum_image(x - exact, L)).max()


def test_adams_bashforth_positions_are_second_order():
    rng = np.random.default_rng(1)
    x0 = rng.uniform(0, L, (20, 2))
    total_time = 2.0
    sol = solve_ivp(lambda t, y: _analytic_velocity(y.reshape(-1, 2)).ravel(), (0, total_time),
                    x0.ravel(), method="DOP853", rtol=1e-13, atol=1e-13)
    exact = geometry.wrap(sol.y[:, -1].reshape(-1, 2), L)
    errors = [_ab2_error(n, x0, total_time, exact) for n in (100, 200, 400)]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all((orders > 1.8) & (orders < 2.3)), \
        f"variable-step AB2 must converge at order 2 (errors {errors}, orders {orders})"


# -- orientation -------------------------------------------------------------------------------
def test_solid_body_rotation_turns_p_at_half_the_vorticity_2d():
    """Uniform ω, no swimming, B = ∞: p̂ turns counter-clockwise at ω/2 (eq. 4)."""
    n, omega = 16, 1.7
    fields = np.zeros((3, n, n))
    fields[2] = omega
    rng = np.random.default_rng(2)
    x = rng.uniform(0, L, (50, 2))
    p0 = _random_units(rng, 50, 2)
    p, t = p0.copy(), 0.0
    for dt in rng.uniform(0.005, 0.05, 300):
        vorticity = interpolate(fields, x, L)[:, 2:]
        p = reference.advance_orientation(p, -p0, vorticity, dt, np.inf)  # ô is irrelevant at B = ∞
        t += dt
    turned = np.arctan2(p0[:, 0] * p[:, 1] - p0[:, 1] * p[:, 0], np.einsum("ij,ij->i", p0, p))
    expected = np.angle(np.exp(1j * omega * t / 2))
    np.testing.assert_allclose(turned, expected, atol=1e-11,
                               err_msg="in solid-body rotation p̂ must turn at ω/2")


def test_solid_body_rotation_turns_p_at_half_the_vorticity_3d():
    n = 8
    omega = np.array([0.4, -1.1, 0.9])
    fields = np.zeros((6, n, n, n))
    fields[3:] = omega[:, None, None, None]
    rng = np.random.default_rng(3)
    x = rng.uniform(0, L, (40, 3))
    p0 = _random_units(rng, 40, 3)
    p, t = p0.copy(), 0.0
    for dt in rng.uniform(0.005, 0.05, 300):
        vorticity = interpolate(fields, x, L)[:, 3:]
        p = reference.advance_orientation(p, p0, vorticity, dt, np.inf)
        t += dt
    expected = Rotation.from_rotvec(omega * t / 2).apply(p0)
    np.testing.assert_allclose(p, expected, atol=1e-11,
                               err_msg="in solid-body rotation p̂ must rotate about ω at |ω|/2")


@pytest.mark.parametrize("dim", [2, 3])
def test_alignment_follows_the_exact_half_angle_law(dim):
    """Zero vorticity: tan(θ/2) = tan(θ₀/2) exp(−t/2B), whatever the step."""
    rng = np.random.default_rng(4)
    o = _random_units(rng, 200, dim)
    p0 = _random_units(rng, 200, dim)
    b, total = 0.3, 0.9
    zero = np.zeros((200, 1 if dim == 2 else 3))
    one_step = reference.advance_orientation(p0, o, zero, total, b)
    p = p0
    for _ in range(90):
        p = reference.advance_orientation(p, o, zero, total / 90, b)
    np.testing.assert_allclose(one_step, p, atol=1e-12,
                               err_msg="the alignment part is an exact flow: independent of the step")
    theta0 = np.arccos(np.clip(np.einsum("ij,ij->i", o, p0), -1, 1))
    theta = np.arccos(np.clip(np.einsum("ij,ij->i", o, p), -1, 1))
    np.testing.assert_allclose(np.tan(theta / 2), np.tan(theta0 / 2) * np.exp(-total / (2 * b)),
                               rtol=1e-7, err_msg="tan(θ/2) must decay as exp(−t/2B)")


def _strang_error(num_steps, p0, o, w, b, total, exact):
    p = p0
    for _ in range(num_steps):
        p = reference.advance_orientation(p, o, w, total / num_steps, b)
    return np.abs(p - exact).max()


@pytest.mark.parametrize("dim", [2, 3])
def test_orientation_splitting_is_second_order(dim):
    rng = np.random.default_rng(5)
    count = 10
    p0, o = _random_units(rng, count, dim), _random_units(rng, count, dim)
    w = rng.normal(0, 2.0, (count, 1 if dim == 2 else 3))
    b, total = 0.4, 1.0
    w3 = np.hstack([np.zeros((count, 2)), w]) if dim == 2 else w

    def rhs(t, y):
        p = y.reshape(count, 3)
        o3 = np.hstack([o, np.zeros((count, 1))]) if dim == 2 else o
        dp = (o3 - np.einsum("ij,ij->i", o3, p)[:, None] * p) / (2 * b) + 0.5 * np.cross(w3, p)
        return dp.ravel()

    p3 = np.hstack([p0, np.zeros((count, 1))]) if dim == 2 else p0
    sol = solve_ivp(rhs, (0, total), p3.ravel(), method="DOP853", rtol=1e-13, atol=1e-13)
    exact = sol.y[:, -1].reshape(count, 3)[:, :dim]
    errors = [_strang_error(n, p0, o, w, b, total, exact) for n in (20, 40, 80)]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all((orders > 1.8) & (orders < 2.3)), \
        f"the Strang splitting of eq. (4) must converge at order 2 (errors {errors}, orders {orders})"


@pytest.mark.parametrize("dim", [2, 3])
def test_zero_reorientation_time_gives_the_control_direction_exactly(dim):
    rng = np.random.default_rng(6)
    o = _random_units(rng, 100, dim)
    p = _random_units(rng, 100, dim)
    p[:10] = -o[:10]  # antiparallel: the worst case for a formula dividing by sin θ or 1 + cos θ
    p[10:20] = o[10:20]
    w = rng.normal(0, 3.0, (100, 1 if dim == 2 else 3))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with np.errstate(divide="raise", invalid="raise", over="raise"):
            new = reference.advance_orientation(p, o, w, 0.01, 0.0)
            mixed_b = np.where(np.arange(100) % 3 == 0, 0.0, np.where(np.arange(100) % 3 == 1, np.inf, 0.2))
            mixed = reference.advance_orientation(p, o, w, 0.01, mixed_b)
            instant = reference.instant_alignment(p, o, mixed_b)
    assert np.array_equal(new, o), "B = 0 means p̂ = ô at once, exactly, the antiparallel case included"
    zero = mixed_b == 0
    assert np.array_equal(mixed[zero], o[zero]), "per-swimmer B = 0 must give ô exactly"
    assert np.array_equal(instant[zero], o[zero]) and np.array_equal(instant[~zero], p[~zero]), \
        "instant_alignment sets p̂ = ô only where B = 0"
    assert np.all(np.isfinite(mixed)), "B = ∞ and finite B must not produce NaNs"


@pytest.mark.parametrize("dim", [2, 3])
def test_swimming_direction_stays_a_unit_vector(dim):
    rng = np.random.default_rng(7)
    count = 400
    p = _random_units(rng, count, dim)
    b = np.array([0.0, 1e-4, 0.05, 0.5, 5.0, np.inf])[np.arange(count) % 6]
    for _ in range(3000):
        o = _random_units(rng, count, dim)
        w = rng.normal(0, 4.0, (count, 1 if dim == 2 else 3))
        p = reference.advance_orientation(p, o, w, 0.02, b)
    drift = np.abs(np.linalg.norm(p, axis=1) - 1.0).max()
    assert drift < 1e-14, f"|p̂| must stay 1 to round-off after many steps (drift {drift:.2e})"


# -- release and arrival -----------------------------------------------------------------------
@pytest.mark.parametrize("dim", [2, 3])
def test_release_geometry(dim):
    u = random_streams.uniforms(9, random_streams.RELEASE, np.arange(5000), 0, swimmers.RELEASE_UNIFORMS[dim])
    target, position, direction = swimmers.release(u, dim, L, L / 3)
    for name, x in (("targets", target), ("positions", position)):
        assert np.all((x >= 0) & (x < L)), f"{name} must lie in the box"
    np.testing.assert_allclose(geometry.torus_distance(position, target, L), L / 3, rtol=1e-12,
                               err_msg="swimmers must be released at torus distance r0 = L/3")
    np.testing.assert_allclose(np.linalg.norm(direction, axis=1), 1.0, atol=1e-15,
                               err_msg="the initial p̂ must be a unit vector")
    offset = geometry.torus_separation(target, position, L) / (L / 3)
    for name, v in (("placement direction", offset), ("initial p̂", direction)):
        assert np.all(np.abs(v.mean(axis=0)) < 5 / np.sqrt(len(v))), f"the {name} must be isotropic"
    assert np.all(np.abs(target.mean(axis=0) - L / 2) < 5 * L / np.sqrt(12 * len(target))), \
        "targets must be uniform in the box"
    with pytest.raises(ValueError, match="release_distance"):
        swimmers.release(u, dim, L, 0.6 * L)


def test_arrival_uses_the_minimum_image():
    target = np.array([[0.01, 0.01], [L / 50, 0.0]])
    position = np.array([[L - 0.01, L - 0.01], [0.0, 0.0]])
    assert list(swimmers.arrived(position, target, L, L / 50)) == [True, False], \
        "arrival is |X − X_T| < L/50 on the torus (across the boundary; strict at the radius)"


@pytest.mark.parametrize("dim", [2, 3])
def test_swimmer_in_still_fluid_with_instant_alignment_arrives_on_time(dim):
    """Zero flow, B = 0, naive ô = T̂: straight swimming at V_s, arrival after (L/3 − L/50)/V_s."""
    n, count, dt, swim_speed = 8, 300, 0.01, 1.3
    fields = np.zeros((dim + (1 if dim == 2 else 3),) + (n,) * dim)
    ids = np.arange(count)
    u = random_streams.uniforms(2, random_streams.RELEASE, ids, -1, swimmers.RELEASE_UNIFORMS[dim])
    target, x, p = swimmers.release(u, dim, L, L / 3)
    previous_v, history, previous_dt = np.zeros_like(x), np.zeros(count, bool), 0.0
    arrival = np.full(count, np.nan)
    time = 0.0
    for step in range(1000):
        samples = interpolate(fields, x, L)
        done = swimmers.arrived(x, target, L, L / 50) & np.isnan(arrival)
        arrival[done] = time
        if not np.isnan(arrival).any():
            break
        control = geometry.unit(geometry.torus_separation(x, target, L))
        p = reference.instant_alignment(p, control, 0.0)
        v = reference.swimmer_velocity(samples[:, :dim], p, swim_speed)
        x = reference.advance_positions(x, v, previous_v, history, dt, previous_dt, L)
        p = reference.advance_orientation(p, control, samples[:, dim:], dt, 0.0)
        previous_v, previous_dt, history = v, dt, np.ones(count, bool)
        time += dt
    expected = (L / 3 - L / 50) / swim_speed
    assert not np.isnan(arrival).any(), "every swimmer must arrive in still fluid"
    assert np.all(np.abs(arrival - expected) <= dt * (1 + 1e-9)), \
        f"arrival times must equal (L/3 − L/50)/V_s = {expected:.4f} within one step " \
        f"(got {arrival.min():.4f}..{arrival.max():.4f})"


@pytest.mark.parametrize("dim", [2, 3])
def test_orientation_step_does_not_depend_on_the_batch(dim):
    """A swimmer's new p̂ must be bitwise the same whichever shard (batch) it is advanced in."""
    rng = np.random.default_rng(8)
    count = 1001
    p, o = _random_units(rng, count, dim), _random_units(rng, count, dim)
    w = rng.normal(0, 2.0, (count, 1 if dim == 2 else 3))
    b = rng.choice([0.0, 0.3, np.inf], count)
    full = reference.advance_orientation(p, o, w, 0.02, b)
    for a, z in [(0, 1), (3, 10), (17, 600), (1, count)]:
        part = reference.advance_orientation(p[a:z], o[a:z], w[a:z], 0.02, b[a:z])
        assert np.array_equal(part, full[a:z]), f"orientation of rows {a}:{z} depends on the batch"
    assert np.array_equal(reference.advance_orientation(p, o, w, 0.02, 0.3)[b == 0.3], full[b == 0.3]), \
        "a scalar B must give the same numbers as the same B per swimmer"


# -- fused population step (the shard's scheme) -------------------------------------------------
def _population(rng, count, dim):
    n_omega = 1 if dim == 2 else 3
    control = _random_units(rng, count, dim)
    # The previous ô: mostly a small turn away (extrapolated), some a new action (held).
    previous_control = geometry.unit(control + rng.normal(0, 0.05, (count, dim)))
    jumped = rng.random(count) < 0.2
    previous_control[jumped] = -control[jumped]
    previous = np.hstack([rng.normal(size=(count, dim)), rng.normal(0, 2.0, (count, n_omega)),
                          previous_control])
    return dict(position=rng.uniform(0, L, (count, dim)), direction=_random_units(rng, count, dim),
                previous_sample=previous, has_history=rng.random(count) < 0.7,
                frozen=rng.random(count) < 0.1, velocity=rng.normal(size=(count, dim)),
                vorticity=rng.normal(0, 2.0, (count, n_omega)), control_direction=control)


def _advance_copy(pop, rows, dt, previous_dt, swim_speed, b):
    state = {k: np.ascontiguousarray(v[rows]).copy() for k, v in pop.items()}
    swimmers.advance_population(state["position"], state["direction"], state["previous_sample"],
                                state["has_history"], state["frozen"], state["velocity"],
                                state["vorticity"], state["control_direction"], dt, previous_dt,
                                swim_speed, b, L)
    return state


@pytest.mark.parametrize("dim", [2, 3])
def test_population_step_does_not_depend_on_the_batch(dim):
    rng = np.random.default_rng(10)
    count = 1001
    pop = _population(rng, count, dim)
    full = _advance_copy(pop, slice(None), 0.02, 0.017, 1.3, 0.4)
    for a, z in [(0, 1), (3, 10), (17, 600), (600, count)]:
        part = _advance_copy(pop, slice(a, z), 0.02, 0.017, 1.3, 0.4)
        for name in ("position", "direction", "previous_sample", "has_history", "frozen"):
            assert np.array_equal(part[name], full[name][a:z]), (
                f"{name} of rows {a}:{z} after the population step depends on the batch")


def _previous_fields(pop, dim):
    n_omega = 1 if dim == 2 else 3
    previous = pop["previous_sample"]
    return previous[:, :dim], previous[:, dim:dim + n_omega], previous[:, dim + n_omega:]


@pytest.mark.parametrize("dim", [2, 3])
def test_population_step_is_the_shard_scheme(dim):
    """ω, ô, u extrapolated to mid-step; two Strang half steps with them; AB2 u + V_s dt p̂(t+dt/2)."""
    rng = np.random.default_rng(11)
    count, dt, previous_dt, vs, b = 500, 0.02, 0.015, 0.8, 0.3
    pop = _population(rng, count, dim)
    got = _advance_copy(pop, slice(None), dt, previous_dt, vs, b)
    previous_u, previous_w, previous_o = _previous_fields(pop, dim)
    w_mid, o_mid = reference.midpoint_fields(pop["vorticity"], previous_w, pop["control_direction"],
                                             previous_o, pop["has_history"], dt, previous_dt)
    half = reference.advance_orientation(pop["direction"], o_mid, w_mid, 0.5 * dt, b)
    end = reference.advance_orientation(half, o_mid, w_mid, 0.5 * dt, b)
    advected = reference.advance_positions(pop["position"], pop["velocity"], previous_u,
                                          pop["has_history"], dt, previous_dt, L)
    position = geometry.wrap(advected + vs * dt * half, L)
    moving = ~pop["frozen"]
    np.testing.assert_allclose(got["direction"][moving], end[moving], rtol=0, atol=1e-14,
                               err_msg="p̂(t+dt) must be two Strang half steps of eq. (4) with the "
                                       "mid-step ω and ô")
    np.testing.assert_allclose(geometry.minimum_image(got["position"] - position, L)[moving], 0.0,
                               atol=1e-13, err_msg="X(t+dt) = AB2 on u + V_s dt p̂(t+dt/2), wrapped")
    assert np.array_equal(got["position"][~moving], pop["position"][~moving]) and \
        np.array_equal(got["direction"][~moving], pop["direction"][~moving]) and \
        np.array_equal(got["previous_sample"][~moving], pop["previous_sample"][~moving]), \
        "a swimmer released at this iteration (frozen) must not move, nor take a history"
    assert not got["frozen"].any(), "the frozen flags are cleared by the step"
    sample = np.hstack([pop["velocity"], pop["vorticity"], pop["control_direction"]])
    assert np.array_equal(got["previous_sample"][moving], sample[moving]) and \
        got["has_history"][moving].all(), "u, ω and ô of this step become the history of the next"
    zero_b = _advance_copy(pop, slice(None), dt, previous_dt, vs, 0.0)
    np.testing.assert_allclose(zero_b["direction"][moving], o_mid[moving], rtol=0, atol=1e-15,
                               err_msg="B = 0 swims exactly along the mid-step ô")


@pytest.mark.parametrize("dim", [2, 3])
def test_control_is_held_across_a_new_action_and_without_history(dim):
    """ô jumps by ≥ 90° at a change of action: that step holds ô_n (as does a step without history)."""
    rng = np.random.default_rng(13)
    count, dt, previous_dt = 300, 0.02, 0.02
    pop = _population(rng, count, dim)
    pop["frozen"][:] = False
    pop["has_history"][:] = True
    turned = np.linspace(0.0, np.pi, count)  # the angle from ô_{n−1} to ô_n, 0 to 180°
    o = pop["control_direction"]
    if dim == 2:
        previous_o = np.stack([np.cos(turned) * o[:, 0] + np.sin(turned) * o[:, 1],
                               -np.sin(turned) * o[:, 0] + np.cos(turned) * o[:, 1]], axis=1)
    else:
        side = geometry.unit(np.cross(o, rng.normal(size=(count, 3))))
        previous_o = np.cos(turned)[:, None] * o + np.sin(turned)[:, None] * side
    pop["previous_sample"][:, -dim:] = previous_o
    got = _advance_copy(pop, slice(None), dt, previous_dt, 0.0, 0.0)  # B = 0: p̂ = the ô used
    held = np.cos(turned) < swimmers.CONTROL_CONTINUITY
    assert np.array_equal(got["direction"][held], o[held]), "ô turned by ≥ 60°: the step holds ô_n"
    extrapolated = geometry.unit(o + 0.5 * (o - previous_o))
    np.testing.assert_allclose(got["direction"][~held][1:], extrapolated[~held][1:], rtol=0, atol=1e-15,
                               err_msg="ô turned by < 60°: the step uses ô extrapolated to mid-step")
    assert np.array_equal(got["direction"][0], o[0]), "an unchanged ô is used bit for bit"
    pop["has_history"][:] = False
    fresh = _advance_copy(pop, slice(None), dt, previous_dt, 0.0, 0.0)
    assert np.array_equal(fresh["direction"], o), "without history (a fresh release) ô_n is held"


def test_half_angle_orientation_is_the_composition_of_the_exact_flows_2d():
    """In 2D the Strang step is evaluated in half-angle coordinates: it must equal A(dt/2) R(dt) A(dt/2)."""
    rng = np.random.default_rng(12)
    count, dt = 2000, 0.05
    p, o = _random_units(rng, count, 2), _random_units(rng, count, 2)
    p[:20] = -o[:20]  # antiparallel: the far-side branch of the half-angle coordinates
    w = rng.normal(0, 5.0, (count, 1))
    b = rng.choice([1e-3, 0.1, 0.5, 3.0, np.inf], count)
    composed = reference.align(reference.rotate(reference.align(p, o, 0.5 * dt, b), w, dt), o, 0.5 * dt, b)
    got = reference.advance_orientation(p, o, w, dt, b)
    np.testing.assert_allclose(got, composed, rtol=0, atol=2e-15,
                               err_msg="the half-angle form must be the same Strang step A R A")


def test_small_angle_cos_sin_is_the_library_pair_to_round_off():
    """The series of :func:`swimmers.cos_sin` (|a| < 1/8) and the library branch both give cos, sin.

    Law: the truncated Taylor series is exact to float64 round-off below
    SMALL_ANGLE (a wrong coefficient or a missing term shows up as ≥ 1e-12).
    """
    import numba

    @numba.njit
    def pairs(angles, c, s):
        for i in range(angles.size):
            c[i], s[i] = swimmers.cos_sin(angles[i])

    angles = np.concatenate([np.linspace(-0.2, 0.2, 400_001), [0.0, -0.0, 1e-300, 3.0, -7.5],
                             np.nextafter(swimmers.SMALL_ANGLE, 0.0) * np.array([1.0, -1.0])])
    c, s = np.empty_like(angles), np.empty_like(angles)
    pairs(angles, c, s)
    assert np.max(np.abs(c - np.cos(angles))) <= 2.3e-16
    assert np.max(np.abs(s - np.sin(angles)) / np.maximum(np.abs(angles), 1e-300)) <= 4.5e-16
    assert s[np.flatnonzero(angles == 0.0)].tolist() == [0.0, 0.0] and c[angles == 0.0].tolist() == [1.0, 1.0]
