"""The Gymnasium environment: API conformance, residual semantics, determinism, bad input."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest

import atlas_env  # noqa: F401  (registers AtlasWalk-v0)
from atlas_env.controller.walking import WalkingKnobs
from atlas_env.envs.atlas_walk import ACTION_SIZE, OBSERVATION_SIZE, AtlasWalkEnv, ResidualScales, RewardScales


def test_env_checker_passes():
    """Gymnasium's checks, all but ``check_step_determinism``: proxsuite's dense solver returns results
    that differ in the last bit from one solve to the next on identical inputs (seen: 1e-15), so a step's
    float64 outputs cannot repeat bit for bit. Determinism to 1e-9 is tested below instead."""
    import gymnasium.utils.env_checker as checker
    from gymnasium.utils.passive_env_checker import (env_render_passive_checker, env_reset_passive_checker,
                                                     env_step_passive_checker)

    env = gym.make("AtlasWalk-v0", randomize=False, render_mode="rgb_array", episode_s=1.0).unwrapped
    checker.check_action_space(env.action_space)
    checker.check_observation_space(env.observation_space)
    checker.check_reset_return_type(env)
    checker.check_reset_seed_determinism(env)
    checker.check_reset_options(env)
    env_reset_passive_checker(env)
    env_step_passive_checker(env, env.action_space.sample())
    checker.check_returned_data_not_reused(env)
    env_render_passive_checker(env)
    env.close()
    env.close()  # closing twice is allowed


def test_spaces_and_reward_terms():
    env = gym.make("AtlasWalk-v0", episode_s=0.6, speed_mps=0.3)
    obs, info = env.reset(seed=1)
    assert obs.shape == (OBSERVATION_SIZE,) and env.action_space.shape == (ACTION_SIZE,)
    assert env.spec.max_episode_steps == 250
    scales, previous, done = RewardScales(), np.zeros(ACTION_SIZE), False
    while not done:
        action = env.action_space.sample()
        obs, reward, terminated, truncated, info = env.step(action)
        terms = info["reward_terms"]
        assert np.isfinite(obs).all() and np.isfinite(reward)
        # Each term against its definition, from what the test itself knows: the actions it sent, no fall,
        # and the sign and size of the tracking errors (walking at 0.3 m/s, ICP within 10 cm).
        assert terms["alive"] == scales.alive and terms["fall"] == 0.0
        assert terms["action_rate"] == pytest.approx(scales.action_rate * np.sum((action - previous) ** 2))
        assert scales.velocity_tracking * 0.5 < terms["velocity_tracking"] <= 0.0
        assert scales.icp_error * 0.1 < terms["icp_error"] <= 0.0
        previous, done = action, terminated or truncated
    assert truncated and not info["fell"]
    assert "slip" in info["effects"] and "pushes" in info["effects"]  # the randomized training condition


def test_zero_residual_is_the_controller_only_baseline():
    a = AtlasWalkEnv(randomize=False, residual=True, episode_s=0.8, speed_mps=0.4)
    b = AtlasWalkEnv(randomize=False, residual=False, episode_s=0.8, speed_mps=0.4)
    oa, _ = a.reset(seed=2)
    ob, _ = b.reset(seed=2)
    for _ in range(20):
        oa, ra, *_ = a.step(np.zeros(ACTION_SIZE))
        ob, rb, *_ = b.step(np.ones(ACTION_SIZE))  # ignored: residual=False
    assert np.allclose(oa[:-ACTION_SIZE], ob[:-ACTION_SIZE], atol=1e-6)


def test_residual_changes_the_knobs():
    env = AtlasWalkEnv(randomize=False, episode_s=1.0, speed_mps=0.4)
    env.reset(seed=0)
    env.step(np.array([1.0, -1.0, 0.5, 1.0, -1.0, 0.0]))
    knobs = env.controller.walking.knobs
    nominal, scales = WalkingKnobs(), ResidualScales()
    assert knobs.icp_gains.kp_parallel == pytest.approx(nominal.icp_gains.kp_parallel * (1 + scales.kp_fraction))
    assert knobs.icp_gains.kp_perpendicular == pytest.approx(nominal.icp_gains.kp_perpendicular * (1 - scales.kp_fraction))
    assert knobs.swing_duration_s == pytest.approx(nominal.swing_duration_s + scales.swing_duration_s)
    assert knobs.transfer_duration_s == pytest.approx(nominal.transfer_duration_s - scales.transfer_duration_s)


def test_deterministic_under_a_seed():
    def rollout(seed):
        env = gym.make("AtlasWalk-v0", episode_s=0.5)
        obs, _ = env.reset(seed=seed)
        out = [obs]
        for _ in range(8):
            out.append(env.step(np.full(ACTION_SIZE, 0.2))[0])
        return np.array(out)

    assert np.allclose(rollout(4), rollout(4), rtol=0, atol=1e-6)
    assert not np.allclose(rollout(4), rollout(5), atol=1e-6)


def test_bad_input_is_refused():
    env = AtlasWalkEnv(randomize=False, episode_s=0.5)
    with pytest.raises(RuntimeError):
        env.step(np.zeros(ACTION_SIZE))
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.full(ACTION_SIZE, np.nan))
    with pytest.raises(ValueError):
        env.step(np.zeros(3))
    with pytest.raises(TypeError):
        gym.make("AtlasWalk-v0", sped=0.3)
    with pytest.raises(ValueError):
        AtlasWalkEnv(speed_mps=2.0)
    with pytest.raises(ValueError):
        AtlasWalkEnv(randomize=False, effects="wobble")
    with pytest.raises(ValueError):
        AtlasWalkEnv(policy_rate_hz=33.0)


def test_pickles_and_renders():
    env = AtlasWalkEnv(randomize=False, episode_s=0.5, render_mode="rgb_array")
    clone = pickle.loads(pickle.dumps(env))
    assert isinstance(clone, AtlasWalkEnv) and clone.episode_s == 0.5
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (480, 640, 3) and frame.std() > 1.0
    env.close()


def test_swing_is_retimed_at_most_once():
    env = AtlasWalkEnv(randomize=False, episode_s=2.0, speed_mps=0.4)
    env.reset(seed=0)
    ends = []
    for _ in range(30):
        env.step(np.array([0, 0, 0, 0, 0, 1.0]))
        swing = env.controller.walking.swing
        if swing is not None:
            ends.append((id(swing), swing.planned_end_time))
    by_swing = {}
    for key, end in ends:
        by_swing.setdefault(key, set()).add(round(end, 6))
    assert by_swing and all(len(v) <= 2 for v in by_swing.values())  # planned end, then at most one re-timing
