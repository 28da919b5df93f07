"""The Gymnasium environments: API conformance, residual semantics, truncation, bad input, rendering."""

from __future__ import annotations

import math
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest

import atlas_env  # noqa: F401  (registers the envs)
from atlas_env.envs.atlas_stand import STAND_LAYOUT, AtlasStandEnv
from atlas_env.envs.atlas_walk import (ACTION_SIZE, OBSERVATION_SIZE, WALK_LAYOUT, AtlasWalkEnv, AtlasWalkV0Env,
                                       WalkRewardScales)
from atlas_env.envs.commands import COMMAND_LIMITS
from atlas_env.envs.residual_env import OBSERVATION_BOUND, PRIVILEGED_LAYOUT
from atlas_env.envs.standing import yaw_of_quat_xyzw

ENV_IDS = ("AtlasWalk-v1", "AtlasStand-v0")
# The compiled core makes seeded episodes bit-identical (with the Python core, proxsuite's module made two
# solves of the same QP differ in the last bit): the determinism tests below compare bit for bit.

def _zero(env):
    return np.zeros(env.action_space.shape, dtype=env.action_space.dtype)


def _rollout(env, seed, steps, action=None, options=None):
    obs, info = env.reset(seed=seed, options=options)
    out = [(obs, None, info)]
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(_zero(env) if action is None else action)
        out.append((obs, reward, info))
        if terminated or truncated:
            break
    return out


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_gymnasium_check_env_passes_without_warnings(env_id):
    from gymnasium.utils.env_checker import check_env
    from gymnasium.utils.passive_env_checker import env_render_passive_checker

    env = gym.make(env_id, episode_s=1.0, render_mode="rgb_array", width=64, height=48)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # The render check makes an env of every declared mode, "human" too, which needs a display;
        # rgb_array rendering is checked here and below.
        check_env(env.unwrapped, skip_render_check=True)
        env_render_passive_checker(env.unwrapped)
    env.close()
    env.close()  # closing twice is allowed


@pytest.mark.slow
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_gymnasium_check_env_passes_ten_times_in_a_row(env_id):
    """Issue 11's acceptance: check_env (its step-determinism check included) on ten fresh envs in a row."""
    from gymnasium.utils.env_checker import check_env

    for attempt in range(10):
        env = gym.make(env_id, episode_s=1.0, render_mode="rgb_array", width=64, height=48)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            check_env(env.unwrapped, skip_render_check=True)
        env.close()


def test_human_rendering_without_a_display_is_a_clear_error(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    env = AtlasStandEnv(episode_s=0.4, render_mode="human")
    with pytest.raises(RuntimeError, match="needs a display"):
        env.reset(seed=0)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_gymnasium_checks_but_step_determinism_pass_without_warnings(env_id):
    """Every check of ``check_env`` but ``check_step_determinism``, each on its own (so a failure names its check)."""
    import gymnasium.utils.env_checker as checker
    from gymnasium.utils.passive_env_checker import (env_render_passive_checker, env_reset_passive_checker,
                                                     env_step_passive_checker)

    env = gym.make(env_id, episode_s=1.0, render_mode="rgb_array", width=64, height=48).unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        checker.check_action_space(env.action_space)
        checker.check_observation_space(env.observation_space)
        checker.check_reset_return_type(env)
        checker.check_reset_seed_determinism(env)
        checker.check_reset_options(env)
        checker.check_reset_return_info_deprecation(env)
        env_reset_passive_checker(env)
        env_step_passive_checker(env, env.action_space.sample())
        checker.check_returned_data_not_reused(env)
        env_render_passive_checker(env)
        checker.check_seed_deprecation(env)
        checker.check_space_limit(env.action_space, "action")
        checker.check_space_limit(env.observation_space, "observation")
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_sb3_check_env_passes_without_warnings(env_id):
    from stable_baselines3.common.env_checker import check_env

    env = gym.make(env_id, episode_s=1.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, warn=True)
    assert env.action_space.dtype == np.float32


def _zero_residual_and_baseline(cls):
    kwargs = {"episode_s": 0.8, "randomization": "nominal"}
    a = _rollout(cls(residual=True, **kwargs), 2, 20)
    b = _rollout(cls(residual=False, **kwargs), 2, 20, action=np.ones(len(cls.action_names), np.float32))
    assert len(a) == len(b) == 21
    return a, b


@pytest.mark.parametrize("cls", (AtlasWalkEnv, AtlasStandEnv))
def test_zero_residual_is_the_controller_only_baseline_bit_for_bit(cls):
    for (oa, ra, ia), (ob, rb, ib) in zip(*_zero_residual_and_baseline(cls)):
        assert np.array_equal(oa, ob) and ra == rb and pickle.dumps(ia) == pickle.dumps(ib)


@pytest.mark.parametrize("cls", (AtlasWalkEnv, AtlasStandEnv))
def test_zero_residual_is_the_controller_only_baseline(cls):
    """To 1e-9 while the solver is not bit-deterministic (the actions of the baseline are ignored)."""
    for (oa, ra, ia), (ob, rb, ib) in zip(*_zero_residual_and_baseline(cls)):
        assert np.allclose(oa, ob, rtol=0, atol=1e-6) and (ra is rb is None or abs(ra - rb) < 1e-9)
        assert ia["steps_taken"] == ib["steps_taken"] and abs(ia["localization_error_m"] - ib["localization_error_m"]) < 1e-9


def test_the_residual_moves_the_walking_knobs():
    env = AtlasWalkEnv(randomization="none", episode_s=1.0, command={"forward_mps": 0.4})
    env.reset(seed=0)
    env.step(np.array([1.0, -1.0, 0.5, 1.0, -1.0, 0.0], np.float32))
    knobs = env.controller.walking.knobs
    assert knobs.icp_gains.kp_parallel == pytest.approx(7.5 * 1.5)
    assert knobs.icp_gains.kp_perpendicular == pytest.approx(5.0 * 0.5)
    assert knobs.icp_gains.ki == pytest.approx(2.0 * 1.5)
    assert knobs.swing_duration_s == pytest.approx(0.75) and knobs.transfer_duration_s == pytest.approx(0.15)


def test_the_residual_moves_the_standing_icp_gains():
    env = AtlasStandEnv(randomization="none", episode_s=1.0)
    env.reset(seed=0)
    nominal = env.controller.balance.icp_gains
    capture = env.controller.config.capture_step
    env.step(np.array([1.0, -0.5, -1.0, 1.0], np.float32))
    gains = env.controller.balance.icp_gains
    assert gains.kp_parallel == pytest.approx(nominal.kp_parallel * 1.5)
    assert gains.kp_perpendicular == pytest.approx(nominal.kp_perpendicular * 1.5)
    assert gains.ki == pytest.approx(nominal.ki * 0.5)
    knobs = env.controller.capture_step.knobs  # the capture step's timing and trigger
    assert knobs.swing_duration_s == pytest.approx(capture.swing_duration_s * 0.7)
    assert knobs.trigger_margin_m == pytest.approx(capture.trigger_margin_m * 1.5)


def test_info_reports_the_nominal_knobs_for_a_zero_action_and_the_moved_ones_for_a_residual():
    from atlas_env.controller.walking import WalkingKnobs
    from atlas_env.envs.atlas_walk import WALK_KNOB_ENTRIES

    nominal = WalkingKnobs()  # the controller's knobs without a residual
    expected_zero = {"icp_kp_parallel_per_s": nominal.icp_gains.kp_parallel,
                     "icp_kp_perpendicular_per_s": nominal.icp_gains.kp_perpendicular,
                     "icp_ki_per_s2": nominal.icp_gains.ki, "swing_duration_s": nominal.swing_duration_s,
                     "transfer_duration_s": nominal.transfer_duration_s, "swing_retime_s": 0.0}
    zero = _rollout(AtlasWalkEnv(randomization="none", episode_s=1.6, command={"forward_mps": 0.4}), 0, 100)
    assert [e.name for e in WALK_KNOB_ENTRIES] == list(expected_zero)
    for _, _, info in zero[1:]:
        assert info["knobs"] == pytest.approx(expected_zero, abs=1e-12)
    action = np.array([1.0, -1.0, 0.5, 1.0, -1.0, 1.0], np.float32)
    moved = _rollout(AtlasWalkEnv(randomization="none", episode_s=1.6, command={"forward_mps": 0.4}), 0, 100, action)
    retimes = []
    for _, _, info in moved[1:]:
        k = info["knobs"]
        # residual scales 0.5 (gains), 1.0 (integral), 0.15 s (swing), 0.1 s (transfer), 0.3 (re-timing)
        assert k["icp_kp_parallel_per_s"] == pytest.approx(7.5 * 1.5)
        assert k["icp_kp_perpendicular_per_s"] == pytest.approx(5.0 * 0.5)
        assert k["icp_ki_per_s2"] == pytest.approx(2.0 * 1.5)
        assert k["swing_duration_s"] == pytest.approx(0.75) and k["transfer_duration_s"] == pytest.approx(0.15)
        retimes.append(k["swing_retime_s"])
        if info["conditions"]["walking_state"] != "swing":
            assert k["swing_retime_s"] == 0.0  # re-timing acts on a swing only
    # +1 re-times each swing once, 30 % longer than planned: one step per swing with a positive change
    swings = sum(1 for a, b in zip(moved[1:], moved[2:]) if a[2]["conditions"]["walking_state"] != "swing"
                 and b[2]["conditions"]["walking_state"] == "swing")
    positive = [r for r in retimes if r != 0.0]
    assert len(positive) >= swings >= 1 and all(0.0 < r < 0.3 * 0.75 + 1e-9 for r in positive)


def test_info_reports_the_standing_gains_in_use():
    from atlas_env.envs.atlas_stand import STAND_KNOB_ENTRIES

    env = AtlasStandEnv(randomization="none", episode_s=0.4)
    steps = _rollout(env, 0, 100)
    config = env.controller_config.balance
    omega0 = env.controller.balance.omega0
    capture = env.controller_config.capture_step
    for _, _, info in steps[1:]:  # the balance config's dimensionless gain times omega0 (IcpFeedbackGains)
        assert info["knobs"] == pytest.approx({"icp_kp_per_s": config.icp_gain * omega0,
                                               "icp_ki_per_s2": config.icp_integral_gain,
                                               "capture_swing_duration_s": capture.swing_duration_s,
                                               "capture_trigger_margin_m": capture.trigger_margin_m})
    assert list(steps[1][2]["knobs"]) == [e.name for e in STAND_KNOB_ENTRIES]
    moved_env = AtlasStandEnv(randomization="none", episode_s=0.4)
    moved = _rollout(moved_env, 0, 100, np.array([1.0, -0.5, 1.0, -1.0], np.float32))
    r = moved_env.residual_scales
    for _, _, info in moved[1:]:
        assert info["knobs"]["icp_kp_per_s"] == pytest.approx(1.5 * config.icp_gain * omega0)
        assert info["knobs"]["icp_ki_per_s2"] == pytest.approx(0.5 * config.icp_integral_gain)
        assert info["knobs"]["capture_swing_duration_s"] == pytest.approx(
            capture.swing_duration_s * (1 + r.capture_swing_fraction))
        assert info["knobs"]["capture_trigger_margin_m"] == pytest.approx(
            capture.trigger_margin_m * (1 - r.capture_margin_fraction))


def test_info_conditions_are_the_steps_support_terrain_pushes_and_friction():
    from atlas_env.envs.residual_env import CONDITION_ENTRIES

    # hard, with pushes often enough to meet some in 4 s, mild enough not to fall, and walking forward far
    # enough to leave the flat start onto mostly raised tiles
    env = AtlasWalkEnv(randomization={"level": "hard", "push_interval_s": [1.0, 1.5],
                                      "push_velocity_change_m_s": [0.1, 0.2], "terrain_raised_fraction": 0.9},
                       command={"forward_mps": 0.4}, episode_s=4.0)
    steps = _rollout(env, 2, 200)
    draw = env.draw
    assert len(draw.pushes) >= 1 and draw.terrain is not None and not steps[-1][2]["fell"]
    infos = [info for _, _, info in steps[1:]]
    assert all(list(i["conditions"]) == [e.name for e in CONDITION_ENTRIES] for i in infos)
    times = np.arange(1, len(infos) + 1) * env.dt
    for t, info in zip(times, infos):
        c = info["conditions"]
        assert c["friction"] == pytest.approx(draw.friction)
        assert (c["support"] == "double") == (c["walking_state"] != "swing")
        assert 0.0 <= c["gait_phase"] <= 2.0
        # the push in force during the step [t - dt, t): each drawn push shows in the steps it overlaps
        overlapping = [p for p in draw.pushes if p.start_s < t - 1e-9 and p.start_s + p.duration_s > t - env.dt + 1e-9]
        force = np.linalg.norm(c["push_force_n"])
        assert force == pytest.approx(sum(np.linalg.norm(p.force_n) for p in overlapping))
        started = [p.start_s for p in draw.pushes if p.start_s <= t + 1e-9]
        assert (c["time_since_push_s"] is None) == (not started)
    swinging = [i for i in infos if i["conditions"]["walking_state"] == "swing"]
    assert {i["conditions"]["support"] for i in swinging} == {"left", "right"}
    # the terrain is unperceived, 1 to 3 cm tiles: the feet meet some of it
    heights = np.array([i["conditions"]["ground_height_under_feet_m"] for i in infos])
    assert heights.max() >= 0.01 and heights.min() >= 0.0 and heights.max() <= 0.03 + 1e-9
    flat = _rollout(AtlasWalkEnv(randomization="none", episode_s=0.4), 0, 100)
    assert all(i["conditions"]["ground_height_under_feet_m"] == [0.0, 0.0] and i["conditions"]["push_force_n"] == [0.0] * 3
               for _, _, i in flat)


def test_swing_is_retimed_at_most_once():
    env = AtlasWalkEnv(randomization="none", episode_s=2.0, command={"forward_mps": 0.4})
    env.reset(seed=0)
    ends = {}
    for _ in range(40):
        env.step(np.array([0, 0, 0, 0, 0, 1.0], np.float32))
        swing = env.controller.walking.swing
        if swing is not None:
            ends.setdefault(id(swing), set()).add(round(swing.planned_end_time, 6))
    assert ends and all(len(v) <= 2 for v in ends.values())  # planned end, then at most one re-timing


# ---- truncation ---------------------------------------------------------------------------------------

def test_the_env_owns_truncation():
    env = gym.make("AtlasWalk-v1", episode_s=0.4, policy_rate_hz=50, randomization="none")
    assert env.spec.max_episode_steps is None and env.unwrapped.dt == pytest.approx(0.02)
    steps = _rollout(env, 0, 100)
    assert len(steps) - 1 == 20 and env.unwrapped.sim.time == pytest.approx(0.4)
    default = gym.make("AtlasWalk-v1", policy_rate_hz=50).unwrapped
    assert default.max_episode_steps == 500 and default.max_episode_steps * default.dt == pytest.approx(10.0)
    assert gym.make("AtlasStand-v0").unwrapped.dt == pytest.approx(0.04)
    with pytest.raises(ValueError, match="whole number of policy periods"):
        AtlasWalkEnv(episode_s=0.41)


@pytest.mark.slow
def test_a_20_s_episode_through_gym_make():
    env = gym.make("AtlasWalk-v1", episode_s=20, randomization="none", residual=False, command={"forward_mps": 0.3})
    steps = _rollout(env, 0, 10_000)
    assert len(steps) - 1 == 500 and env.unwrapped.sim.time == pytest.approx(20.0)
    info = steps[-1][2]
    assert not info["fell"] and info["is_success"] and info["distance_m"] > 0.8 * 0.3 * 20


# ---- observation, reward, info ------------------------------------------------------------------------

@pytest.mark.parametrize("cls,layout", ((AtlasWalkEnv, WALK_LAYOUT), (AtlasStandEnv, STAND_LAYOUT)))
def test_observation_structure_and_documentation(cls, layout):
    env = cls(episode_s=0.4, privileged_observation=True)
    slices = env.observation_structure
    covered = np.concatenate([np.arange(env.observation_space.shape[0])[s] for s in slices.values()])
    assert np.array_equal(covered, np.arange(env.observation_space.shape[0]))
    assert np.isfinite(env.observation_space.low).all() and (env.observation_space.high == OBSERVATION_BOUND).all()
    for entry in layout:
        assert entry.name in cls.__doc__
    obs, info = env.reset(seed=0)
    priv = info["privileged_observation"]
    assert priv.shape == (sum(e.size for e in PRIVILEGED_LAYOUT),) and env.observation_space.contains(obs)
    assert "privileged_observation" not in AtlasWalkEnv(episode_s=0.4).reset(seed=0)[1]


def test_observation_reads_the_command_and_the_privileged_one_the_truth():
    env = AtlasWalkEnv(randomization="nominal", episode_s=0.4, privileged_observation=True)
    obs, info = env.reset(seed=0, options={"command": {"forward_mps": 0.3, "lateral_mps": -0.1, "yaw_rate_radps": 0.2}})
    assert obs[env.observation_structure["command"]] == pytest.approx([0.3, -0.1, 0.2])
    friction = info["privileged_observation"][env.privileged_observation_structure["friction"]]
    assert friction == pytest.approx(info["randomization"]["friction"])
    assert float(env.sim.model.geom_friction[env.sim.model.geom("l_sole").id, 0]) == pytest.approx(friction[0])


def test_reward_terms_follow_their_definitions_and_info_has_the_measurements():
    env = AtlasWalkEnv(episode_s=0.6, reward_scales={"alive": 2.0, "fall": -10.0, "progress": 3.0})
    steps = _rollout(env, 1, 100, action=np.full(ACTION_SIZE, 0.2, np.float32))
    scales = env.reward_scales
    for k, (_, reward, info) in enumerate(steps[1:]):
        terms, before = info["reward_terms"], steps[k][2]
        # progress: this step's share of the commanded distance covered, at most 1
        fraction = ((info["distance_m"] - before.get("distance_m", 0.0))
                    / (info["commanded_distance_m"] - before.get("commanded_distance_m", 0.0)))
        assert terms["progress"] == pytest.approx(3.0 * min(fraction, 1.0))
        # each term against what the test knows: the scales it set, no fall, a constant action (so no
        # action change after the first step), tracking errors of a walking robot (signs and sizes)
        assert terms["alive"] == 2.0 and terms["fall"] == 0.0 and not info["fell"]
        if k > 0:
            assert terms["action_rate"] == 0.0
        assert scales.velocity_tracking * 1.0 < terms["velocity_tracking"] <= 0.0
        assert terms["icp_tracking"] == pytest.approx(scales.icp_tracking * info["icp_tracking_error_m"])
        assert 0.0 <= info["icp_tracking_error_m"] < 0.1 and np.isfinite(reward)
    final = steps[-1][2]
    for key in ("fell", "is_success", "distance_m", "speed_mps", "icp_tracking_error_m", "localization_error_m",
                "slip_m", "steps_taken", "step_adjustments", "reward_terms", "randomization"):
        assert key in final
    assert "is_success" not in steps[-2][2] and "randomization" in steps[0][2]
    assert final["distance_m"] > 0.03 and final["commanded_distance_m"] > 0.1
    assert WalkRewardScales().progress == 0.0  # v1's reward without it


@pytest.mark.parametrize("cls", (AtlasWalkEnv, AtlasStandEnv))
def test_a_steps_reward_and_info_read_the_truth_at_its_end(cls):
    env = cls(randomization="nominal", episode_s=0.4, privileged_observation=True)
    env.reset(seed=0)
    for _ in range(3):
        _, _, _, _, info = env.step(_zero(env))
    truth = env.sim.truth()
    pelvis_error = env.controller.state.q[:3] - truth.q[:3]
    assert info["localization_error_m"] == float(np.linalg.norm(pelvis_error))
    scale = next(e.scale for e in PRIVILEGED_LAYOUT if e.name == "pelvis_estimation_error_m")
    privileged = info["privileged_observation"][env.privileged_observation_structure["pelvis_estimation_error_m"]]
    assert np.array_equal(privileged, np.float32(pelvis_error / scale))
    if cls is AtlasStandEnv:
        com_offset = float(np.linalg.norm(truth.com[:2] - env.controller.balance.com_setpoint_xy))
        assert info["reward_terms"]["com_offset"] == env.reward_scales.com_offset * com_offset
        assert info["distance_m"] == math.dist(truth.com[:2], env._com_start)


def test_progress_pays_the_commanded_share_of_distance_at_most_once_per_step():
    env = AtlasWalkEnv(randomization="none", episode_s=0.4, reward_scales={"progress": 2.0},
                       command={"forward_mps": 0.4})
    env.reset(seed=0)
    truth = env.sim.truth()
    yaw = yaw_of_quat_xyzw(truth.q[3:7])
    forward = np.array([np.cos(yaw), np.sin(yaw)])  # the commanded direction in the world
    commanded_m = 0.4 * env.dt
    zero = np.zeros(ACTION_SIZE)
    def progress(displacement):
        return env._reward_terms(zero, np.zeros(2), 0.0, displacement, 0.0, truth)["progress"]
    assert progress(0.5 * commanded_m * forward) == pytest.approx(1.0)
    assert progress(3.0 * commanded_m * forward) == pytest.approx(2.0)  # outrunning the command pays no more
    assert progress(-0.25 * commanded_m * forward) == pytest.approx(-0.5)  # walking back costs
    sideways = np.array([-forward[1], forward[0]])
    assert progress(commanded_m * sideways) == pytest.approx(0.0, abs=1e-12)


def test_success_needs_the_commanded_distance():
    env = AtlasWalkEnv(randomization="none", residual=False, episode_s=4.0, command={"forward_mps": 0.4})
    final = _rollout(env, 0, 100)[-1][2]
    assert final["is_success"] and final["distance_m"] >= 0.8 * final["commanded_distance_m"]
    env._commanded_distance_m, env._distance_m = 1.0, 0.7  # short of the command without a fall: a failure
    assert not env._success()


def test_commands_from_options_and_resampling():
    env = AtlasWalkEnv(randomization="hard", episode_s=1.2, command_resample_s=0.4)
    steps = _rollout(env, 3, 100)
    commands = {tuple(info["command"].values()) for _, _, info in steps}
    assert len(commands) == 3  # the first draw, re-drawn at 0.4 s and 0.8 s
    fixed = _rollout(AtlasWalkEnv(episode_s=0.4), 3, 100, options={"command": [0.1, 0.0, -0.1]})
    assert all(info["command"] == {"forward_mps": 0.1, "lateral_mps": 0.0, "yaw_rate_radps": -0.1}
               for _, _, info in fixed)


def test_walks_sideways_and_turns_on_command():
    env = AtlasWalkEnv(randomization="none", residual=False, episode_s=4.0,
                       command={"forward_mps": 0.0, "lateral_mps": 0.15, "yaw_rate_radps": 0.0})
    env.reset(seed=0)
    start = env.sim.truth().q[:2].copy()
    while not env.step(_zero(env))[3]:
        pass
    moved = env.sim.truth().q[:2] - start
    assert moved[1] > 0.3 and abs(moved[0]) < 0.1


# ---- vector envs, pickling ------------------------------------------------------------------------------

@pytest.mark.slow  # (worker processes: about 4 s each)
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_async_vector_env_and_subproc_vec_env(env_id):
    from stable_baselines3.common.vec_env import SubprocVecEnv

    envs = gym.make_vec(env_id, num_envs=2, vectorization_mode="async", episode_s=0.4)
    obs, _ = envs.reset(seed=0)
    for _ in range(3):
        obs, reward, *_ = envs.step(np.zeros(envs.action_space.shape, np.float32))
    assert obs.shape[0] == 2 and np.isfinite(reward).all()
    envs.close()
    # SB3 starts its workers by forkserver: "atlas_env:" makes Gymnasium import (and so register) the
    # package in each worker.
    sb3 = SubprocVecEnv([lambda: gym.make(f"atlas_env:{env_id}", episode_s=0.4)] * 2)
    sb3.seed(0)
    sb3.reset()
    obs, reward, *_ = sb3.step(np.zeros((2, *sb3.action_space.shape), np.float32))
    assert obs.shape[0] == 2 and np.isfinite(reward).all()
    sb3.close()


@pytest.mark.parametrize("cls", (AtlasWalkEnv, AtlasStandEnv))
def test_pickles(cls):
    env = cls(episode_s=0.4, randomization="hard")
    clone = pickle.loads(pickle.dumps(env))
    assert isinstance(clone, cls) and clone.episode_s == 0.4 and clone.randomization == env.randomization
    env.reset(seed=0)
    clone = pickle.loads(pickle.dumps(env))  # after reset too (EzPickle rebuilds from the arguments)
    assert clone.sim is None


def test_v0_spaces_are_kept_for_v0_policies():
    env = gym.make("AtlasWalk-v0", randomize=False, episode_s=0.4).unwrapped
    assert isinstance(env, AtlasWalkV0Env)
    assert env.observation_space == gym.spaces.Box(-np.inf, np.inf, (OBSERVATION_SIZE - 2,), np.float32)
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (ACTION_SIZE,), np.float64)
    obs, _ = env.reset(seed=0, options={"command": [0.3, 0.0, 0.0]})
    assert obs.shape == (27,) and obs[20] == pytest.approx(0.3)  # v0's commanded speed


def test_the_v0_policy_still_loads_and_acts():
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from pathlib import Path

    folder = Path(__file__).resolve().parents[1] / "policies" / "ppo_residual_80k"
    venv = VecNormalize.load(str(folder / "vecnormalize.pkl"),
                             DummyVecEnv([lambda: gym.make("AtlasWalk-v0", episode_s=0.4)]))
    model = PPO.load(str(folder / "model.zip"), env=venv)
    obs = venv.reset()
    action, _ = model.predict(obs, deterministic=True)
    obs, reward, *_ = venv.step(action)
    assert action.shape == (1, ACTION_SIZE) and np.isfinite(reward).all()


def test_the_walk_command_line_refuses_unsupported_commands(capsys):
    from atlas_env.cli import main

    assert main(["walk", "--speed", "0.55", "--lateral", "0.2", "--steps", "2", "--quiet"]) != 0
    assert "outside the controller's range" in capsys.readouterr().err


# ---- bad input --------------------------------------------------------------------------------------------

@pytest.mark.parametrize("cls", (AtlasWalkEnv, AtlasStandEnv))
def test_bad_actions_are_refused(cls):
    env = cls(episode_s=0.4, randomization="none")
    n = len(cls.action_names)
    with pytest.raises(RuntimeError, match="before reset"):
        env.step(np.zeros(n, np.float32))
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.full(n, np.nan))
    with pytest.raises(ValueError, match=r"within \[-1, 1\]"):
        env.step(np.full(n, 1.5))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(n + 1))


def test_bad_arguments_are_refused():
    with pytest.raises(TypeError):
        gym.make("AtlasWalk-v1", sped=0.3)
    with pytest.raises(TypeError):
        gym.make("AtlasStand-v0", command={"forward_mps": 0.2})
    with pytest.raises(ValueError, match="unknown randomization level 'wobbly'"):
        AtlasWalkEnv(randomization="wobbly")
    with pytest.raises(ValueError, match="unknown randomization keys"):
        AtlasWalkEnv(randomization={"frction_range": (0.5, 1.0)})
    with pytest.raises(TypeError, match="randomization must be"):
        AtlasWalkEnv(randomization=3)
    with pytest.raises(ValueError, match="outside the controller's range"):
        AtlasWalkEnv(command={"forward_mps": 0.9})
    with pytest.raises(ValueError, match="outside the controller's range"):
        AtlasWalkEnv(command={"forward_mps": 0.55, "lateral_mps": 0.2})  # each alone is supported
    with pytest.raises(ValueError, match="unknown command keys"):
        AtlasWalkEnv(command={"speed": 0.3})
    with pytest.raises(ValueError, match="unknown reward_scales keys"):
        AtlasWalkEnv(reward_scales={"alivee": 1.0})
    with pytest.raises(ValueError, match="finite"):
        AtlasStandEnv(residual_scales={"kp_fraction": float("nan")})
    with pytest.raises(ValueError, match="policy_rate_hz"):
        AtlasWalkEnv(policy_rate_hz=33.0)
    with pytest.raises(ValueError, match="render_mode"):
        AtlasWalkEnv(render_mode="ascii")
    with pytest.raises(ValueError, match="command_resample_s"):
        AtlasWalkEnv(command_resample_s=-1.0)


def test_bad_reset_options_are_refused():
    env = AtlasWalkEnv(episode_s=0.4)
    with pytest.raises(TypeError, match="options must be a dict"):
        env.reset(seed=0, options=[("command", 0.3)])
    with pytest.raises(ValueError, match="unknown reset options"):
        env.reset(seed=0, options={"comand": [0.3, 0, 0]})
    with pytest.raises(ValueError, match="outside the controller's range"):
        env.reset(seed=0, options={"command": [0.3, 0.5, 0.0]})
    with pytest.raises(TypeError, match="a command must be"):
        env.reset(seed=0, options={"command": "fast"})
    with pytest.raises(ValueError, match="unknown reset options"):
        AtlasStandEnv(episode_s=0.4).reset(seed=0, options={"command": [0.3, 0, 0]})


def test_command_limits_are_one_source():
    assert AtlasWalkEnv(command={"forward_mps": COMMAND_LIMITS.forward_mps[1]}).command_ranges.forward_mps == (0.55, 0.55)
    hard = AtlasWalkEnv(randomization="hard").randomization.command
    assert hard.forward_mps == COMMAND_LIMITS.forward_mps and hard.lateral_mps == COMMAND_LIMITS.lateral_mps
    assert hard.yaw_rate_radps == COMMAND_LIMITS.yaw_rate_radps


# ---- rendering ----------------------------------------------------------------------------------------------

def test_renders_rgb_arrays_of_the_asked_size():
    env = AtlasWalkEnv(episode_s=0.4, render_mode="rgb_array", width=320, height=200, randomization="hard")
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (200, 320, 3) and frame.std() > 1.0
    env.reset(seed=1)  # a new scene (other terrain): the renderer follows it
    assert env.render().shape == (200, 320, 3)
    env.close()
    with pytest.raises(ValueError, match="no camera"):
        bad = AtlasWalkEnv(episode_s=0.4, render_mode="rgb_array", camera="nowhere")
        bad.reset(seed=0)
        bad.render()


def test_headless_gl_is_chosen_only_when_nothing_else_decides():
    from atlas_env.envs.rendering import choose_headless_gl

    environ: dict[str, str] = {}
    assert choose_headless_gl(environ, "linux", imported=()) == "egl" and environ["MUJOCO_GL"] == "egl"
    assert choose_headless_gl(environ, "linux", imported=()) is None  # set now: left alone
    for environ, platform, imported in (({"DISPLAY": ":0"}, "linux", ()), ({"WAYLAND_DISPLAY": "w"}, "linux", ()),
                                        ({}, "darwin", ()), ({}, "linux", ("mujoco",))):
        assert choose_headless_gl(environ, platform, imported) is None and "MUJOCO_GL" not in environ


def test_headless_rendering_works_out_of_the_box():
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM", "DISPLAY",
                                                            "WAYLAND_DISPLAY")}
    code = ("import gymnasium as gym, atlas_env; e = gym.make('AtlasStand-v0', render_mode='rgb_array', width=64,"
            " height=48); e.reset(seed=0); print(e.render().shape)")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "(48, 64, 3)" in out.stdout


# ---- determinism across processes -----------------------------------------------------------------------

_ROLLOUT_SCRIPT = """
import pickle, sys
import numpy as np, gymnasium as gym, atlas_env
env = gym.make(sys.argv[1], randomization="hard", episode_s=10.0, privileged_observation=True)
rng = np.random.default_rng(7)
obs, info = env.reset(seed=11)
out = [obs.tobytes(), pickle.dumps(info)]
for _ in range(100):
    obs, reward, terminated, truncated, info = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
    out += [obs.tobytes(), repr(float(reward)), terminated, truncated, pickle.dumps(info)]
    if terminated or truncated:
        break
sys.stdout.buffer.write(pickle.dumps(out))
"""


def _rollouts_in_fresh_processes(env_id: str) -> list[list]:
    import subprocess
    import sys

    procs = [subprocess.Popen([sys.executable, "-c", _ROLLOUT_SCRIPT, env_id], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE) for _ in range(2)]
    outs = []
    for p in procs:
        stdout, stderr = p.communicate(timeout=900)
        assert p.returncode == 0, stderr.decode()
        outs.append(pickle.loads(stdout))
    return outs


@pytest.mark.slow
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_same_seed_same_episode_in_two_fresh_processes(env_id):
    a, b = _rollouts_in_fresh_processes(env_id)
    assert len(a) == len(b)
    first = next((k for k, (x, y) in enumerate(zip(a, b)) if x != y), None)
    assert first is None, f"the runs differ from record {first} (of {len(a)}) on"
