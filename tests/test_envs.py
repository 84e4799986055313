"""Gymnasium and PettingZoo environments over the live DNS (``turbswim_ros.envs``, ``docs/envs.md``).

* The single-swimmer env passes gymnasium's ``check_env``; the parallel env
  passes PettingZoo's ``parallel_api_test``; the vector env declares NEXT_STEP
  autoreset.
* Seeding: the same seed and the same actions give bitwise the same
  trajectories; another seed gives another run.
* The naive policy (action 0 = T̂, or the zero direction) through the env is
  bitwise the engine's ``controller: naive`` run: masters, arrivals.
* Step order: ``step(a)`` applies ``a`` at the observation returned before it
  (the engine's own sense pass at that iteration equals it bitwise).
* Termination on arrival, then NEXT_STEP reset (reward 0, a fresh release);
  truncation at the episode time limit, then a fresh release.
* Reward: the progress reward is the decrease of the target distance in units
  of V_s·dt (swimming at the target earns > 0, away < 0); the adversarial
  reward is the engine's R^AD of the state change that follows.
* Observations are float32, inside their space, with unit p̂ and T̂ and a
  one-hot state; 2D and 3D.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from turbswim_ros.core.engine import Engine
from turbswim_ros.core.params import ParameterError
from turbswim_ros.envs import (TurbulentNavigationEnv, TurbulentNavigationParallelEnv,
                               TurbulentNavigationVectorEnv)
from turbswim_ros.envs.options import engine_config

T, MINUS_T = 0, 1


def config(num_swimmers: int = 12, dim: int = 2, **swimmers) -> dict:
    """A tiny flow; a short release distance so swimmers arrive within a few hundred steps."""
    return {"run": {"seed": 4}, "flow": {"dimension": dim, "n": 16},
            "swimmers": {"num_swimmers": num_swimmers, "release_distance": 0.06,
                         "target_radius": 0.02, **swimmers}}


def rollout(env: TurbulentNavigationVectorEnv, seed: int, steps: int, policy) -> list:
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for k in range(steps):
        obs, reward, terminated, truncated, _ = env.step(policy(k, obs))
        out += [obs, reward, terminated, truncated]
    return out


# ------------------------------------------------------------------------------------------- APIs
def test_single_swimmer_env_passes_gymnasium_check_env():
    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*(infinity|render modes).*")
        check_env(TurbulentNavigationEnv(config()))
        check_env(TurbulentNavigationEnv(config(), action_type="continuous", reward="adversarial"))


def test_parallel_env_passes_pettingzoo_parallel_api_test():
    from pettingzoo.test import parallel_api_test

    env = TurbulentNavigationParallelEnv(config(4), episode_time=1.0)
    parallel_api_test(env, num_cycles=120)
    assert env.agents == [], "every agent's episode ends (arrival or time limit) within the test"


def test_vector_env_declares_next_step_autoreset_and_batched_spaces():
    from gymnasium.vector import AutoresetMode

    env = TurbulentNavigationVectorEnv(config(5))
    assert env.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    assert env.num_envs == 5 and env.observation_space.shape == (5, env.single_observation_space.shape[0])
    assert env.action_space.shape == (5,) and env.single_action_space.n == 4


# ---------------------------------------------------------------------------------------- seeding
def test_same_seed_gives_bitwise_the_same_trajectories_and_another_seed_another():
    def random_policy(seed):
        rng = np.random.default_rng(seed)
        return lambda k, obs: rng.integers(0, 4, len(obs))

    env = TurbulentNavigationVectorEnv(config(), episode_time=2.0)
    a = rollout(env, 9, 80, random_policy(1))
    b = rollout(env, 9, 80, random_policy(1))
    c = rollout(TurbulentNavigationVectorEnv(config(), episode_time=2.0), 10, 80, random_policy(1))
    assert all(np.array_equal(x, y) for x, y in zip(a, b)), "same seed, same actions: bitwise the same"
    assert not np.array_equal(a[-4], c[-4]), "another run seed must give another run"


def test_trajectories_do_not_depend_on_the_engines_shards():
    """Sharding never changes a swimmer's history (counter-based streams), truncation releases included."""
    policy = lambda k, obs: (np.arange(len(obs)) + k) % 4  # noqa: E731
    one = TurbulentNavigationVectorEnv(config(), episode_time=0.5)
    three = TurbulentNavigationVectorEnv({**config(), "num_shards": 3}, episode_time=0.5)
    a, b = rollout(one, 6, 80, policy), rollout(three, 6, 80, policy)
    assert len(three.engine.shards) == 3 and np.concatenate(a[4::4]).any(), "the test needs truncations"
    assert all(np.array_equal(x, y) for x, y in zip(a, b)), "1 and 3 shards must give the same run"


# ---------------------------------------------------------------------------- naive equals engine
@pytest.mark.parametrize("action_type", ["discrete", "continuous"])
def test_naive_policy_is_bitwise_the_engines_naive_controller(action_type):
    steps = 300
    env = TurbulentNavigationVectorEnv(config(), action_type=action_type, episode_time=np.inf)
    env.reset(seed=4)
    terminations = 0
    for _ in range(steps):
        terminations += env.step(env.naive_actions())[2].sum()
    cfg = engine_config(config())
    cfg["swimmers"]["controller"] = "naive"
    engine = Engine(cfg)
    for _ in range(steps):
        engine.step()
    got, want = env.engine.arrivals.to_arrays(), engine.arrivals.to_arrays()
    assert terminations > 3 and (got["population"] == 0).sum() >= terminations - 1, "the test needs arrivals"
    for key in want:
        assert np.array_equal(got[key], want[key]), f"arrivals ({key}) differ from the naive engine's"
    for name in ("position", "direction", "target"):
        assert np.array_equal(getattr(env.engine.shards[0].master, name),
                              getattr(engine.shards[0].master, name)), f"master {name} differs"


def test_step_applies_the_action_to_the_observation_returned_before():
    """The engine's sense pass at iteration n sees exactly the observation the agent was shown."""
    env = TurbulentNavigationVectorEnv(config(), velocity_gradient=False)
    obs, _ = env.reset(seed=2)
    seen = []
    callback = env.live._control
    env.engine.controller = lambda observation: (seen.append(observation), callback(observation))[1]
    layout = env.layout.blocks
    for k in range(20):
        next_obs, *_ = env.step(np.full(env.num_envs, k % 4))
        o = seen[-1]
        assert o.step == k
        for block, value in (("velocity", o.velocity / env.engine.u_rms), ("direction", o.direction),
                             ("target_direction", o.target_direction)):
            assert np.array_equal(obs[:, layout[block]], value.astype(np.float32)), (
                f"step {k}: the engine sensed another {block} than the observation shown")
        obs = next_obs


# ------------------------------------------------------------------------------------ episodes
def test_arrival_terminates_and_the_next_step_is_a_fresh_release():
    env = TurbulentNavigationVectorEnv(config(), episode_time=np.inf)
    env.reset(seed=4)
    radius, r0 = env.live.target_radius / env.live.length, 0.06
    distance = env.layout.blocks["target_distance"]
    for _ in range(400):
        obs, reward, terminated, truncated, _ = env.step(env.naive_actions())
        if terminated.any():
            break
    assert terminated.any(), "a naive swimmer released 0.06 L from its target must arrive"
    assert (obs[terminated, distance] < radius).all() and not truncated[terminated].any()
    ids = np.flatnonzero(terminated)
    obs, reward, terminated2, truncated2, info = env.step(env.naive_actions())
    assert (reward[ids] == 0.0).all() and not terminated2[ids].any() and not truncated2[ids].any(), (
        "NEXT_STEP autoreset: the step after an arrival returns reward 0 and no flags")
    assert np.allclose(obs[ids, distance], r0, atol=1e-6) and (info["episode_time"][ids] == 0.0).all(), (
        "the step after an arrival returns the new episode's first observation (a release)")
    arrivals = env.engine.arrivals.to_arrays()
    assert set(ids) <= set(arrivals["swimmer_id"][arrivals["population"] == 0].tolist())


def test_time_limit_truncates_and_the_next_step_re_releases():
    env = TurbulentNavigationVectorEnv(config(6, release_distance=0.3), episode_time=0.5)
    env.reset(seed=1)
    limit = 0.5 * env.engine.tau_omega
    for _ in range(400):
        _, _, terminated, truncated, info = env.step(env.naive_actions())
        if truncated.any():
            break
    assert truncated.any() and not terminated[truncated].any()
    assert (info["episode_time"][truncated] * env.engine.tau_omega >= limit).all()
    ids = np.flatnonzero(truncated)
    before = env.engine.shards[0].master.position[ids].copy()
    obs, reward, _, truncated2, info = env.step(env.naive_actions())
    assert (reward[ids] == 0.0).all() and not truncated2[ids].any()
    assert (info["episode_time"][ids] == 0.0).all(), "a truncated swimmer's next episode starts at once"
    assert not np.array_equal(env.engine.shards[0].master.position[ids], before), "it is re-released"
    assert np.allclose(obs[ids, env.layout.blocks["target_distance"]], 0.3, atol=1e-6)


# -------------------------------------------------------------------------------------- rewards
def test_progress_reward_is_positive_toward_the_target_and_negative_away():
    cfg = config(8, release_distance=0.3, swim_speed_ratio=20.0, reorientation_ratio=0.0)
    env = TurbulentNavigationVectorEnv(cfg, episode_time=np.inf)
    for action, sign in ((T, 1.0), (MINUS_T, -1.0)):
        env.reset(seed=3)
        distance = env.live.sensed.distance.copy()
        for _ in range(6):      # 6 V_s dt = 0.19 L: no arrival from 0.3 L
            dt = env.engine.flow_side.dt
            _, reward, *_ = env.step(np.full(env.num_envs, action))
            assert (sign * reward > 0.5).all(), f"action {action}: reward {reward}"
            expected = (distance - env.live.sensed.distance) / (env.live.swim_speed * dt)
            assert np.array_equal(reward, expected), "reward = Δ(distance) / (V_s dt)"
            distance = env.live.sensed.distance.copy()


def test_adversarial_reward_is_the_engines_reward_of_the_following_state_change():
    """The step that brings a master to X_{n+1} earns the R^AD the engine reports there (at n+1)."""
    env = TurbulentNavigationVectorEnv(config(20, release_distance=0.3), reward="adversarial",
                                       reward_unit="length", episode_time=np.inf)
    env.reset(seed=5)
    records, engine_step = [], env.engine.step
    env.engine.step = lambda: records.append(engine_step()) or records[-1]
    rng = np.random.default_rng(0)
    rewards = [env.step(rng.integers(0, 4, env.num_envs))[1] for _ in range(150)]
    checked = 0
    for reward, following in zip(rewards, records[1:]):
        changes = following.state_changes
        expected = np.zeros(env.num_envs)
        expected[changes.swimmer_id.astype(np.int64)] = changes.reward / env.live.length
        assert np.array_equal(reward, expected), "env reward = the engine's R^AD of the next iteration"
        checked += len(changes.swimmer_id)
    assert checked > 20, "the test needs state changes"


# ---------------------------------------------------------------------------------- observations
@pytest.mark.parametrize("dim, action_type", [(2, "continuous"), (3, "discrete"), (3, "continuous")])
def test_observations_are_float32_in_their_space_2d_and_3d(dim, action_type):
    env = TurbulentNavigationVectorEnv(config(16 if dim == 3 else 12, dim=dim, release_distance=0.1),
                                       action_type=action_type, episode_time=1.0)
    obs, _ = env.reset(seed=7)
    blocks = env.layout.blocks
    assert env.single_observation_space.shape == ((24,) if dim == 2 else (35,))
    assert env.single_action_space.shape == ((dim,) if action_type == "continuous" else ())
    env.action_space.seed(0)
    for _ in range(30):
        assert obs.dtype == np.float32 and obs in env.observation_space
        for name in ("direction", "target_direction"):
            assert np.allclose(np.linalg.norm(obs[:, blocks[name]], axis=1), 1.0, atol=1e-6), f"|{name}| = 1"
        assert (obs[:, blocks["state"]].sum(axis=1) == 1.0).all(), "the state is one-hot"
        assert np.allclose(obs[:, blocks["velocity_gradient"]].reshape(-1, dim, dim).trace(axis1=1, axis2=2),
                           0.0, atol=1e-4), "∇·u = 0: the gradient block is traceless"
        obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        assert reward.dtype == np.float64 and terminated.dtype == truncated.dtype == np.bool_


def test_invalid_options_and_controllers_are_refused_by_name():
    with pytest.raises(ParameterError, match="episode_time"):
        TurbulentNavigationVectorEnv(config(2), episode_time=0.0)
    with pytest.raises(ParameterError, match="action_type"):
        TurbulentNavigationVectorEnv(config(2), action_type="box")
    with pytest.raises(ParameterError, match="swimmers.controller"):
        TurbulentNavigationVectorEnv({"flow": {"n": 16}, "swimmers": {"controller": "naive"}})
    with pytest.raises(ValueError, match="integers in"):
        env = TurbulentNavigationVectorEnv(config(2))
        env.reset(seed=1)
        env.step(np.array([0, 4]))
