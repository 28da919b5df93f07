"""Minimum-jerk, SO(3) and swing-foot trajectories (pure math, no MuJoCo)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from atlas_env.controller.trajectories import (
    SwingTrajectory,
    evaluate_quintic,
    hat,
    minimum_jerk,
    minimum_jerk_profile,
    minimum_jerk_rotation,
    plan_swing,
    quintic_coefficients,
    replan_swing,
    rotation_error,
    so3_exp,
    so3_log,
    vee,
)

H = 1e-6  # finite-difference step (s)


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    return pin.exp3(rng.normal(size=3))


def fd_world_omega(rot_fn, t: float) -> np.ndarray:
    """omega_world = vee(Rdot R^T) by central differences."""
    r_dot = (rot_fn(t + H) - rot_fn(t - H)) / (2 * H)
    return vee(r_dot @ rot_fn(t).T)


# ----------------------------------------------------------------------------------------------
# minimum jerk
# ----------------------------------------------------------------------------------------------


def test_minimum_jerk_boundaries_and_midpoint():
    start, goal = np.array([0.0, 1.0, -2.0]), np.array([1.0, 3.0, 2.0])
    for t, expect in [(0.0, start), (2.0, goal), (1.0, 0.5 * (start + goal))]:
        p, v, a = minimum_jerk(start, goal, 2.0, t)
        np.testing.assert_allclose(p, expect, atol=1e-12)
        if t in (0.0, 2.0):
            np.testing.assert_allclose(v, 0.0, atol=1e-12)
            np.testing.assert_allclose(a, 0.0, atol=1e-12)
    # peak velocity of minimum jerk is 1.875 * distance / duration at mid-time
    _, v_mid, a_mid = minimum_jerk(start, goal, 2.0, 1.0)
    np.testing.assert_allclose(v_mid, 1.875 * (goal - start) / 2.0)
    np.testing.assert_allclose(a_mid, 0.0, atol=1e-12)


def test_minimum_jerk_clips_time_and_zero_duration():
    p, v, a = minimum_jerk(1.0, 2.0, 1.0, -5.0)
    assert isinstance(p, np.ndarray) and p.shape == ()
    assert (float(p), float(v), float(a)) == (1.0, 0.0, 0.0)
    p, v, a = minimum_jerk(1.0, 2.0, 1.0, 7.0)
    assert (float(p), float(v), float(a)) == (2.0, 0.0, 0.0)
    p, v, a = minimum_jerk([1.0, 2.0], [3.0, 4.0], 0.0, 0.0)
    np.testing.assert_allclose(p, [3.0, 4.0])
    np.testing.assert_allclose(v, 0.0)
    np.testing.assert_allclose(a, 0.0)


def test_minimum_jerk_rates_match_finite_differences():
    start = np.array([[0.0, 1.0], [2.0, -1.0]])
    goal = np.array([[1.0, -1.0], [0.5, 3.0]])
    duration = 0.7
    for t in np.linspace(0.05, 0.65, 7):
        p_plus, v_plus, _ = minimum_jerk(start, goal, duration, t + H)
        p_minus, v_minus, _ = minimum_jerk(start, goal, duration, t - H)
        _, v, a = minimum_jerk(start, goal, duration, t)
        np.testing.assert_allclose(v, (p_plus - p_minus) / (2 * H), atol=1e-7)
        np.testing.assert_allclose(a, (v_plus - v_minus) / (2 * H), atol=1e-6)


@pytest.mark.parametrize("bad", [
    dict(start=[0.0, np.nan], goal=[1.0, 1.0], duration_s=1.0, t=0.5),
    dict(start=[0.0, 0.0], goal=[1.0, 1.0, 1.0], duration_s=1.0, t=0.5),
    dict(start=0.0, goal=1.0, duration_s=-1.0, t=0.5),
    dict(start=0.0, goal=1.0, duration_s=np.inf, t=0.5),
    dict(start=0.0, goal=1.0, duration_s=1.0, t=np.nan),
])
def test_minimum_jerk_rejects_bad_input(bad):
    with pytest.raises(ValueError):
        minimum_jerk(**bad)


def test_quintic_meets_general_boundary_conditions():
    p0, v0, a0 = np.array([0.1, -0.2]), np.array([0.5, 1.0]), np.array([-2.0, 3.0])
    p1, v1, a1 = np.array([1.0, 0.3]), np.array([0.0, -0.3]), np.array([1.0, 0.0])
    coeffs = quintic_coefficients(p0, v0, a0, p1, v1, a1, 0.4)
    for t, expect in [(0.0, (p0, v0, a0)), (0.4, (p1, v1, a1))]:
        for got, want in zip(evaluate_quintic(coeffs, 0.4, t), expect):
            np.testing.assert_allclose(got, want, atol=1e-12)


# ----------------------------------------------------------------------------------------------
# SO(3)
# ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("angle", [0.0, 1e-12, 1e-7, 1e-3, 0.0999, 0.1001, 1.0, 2.5,
                                   np.pi - 1e-2, np.pi - 1e-4, np.pi - 1e-9, np.pi])
def test_so3_exp_log_roundtrip_near_zero_and_pi(angle):
    rng = np.random.default_rng(int(angle * 1e6) % 1000)
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    w = angle * axis
    rot = so3_exp(w)
    np.testing.assert_allclose(rot, pin.exp3(w), atol=1e-14)
    w_back = so3_log(rot)
    assert np.linalg.norm(w_back) <= np.pi + 1e-12
    # the rotation is what matters (at exactly pi, -w is the same rotation)
    np.testing.assert_allclose(so3_exp(w_back), rot, atol=1e-13)
    if angle < np.pi - 1e-6:
        np.testing.assert_allclose(w_back, w, atol=1e-10)


def test_so3_log_matches_pinocchio_on_random_rotations():
    rng = np.random.default_rng(1)
    for _ in range(200):
        rot = random_rotation(rng)
        np.testing.assert_allclose(so3_log(rot), pin.log3(rot), atol=1e-9)


def test_hat_vee():
    w, v = np.array([0.3, -1.2, 2.0]), np.array([1.0, 0.5, -0.7])
    np.testing.assert_allclose(hat(w) @ v, np.cross(w, v))
    np.testing.assert_allclose(vee(hat(w)), w)


def test_minimum_jerk_rotation_endpoints_and_world_rates():
    rng = np.random.default_rng(2)
    r0, r1 = random_rotation(rng), random_rotation(rng)
    duration = 0.8
    rot_at = lambda t: minimum_jerk_rotation(r0, r1, duration, t)[0]  # noqa: E731
    rot, omega, omegadot = minimum_jerk_rotation(r0, r1, duration, 0.0)
    np.testing.assert_allclose(rot, r0, atol=1e-12)
    np.testing.assert_allclose(omega, 0.0, atol=1e-12)
    rot, omega, omegadot = minimum_jerk_rotation(r0, r1, duration, duration)
    np.testing.assert_allclose(rot, r1, atol=1e-12)
    np.testing.assert_allclose(omega, 0.0, atol=1e-12)
    np.testing.assert_allclose(omegadot, 0.0, atol=1e-12)
    for t in np.linspace(0.05, 0.75, 8):
        _, omega, omegadot = minimum_jerk_rotation(r0, r1, duration, t)
        np.testing.assert_allclose(omega, fd_world_omega(rot_at, t), atol=1e-6)
        omega_p = minimum_jerk_rotation(r0, r1, duration, t + H)[1]
        omega_m = minimum_jerk_rotation(r0, r1, duration, t - H)[1]
        np.testing.assert_allclose(omegadot, (omega_p - omega_m) / (2 * H), atol=1e-5)


def test_minimum_jerk_rotation_rejects_non_rotations():
    with pytest.raises(ValueError):
        minimum_jerk_rotation(np.eye(3) * 2.0, np.eye(3), 1.0, 0.5)
    with pytest.raises(ValueError):
        minimum_jerk_rotation(np.diag([1.0, 1.0, -1.0]), np.eye(3), 1.0, 0.5)
    with pytest.raises(ValueError):
        rotation_error(np.eye(3), np.full((3, 3), np.nan))


def test_rotation_error_sign_pd_converges():
    """A world-frame PD on rotation_error (integrated on SO(3)) drives R to R_ref."""
    rng = np.random.default_rng(3)
    rot_ref = random_rotation(rng)
    rot = rot_ref @ so3_exp(np.array([1.0, -1.5, 0.8]))  # ~2 rad away
    omega = np.zeros(3)
    kp, kd, dt = 40.0, 12.0, 1e-3
    start_error = np.linalg.norm(rotation_error(rot_ref, rot))
    for _ in range(3000):
        omegadot = kp * rotation_error(rot_ref, rot) - kd * omega
        omega = omega + omegadot * dt
        rot = so3_exp(omega * dt) @ rot  # world-frame angular velocity: left multiplication
    assert start_error > 1.5
    assert np.linalg.norm(rotation_error(rot_ref, rot)) < 1e-4
    # and it is the world-frame error: R_ref = exp(e) R
    e = rotation_error(rot_ref, rot)
    np.testing.assert_allclose(so3_exp(e) @ rot, rot_ref, atol=1e-12)


# ----------------------------------------------------------------------------------------------
# swing
# ----------------------------------------------------------------------------------------------


def _swing(rng=None, start_z=0.0, goal_z=0.0) -> SwingTrajectory:
    rng = np.random.default_rng(4) if rng is None else rng
    yaw0, yaw1 = pin.rpy.rpyToMatrix(0, 0, 0.1), pin.rpy.rpyToMatrix(0.0, 0.05, 0.5)
    return plan_swing([0.0, 0.12, start_z], yaw0, [0.45, 0.16, goal_z], yaw1, 0.6)


def test_swing_boundaries_apex_and_touchdown_velocity():
    traj = _swing()
    s0 = traj.evaluate(0.0)
    np.testing.assert_allclose(s0.pos, [0.0, 0.12, 0.0], atol=1e-12)
    np.testing.assert_allclose(s0.vel, 0.0, atol=1e-12)
    np.testing.assert_allclose(s0.acc, 0.0, atol=1e-12)
    np.testing.assert_allclose(s0.rot, traj.start_rot, atol=1e-12)
    np.testing.assert_allclose(s0.omega, 0.0, atol=1e-12)
    apex = traj.evaluate(0.3)
    assert apex.pos[2] == pytest.approx(0.10, abs=1e-12)
    assert apex.vel[2] == pytest.approx(0.0, abs=1e-12)
    s1 = traj.evaluate(0.6)
    np.testing.assert_allclose(s1.pos, [0.45, 0.16, 0.0], atol=1e-12)
    np.testing.assert_allclose(s1.vel, [0.0, 0.0, -0.3], atol=1e-12)
    np.testing.assert_allclose(s1.rot, traj.goal_rot, atol=1e-12)
    np.testing.assert_allclose(s1.omega, 0.0, atol=1e-12)
    # the apex is the highest point and the foot never goes below the ground before touchdown
    zs = np.array([traj.evaluate(t).pos[2] for t in np.linspace(0.0, 0.6, 601)])
    assert zs.max() == pytest.approx(0.10, abs=1e-9)
    assert zs.min() >= -1e-12


def test_swing_apex_above_the_higher_end_and_late_touchdown():
    traj = _swing(start_z=0.0, goal_z=0.15)  # stepping up
    assert traj.apex_z_m == pytest.approx(0.25)
    assert traj.evaluate(0.3).pos[2] == pytest.approx(0.25)
    # after the planned duration: xy and orientation hold, z keeps descending at v_td
    late = traj.evaluate(0.7)
    np.testing.assert_allclose(late.pos, [0.45, 0.16, 0.15 - 0.3 * 0.1], atol=1e-12)
    np.testing.assert_allclose(late.vel, [0.0, 0.0, -0.3], atol=1e-12)
    np.testing.assert_allclose(late.acc, 0.0, atol=1e-12)
    np.testing.assert_allclose(late.rot, traj.goal_rot, atol=1e-12)


def test_swing_is_smooth_and_rates_match_finite_differences():
    traj = _swing()
    times = np.linspace(0.01, 0.59, 59).tolist() + [0.3, 0.3 - 1e-4, 0.3 + 1e-4]  # incl. apex knot
    for t in times:
        s = traj.evaluate(t)
        sp, sm = traj.evaluate(t + H), traj.evaluate(t - H)
        np.testing.assert_allclose(s.vel, (sp.pos - sm.pos) / (2 * H), atol=1e-6)
        np.testing.assert_allclose(s.acc, (sp.vel - sm.vel) / (2 * H), atol=1e-4)
        np.testing.assert_allclose(s.omega, fd_world_omega(lambda x: traj.evaluate(x).rot, t), atol=1e-6)
        np.testing.assert_allclose(s.omegadot, (sp.omega - sm.omega) / (2 * H), atol=1e-4)
    # velocity continuous through the whole swing and across the end (touchdown velocity held)
    dense = np.linspace(0.0, 0.7, 1401)
    vel = np.array([traj.evaluate(t).vel for t in dense])
    assert np.max(np.abs(np.diff(vel, axis=0))) < 0.01


def test_replan_at_liftoff_reproduces_plan():
    traj = _swing()
    s = traj.evaluate(0.0)
    again = replan_swing(s.pos, s.vel, s.rot, traj.goal_pos, traj.goal_rot, 0.6)
    for t in np.linspace(0.0, 0.7, 15):
        for a, b in zip(traj.evaluate(t), again.evaluate(t)):
            np.testing.assert_allclose(a, b, atol=1e-12)


@pytest.mark.parametrize("t_now", [0.1, 0.3, 0.45])
def test_replan_mid_swing_is_continuous_and_lands_on_new_goal(t_now):
    traj = _swing()
    new_goal = traj.goal_pos + np.array([-0.08, 0.10, 0.0])  # after a push: step wider, shorter
    new_rot = pin.rpy.rpyToMatrix(0.0, 0.0, 0.3)
    remaining = 0.6 - t_now - 0.08  # and land 80 ms earlier
    s = traj.evaluate(t_now)
    new = replan_swing(s.pos, s.vel, s.rot, new_goal, new_rot, remaining, current_acc=s.acc, current_omega=s.omega,
                       current_omegadot=s.omegadot, touchdown_velocity_mps=traj.touchdown_velocity_mps,
                       apex_z_m=traj.apex_z_m)
    old_state, new_state = traj.evaluate(t_now), new.evaluate(0.0)
    for a, b in zip(old_state, new_state):  # C2 in position, C1 in orientation rates
        np.testing.assert_allclose(a, b, atol=1e-10)
    end = new.evaluate(remaining)
    np.testing.assert_allclose(end.pos, new_goal, atol=1e-12)
    np.testing.assert_allclose(end.vel, [0.0, 0.0, -0.3], atol=1e-12)
    np.testing.assert_allclose(end.rot, new_rot, atol=1e-12)
    np.testing.assert_allclose(end.omega, 0.0, atol=1e-12)
    # rates of the replanned swing (nonzero initial angular velocity) still match differences
    for t in np.linspace(0.01, remaining - 0.01, 9):
        s, sp, sm = new.evaluate(t), new.evaluate(t + H), new.evaluate(t - H)
        np.testing.assert_allclose(s.vel, (sp.pos - sm.pos) / (2 * H), atol=1e-6)
        np.testing.assert_allclose(s.omega, fd_world_omega(lambda x: new.evaluate(x).rot, t), atol=1e-6)
        np.testing.assert_allclose(s.omegadot, (sp.omega - sm.omega) / (2 * H), atol=1e-4)
    # the foot clears the ground until touchdown and, once descending, does not rise again
    zs = np.array([new.evaluate(t).pos[2] for t in np.linspace(0.0, remaining, 200)])
    assert zs.min() >= -1e-9
    if old_state.vel[2] < 0.0:
        assert np.all(np.diff(zs) <= 1e-9)


def test_replan_with_arbitrary_moving_state():
    rng = np.random.default_rng(5)
    rot = random_rotation(rng)
    omega, omegadot = np.array([1.0, -0.5, 2.0]), np.array([-3.0, 4.0, 1.0])
    traj = replan_swing([0.1, 0.2, 0.03], [0.8, -0.2, 0.5], rot, [0.4, 0.2, 0.0], np.eye(3), 0.35,
                        current_acc=[1.0, 2.0, -3.0], current_omega=omega, current_omegadot=omegadot)
    s = traj.evaluate(0.0)
    np.testing.assert_allclose(s.vel, [0.8, -0.2, 0.5], atol=1e-12)
    np.testing.assert_allclose(s.acc, [1.0, 2.0, -3.0], atol=1e-12)
    np.testing.assert_allclose(s.omega, omega, atol=1e-12)
    np.testing.assert_allclose(s.omegadot, omegadot, atol=1e-12)
    assert traj.evaluate(traj.z_knots_s[1]).pos[2] == pytest.approx(0.10)  # still rises to apex


@pytest.mark.parametrize("kwargs", [
    dict(duration_s=0.0),
    dict(duration_s=-0.1),
    dict(touchdown_velocity_mps=0.2),
    dict(swing_height_m=-0.01),
    dict(goal_pos=[0.0, np.nan, 0.0]),
    dict(goal_pos=[0.0, 0.0]),
])
def test_plan_swing_rejects_bad_input(kwargs):
    args = dict(start_pos=[0.0, 0.0, 0.0], start_rot=np.eye(3), goal_pos=[0.3, 0.0, 0.0],
                goal_rot=np.eye(3), duration_s=0.6)
    args.update(kwargs)
    with pytest.raises(ValueError):
        plan_swing(**args)


def test_replan_rejects_bad_input():
    with pytest.raises(ValueError):
        replan_swing([0, 0, 0.1], [0, 0, 0], np.eye(3), [0.3, 0, 0], np.eye(3), 0.0)
    with pytest.raises(ValueError):
        replan_swing([0, 0, 0.1], [0, 0, 0], np.eye(3), [0.3, 0, 0.2], np.eye(3), 0.2, apex_z_m=0.1)


def test_minimum_jerk_profile_is_monotone():
    s = np.array([minimum_jerk_profile(1.0, t)[0] for t in np.linspace(0, 1, 101)])
    assert s[0] == 0.0 and s[-1] == 1.0 and np.all(np.diff(s) >= 0)
