"""ICP planner, feedback (error dynamics in a point-mass simulation), polygons, momentum rate."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from atlas_env.controller.icp import (
    IcpFeedback,
    IcpFeedbackGains,
    convex_hull_2d,
    icp_from_com,
    linear_momentum_rate_from_cmp,
    omega0_from_height,
    plan_icp,
    plan_icp_with_double_support,
    polygon_inradius,
    project_into_polygon,
    shrink_polygon,
)

OMEGA0 = 3.0
BIG_POLYGON = np.array([[-10.0, -10.0], [10.0, -10.0], [10.0, 10.0], [-10.0, 10.0]])
FOOT = np.array([[-0.1, -0.05], [0.15, -0.05], [0.15, 0.05], [-0.1, 0.05]])  # a sole, CCW


def inside(point, hull, tol=1e-9) -> bool:
    edges = np.roll(hull, -1, axis=0) - hull
    rel = point - hull
    return bool(np.all(edges[:, 0] * rel[:, 1] - edges[:, 1] * rel[:, 0] >= -tol))


# ----------------------------------------------------------------------------------------------
# point-mass (LIPM) plant
# ----------------------------------------------------------------------------------------------


class Lipm:
    """Linear inverted pendulum with the CMP as input, integrated EXACTLY under a zero-order hold:
    ``c_ddot = omega0^2 (c - r_cmp)`` splits into the ICP ``xi = c + c_dot / omega0``
    (``xi_dot = omega0 (xi - r)``) and the stable ``zeta = c - c_dot / omega0``."""

    def __init__(self, com, com_vel, omega0=OMEGA0):
        self.omega0 = omega0
        com, com_vel = np.asarray(com, float), np.asarray(com_vel, float)
        self.xi = com + com_vel / omega0
        self.zeta = com - com_vel / omega0

    @property
    def com(self):
        return 0.5 * (self.xi + self.zeta)

    def step(self, cmp, dt):
        grow = np.exp(self.omega0 * dt)
        self.xi = cmp + grow * (self.xi - cmp)
        self.zeta = cmp + (self.zeta - cmp) / grow


def simulate(plant, plan, gains, duration, dt, hull=BIG_POLYGON, cmp_offset=(0.0, 0.0), law=None):
    """Run the feedback on the plant; the realized CMP is the commanded one plus an unmodelled
    constant offset (model error). Returns times, ICP errors, results."""
    feedback = IcpFeedback()
    offset = np.asarray(cmp_offset, float)
    times, errors, results = [], [], []
    for k in range(int(round(duration / dt))):
        t = k * dt
        icp_des, rate_des = plan(t)
        if law is None:
            res = feedback.compute(plant.xi, icp_des, rate_des, plant.omega0, hull, dt, gains)
            cmp = res.cmp_des_xy
            results.append(res)
        else:
            cmp = law(plant.xi, icp_des, rate_des)
        times.append(t)
        errors.append(plant.xi - icp_des)
        plant.step(cmp + offset, dt)
    return np.array(times), np.array(errors), results


def standing(point=(0.0, 0.0)):
    point = np.asarray(point, float)
    return lambda t: (point, np.zeros(2))


# ----------------------------------------------------------------------------------------------
# basics
# ----------------------------------------------------------------------------------------------


def test_omega0_and_icp_from_com():
    assert omega0_from_height(9.81 / 9.0) == pytest.approx(3.0)
    assert omega0_from_height(1.144) == pytest.approx(2.928, abs=1e-3)  # DESIGN's nominal posture
    np.testing.assert_allclose(icp_from_com([0.1, 0.2], [0.3, -0.6], 3.0), [0.2, 0.0], atol=1e-15)
    with pytest.raises(ValueError):
        omega0_from_height(0.0)
    with pytest.raises(ValueError):
        omega0_from_height(np.nan)
    with pytest.raises(ValueError):
        icp_from_com([0.0, 0.0], [0.0, 0.0, 0.0], 3.0)
    with pytest.raises(ValueError):
        icp_from_com([0.0, 0.0], [0.0, 0.0], 0.0)


def test_linear_momentum_rate_from_cmp():
    ldot = linear_momentum_rate_from_cmp(175.0, 3.0, [0.1, -0.05], [0.0, 0.05], 0.2)
    np.testing.assert_allclose(ldot, 175.0 * np.array([0.9, -0.9, 0.2]))
    with pytest.raises(ValueError):
        linear_momentum_rate_from_cmp(-1.0, 3.0, [0, 0], [0, 0], 0.0)
    with pytest.raises(ValueError):
        linear_momentum_rate_from_cmp(175.0, 3.0, [0, np.inf], [0, 0], 0.0)


# ----------------------------------------------------------------------------------------------
# planner
# ----------------------------------------------------------------------------------------------


def walking_plan():
    cmps = np.array([[0.0, -0.12], [0.3, 0.12], [0.6, -0.12], [0.9, 0.12]])
    return plan_icp(cmps, np.array([0.85, 0.85, 0.7, 0.85]), OMEGA0, np.array([1.05, 0.0]))


def test_plan_recursion_boundaries_and_end():
    plan = walking_plan()
    np.testing.assert_allclose(plan.icp_end[-1], [1.05, 0.0])
    np.testing.assert_allclose(plan.icp_end[:-1], plan.icp_initial[1:])
    for i in range(plan.num_segments):
        decay = np.exp(-OMEGA0 * plan.step_durations_s[i])
        expect = plan.cmp_points_xy[i] + decay * (plan.icp_end[i] - plan.cmp_points_xy[i])
        np.testing.assert_allclose(plan.icp_initial[i], expect)
    # the trajectory is continuous at every segment boundary and reaches final_icp at the end
    for boundary in np.cumsum(plan.step_durations_s):
        before, _ = plan.desired(boundary - 1e-9)
        after, _ = plan.desired(boundary + 1e-9)
        np.testing.assert_allclose(before, after, atol=1e-7)
    np.testing.assert_allclose(plan.desired(plan.total_duration_s - 1e-12)[0], [1.05, 0.0], atol=1e-9)
    icp, rate = plan.desired(plan.total_duration_s + 1.0)
    np.testing.assert_allclose(icp, [1.05, 0.0])
    np.testing.assert_allclose(rate, 0.0)
    np.testing.assert_allclose(plan.desired(0.0)[0], plan.icp_initial[0])
    np.testing.assert_allclose(plan.desired(-1.0)[0], plan.icp_initial[0])


def test_plan_satisfies_icp_dynamics():
    plan = walking_plan()
    h = 1e-6
    for t in np.linspace(0.01, plan.total_duration_s - 0.01, 40):
        if np.min(np.abs(t - np.cumsum(plan.step_durations_s))) < 1e-3:
            continue
        icp, rate = plan.desired(t)
        fd = (plan.desired(t + h)[0] - plan.desired(t - h)[0]) / (2 * h)
        np.testing.assert_allclose(rate, fd, atol=1e-6)
        index, _ = plan.segment_at(t)
        np.testing.assert_allclose(rate, OMEGA0 * (icp - plan.cmp_points_xy[index]), atol=1e-12)
        np.testing.assert_allclose(plan.cmp_at(t), icp - rate / OMEGA0, atol=1e-12)


def test_segment_at():
    plan = walking_plan()
    assert plan.segment_at(0.0) == (0, 0.0)
    index, tau = plan.segment_at(0.9)
    assert index == 1 and tau == pytest.approx(0.05)
    index, tau = plan.segment_at(10.0)
    assert index == 3 and tau > plan.step_durations_s[3] and plan.finished(10.0)
    zero = plan_icp(np.array([[0.0, 0.0], [1.0, 0.0]]), np.array([0.0, 1.0]), OMEGA0, np.zeros(2))
    assert zero.segment_at(0.0)[0] == 1  # an empty segment is skipped


@pytest.mark.parametrize("kwargs", [
    dict(step_durations_s=np.array([0.8, -0.1])),
    dict(step_durations_s=np.array([0.8])),
    dict(cmp_points_xy=np.array([[0.0, np.nan], [0.0, 0.0]])),
    dict(omega0=0.0),
    dict(final_icp_xy=np.zeros(3)),
])
def test_plan_rejects_bad_input(kwargs):
    args = dict(cmp_points_xy=np.zeros((2, 2)), step_durations_s=np.array([0.8, 0.8]),
                omega0=OMEGA0, final_icp_xy=np.zeros(2))
    args.update(kwargs)
    with pytest.raises(ValueError):
        plan_icp(**args)


def test_plan_with_double_support_is_c1_and_starts_and_ends_at_rest():
    cmps = np.array([[0.0, -0.12], [0.3, 0.12], [0.6, -0.12]])
    plan = plan_icp_with_double_support(
        cmps, np.full(3, 0.6), np.full(4, 0.25), OMEGA0,
        initial_icp_xy=np.array([0.0, 0.0]), final_icp_xy=np.array([0.6, 0.0]))
    icp0, rate0 = plan.desired(0.0)
    np.testing.assert_allclose(icp0, [0.0, 0.0])
    np.testing.assert_allclose(rate0, 0.0)
    end = plan.total_duration_s
    assert end == pytest.approx(3 * 0.6 + 4 * 0.25)
    np.testing.assert_allclose(plan.desired(end - 1e-9)[0], [0.6, 0.0], atol=1e-7)
    np.testing.assert_allclose(plan.desired(end - 1e-9)[1], 0.0, atol=1e-6)
    # C1 at every phase boundary
    for boundary in plan.phase_start_times_s[1:]:
        (p_a, v_a), (p_b, v_b) = plan.desired(boundary - 1e-9), plan.desired(boundary + 1e-9)
        np.testing.assert_allclose(p_a, p_b, atol=1e-7)
        np.testing.assert_allclose(v_a, v_b, atol=1e-6)
    # single support follows the ICP dynamics about the stance CMP; rates match differences
    h = 1e-6
    for t in np.linspace(0.01, end - 0.01, 60):
        kind, index, tau = plan.phase_at(t)
        icp, rate = plan.desired(t)
        fd = (plan.desired(t + h)[0] - plan.desired(t - h)[0]) / (2 * h)
        if min(np.abs(t - plan.phase_start_times_s)) > 1e-3:
            np.testing.assert_allclose(rate, fd, atol=1e-5)
        if kind == "single_support":
            np.testing.assert_allclose(rate, OMEGA0 * (icp - cmps[index]), atol=1e-9)
            np.testing.assert_allclose(plan.cmp_at(t), cmps[index], atol=1e-9)
    assert plan.phase_at(0.1)[:2] == ("transfer", 0)
    assert plan.phase_at(0.3)[:2] == ("single_support", 0)
    assert plan.phase_at(end + 0.1)[0] == "done"


# ----------------------------------------------------------------------------------------------
# feedback error dynamics
# ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("dt, tol", [(1e-3, 0.02), (4e-3, 0.05)])
def test_icp_error_decays_at_designed_rate(dt, tol):
    """e(t) = e(0) exp(-Kp t) with Ki = 0 (standing target, isotropic gain)."""
    kp = 6.0
    gains = IcpFeedbackGains(kp_parallel=kp, kp_perpendicular=kp, ki=0.0)
    plant = Lipm(com=[0.02, -0.01], com_vel=[0.15, 0.05])  # arbitrary initial error
    times, errors, _ = simulate(plant, standing(), gains, 0.6, dt)
    norms = np.linalg.norm(errors, axis=1)
    rate = -np.polyfit(times, np.log(norms), 1)[0]
    assert rate == pytest.approx(kp, rel=tol)
    # e(t) = e(0) exp(-Kp t), up to the rate tolerance (the zero-order hold of the CMP)
    log_ratio = np.log(norms / norms[0]) + kp * times
    assert np.all(np.abs(log_ratio) <= tol * kp * times + 1e-12)
    # the error keeps its direction (isotropic gain)
    np.testing.assert_allclose(errors[-1] / norms[-1], errors[0] / norms[0], atol=1e-9)


def test_parallel_and_perpendicular_gains_act_along_the_motion():
    """With the ICP moving along x, the x error decays at kp_parallel and the y error at
    kp_perpendicular."""
    gains = IcpFeedbackGains(kp_parallel=7.5, kp_perpendicular=5.0, ki=0.0)
    plan = plan_icp(np.array([[0.0, 0.0]]), np.array([0.6]), OMEGA0, np.array([0.3, 0.0]))
    xi0 = plan.icp_initial[0] + np.array([0.01, 0.01])
    plant = Lipm(com=xi0, com_vel=[0.0, 0.0])
    times, errors, _ = simulate(plant, plan.desired, gains, 0.5, 1e-3)
    for axis, kp in ((0, 7.5), (1, 5.0)):
        rate = -np.polyfit(times, np.log(np.abs(errors[:, axis])), 1)[0]
        assert rate == pytest.approx(kp, rel=0.02)


def test_gain_is_continuous_when_standing_still():
    gains = IcpFeedbackGains()
    np.testing.assert_allclose(gains.gain_matrix(np.zeros(2)), 6.25 * np.eye(2))
    tiny = gains.gain_matrix(np.array([1e-9, 0.0]))
    np.testing.assert_allclose(tiny, 6.25 * np.eye(2), atol=1e-6)
    np.testing.assert_allclose(gains.gain_matrix(np.array([0.0, 1.0])), np.diag([5.0, 7.5]))
    assert IcpFeedbackGains.from_dimensionless(2.5, 1.5, 3.0).kp_parallel == pytest.approx(7.5)


def test_integral_removes_steady_state_offset_from_model_error():
    """An unmodelled constant CMP offset leaves e_ss = -omega0 * offset / Kp with Ki = 0; the
    integral term removes it."""
    offset = np.array([0.01, -0.006])
    kp = 6.0
    plain = IcpFeedbackGains(kp_parallel=kp, kp_perpendicular=kp, ki=0.0)
    _, errors, _ = simulate(Lipm([0.0, 0.0], [0.0, 0.0]), standing(), plain, 3.0, 4e-3,
                            cmp_offset=offset)
    np.testing.assert_allclose(errors[-1], -OMEGA0 * offset / kp, rtol=0.02)
    assert np.linalg.norm(errors[-1]) > 4e-3

    integral = IcpFeedbackGains(kp_parallel=kp, kp_perpendicular=kp, ki=8.0, integral_cap_m=0.05)
    _, errors, results = simulate(Lipm([0.0, 0.0], [0.0, 0.0]), standing(), integral, 8.0, 4e-3,
                                  cmp_offset=offset)
    assert np.linalg.norm(errors[-1]) < 1e-5
    np.testing.assert_allclose(results[-1].integral_xy, -offset, atol=1e-5)  # cancels the offset


def test_default_gains_converge_with_model_error():
    offset = np.array([0.01, 0.01])
    _, errors, _ = simulate(Lipm([0.0, 0.0], [0.2, 0.0]), standing(), IcpFeedbackGains(), 15.0,
                            4e-3, cmp_offset=offset)
    assert np.linalg.norm(errors[-1]) < 0.05 * OMEGA0 * np.linalg.norm(offset) / 6.25


def test_seed_slide_sign_diverges():
    """The seed's slide, r = xi + (Kp/omega0)(xi_d - xi) - xi_dot_d/omega0, gives e_dot = +Kp e:
    a 1 mm error grows by exp(Kp t). This is why the stable form is used."""
    kp = 2.5 * OMEGA0

    def seed_law(xi, xi_d, rate_d):
        return xi + kp / OMEGA0 * (xi_d - xi) - rate_d / OMEGA0

    plant = Lipm(com=[0.001, 0.0], com_vel=[0.0, 0.0])
    times, errors, _ = simulate(plant, standing(), None, 0.5, 1e-3, law=seed_law)
    growth = np.linalg.norm(errors[-1]) / np.linalg.norm(errors[0])
    assert growth == pytest.approx(np.exp(kp * times[-1]), rel=0.05)
    stable = Lipm(com=[0.001, 0.0], com_vel=[0.0, 0.0])
    _, errors_ok, _ = simulate(stable, standing(), IcpFeedbackGains(ki=0.0), 0.5, 1e-3)
    assert np.linalg.norm(errors_ok[-1]) < 0.05 * np.linalg.norm(errors_ok[0])


def test_momentum_rate_closes_the_loop_on_a_point_mass():
    """Integrating m c_ddot = l_dot from linear_momentum_rate_from_cmp gives the same ICP
    convergence as the exact LIPM."""
    mass, dt, kp = 175.0, 1e-3, 6.0
    gains = IcpFeedbackGains(kp_parallel=kp, kp_perpendicular=kp, ki=0.0)
    feedback = IcpFeedback()
    com, vel = np.array([0.0, 0.0]), np.array([0.2, -0.1])
    e0 = np.linalg.norm(icp_from_com(com, vel, OMEGA0))
    for _ in range(500):
        res = feedback.compute(icp_from_com(com, vel, OMEGA0), np.zeros(2), np.zeros(2), OMEGA0,
                               BIG_POLYGON, dt, gains)
        for _ in range(10):  # sub-steps: the plant is continuous, the controller holds its CMP
            acc = linear_momentum_rate_from_cmp(mass, OMEGA0, com, res.cmp_des_xy, 0.0)[:2] / mass
            vel = vel + acc * dt / 10
            com = com + vel * dt / 10
    assert np.linalg.norm(icp_from_com(com, vel, OMEGA0)) / e0 == pytest.approx(np.exp(-kp * 0.5), rel=0.05)


# ----------------------------------------------------------------------------------------------
# projection and anti-windup
# ----------------------------------------------------------------------------------------------


def test_cmp_stays_in_support_polygon_and_integral_does_not_wind_up():
    """A big push while standing on one foot: the CMP saturates at the sole; while it does, the
    integral only leaks."""
    gains = IcpFeedbackGains(ki=20.0, integral_cap_m=0.03)
    plant = Lipm(com=[0.02, 0.0], com_vel=[0.25, 0.1])  # ICP well outside the foot
    _, _, results = simulate(plant, standing((0.02, 0.0)), gains, 0.6, 4e-3, hull=FOOT)
    projected = [r.projected for r in results]
    assert any(projected)
    for r in results:
        assert inside(r.cmp_des_xy, FOOT)
        assert np.linalg.norm(r.integral_xy) <= 0.03 + 1e-12
    for before, after in zip(results[:-1], results[1:]):
        if before.projected:
            assert np.linalg.norm(after.integral_xy) <= np.linalg.norm(before.integral_xy) + 1e-15


def test_integral_is_capped():
    gains = IcpFeedbackGains(ki=50.0, integral_cap_m=0.02)
    feedback = IcpFeedback()
    for _ in range(500):
        res = feedback.compute(np.array([0.05, 0.05]), np.zeros(2), np.zeros(2), OMEGA0,
                               BIG_POLYGON, 4e-3, gains)
    assert np.linalg.norm(res.integral_xy) == pytest.approx(0.02)
    np.testing.assert_allclose(res.integral_xy / 0.02, [2**-0.5, 2**-0.5])
    feedback.reset()
    assert np.all(feedback.integral_xy == 0.0)


def test_feedback_reports_projection_and_margin():
    feedback = IcpFeedback()
    res = feedback.compute(np.array([0.3, 0.0]), np.array([0.0, 0.0]), np.zeros(2), OMEGA0, FOOT,
                           4e-3, IcpFeedbackGains(), support_margin_m=0.02)
    assert res.projected
    np.testing.assert_allclose(res.cmp_des_xy, [0.13, 0.0])
    np.testing.assert_allclose(res.icp_error_xy, [0.3, 0.0])
    assert res.cmp_unprojected_xy[0] > 0.3
    with pytest.raises(ValueError):
        feedback.compute(np.array([np.nan, 0.0]), np.zeros(2), np.zeros(2), OMEGA0, FOOT, 4e-3,
                         IcpFeedbackGains())
    with pytest.raises(ValueError):
        feedback.compute(np.zeros(2), np.zeros(2), np.zeros(2), OMEGA0, FOOT, 0.0, IcpFeedbackGains())


@pytest.mark.parametrize("kwargs", [dict(kp_parallel=-1.0), dict(ki=np.nan), dict(integral_cap_m=-0.1),
                                    dict(kp_perpendicular=0.0)])
def test_gains_reject_bad_values(kwargs):
    with pytest.raises(ValueError):
        IcpFeedbackGains(**kwargs)


# ----------------------------------------------------------------------------------------------
# polygons
# ----------------------------------------------------------------------------------------------


def test_convex_hull_random_points_match_scipy():
    rng = np.random.default_rng(0)
    for _ in range(20):
        pts = rng.normal(size=(30, 2))
        hull = convex_hull_2d(pts)
        expected = pts[ConvexHull(pts).vertices]  # scipy gives CCW in 2-D
        assert len(hull) == len(expected)
        start = int(np.argmin(np.linalg.norm(expected - hull[0], axis=1)))
        np.testing.assert_allclose(np.roll(expected, -start, axis=0), hull)


def test_convex_hull_edge_cases():
    np.testing.assert_allclose(convex_hull_2d(np.array([[1.0, 2.0]])), [[1.0, 2.0]])
    np.testing.assert_allclose(convex_hull_2d(np.array([[1.0, 2.0]] * 5)), [[1.0, 2.0]])
    collinear = np.array([[0.0, 0.0], [2.0, 2.0], [1.0, 1.0], [0.5, 0.5], [2.0, 2.0]])
    np.testing.assert_allclose(convex_hull_2d(collinear), [[0.0, 0.0], [2.0, 2.0]])
    # two feet: 8 corners with duplicates and points on edges
    left = FOOT + [0.0, 0.12]
    right = FOOT + [0.0, -0.12]
    edge_points = np.array([[0.0, 0.17], [0.15, 0.0], [-0.1, 0.0]])
    hull = convex_hull_2d(np.vstack([left, right, left, edge_points]))
    np.testing.assert_allclose(hull, [[-0.1, -0.17], [0.15, -0.17], [0.15, 0.17], [-0.1, 0.17]])
    with pytest.raises(ValueError):
        convex_hull_2d(np.zeros((0, 2)))
    with pytest.raises(ValueError):
        convex_hull_2d(np.array([[0.0, np.nan]]))


def test_project_into_polygon_cases():
    square = convex_hull_2d(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]))
    p, was = project_into_polygon([0.5, 0.5], square)
    assert not was and np.allclose(p, [0.5, 0.5])
    p, was = project_into_polygon([2.0, 0.5], square)
    assert was and np.allclose(p, [1.0, 0.5])
    p, was = project_into_polygon([2.0, 3.0], square)  # beyond a corner
    assert was and np.allclose(p, [1.0, 1.0])
    p, was = project_into_polygon([1.0, 0.5], square)  # on the boundary counts as inside
    assert not was
    # margin shrinks the polygon
    p, was = project_into_polygon([0.95, 0.5], square, margin_m=0.1)
    assert was and np.allclose(p, [0.9, 0.5])
    p, was = project_into_polygon([2.0, 2.0], square, margin_m=0.1)
    assert was and np.allclose(p, [0.9, 0.9])
    # a margin beyond the inradius is clipped: the shrunk polygon collapses to the centre
    p, was = project_into_polygon([2.0, 0.3], square, margin_m=5.0)
    assert was and np.allclose(p, [0.5, 0.5], atol=1e-6)
    # a non-square rectangle collapses to (about) its middle line
    rect = FOOT
    radius, centre = polygon_inradius(rect)
    assert radius == pytest.approx(0.05)
    assert centre[1] == pytest.approx(0.0, abs=1e-12)
    shrunk = shrink_polygon(rect, 1.0)
    assert np.all(np.abs(shrunk[:, 1]) < 1e-6)
    # degenerate hulls: point and segment contacts
    p, was = project_into_polygon([1.0, 1.0], np.array([[0.0, 0.0]]))
    assert was and np.allclose(p, [0.0, 0.0])
    segment = np.array([[0.0, 0.0], [1.0, 0.0]])
    p, was = project_into_polygon([0.5, 2.0], segment)
    assert was and np.allclose(p, [0.5, 0.0])
    p, was = project_into_polygon([0.5, 0.0], segment)
    assert not was


def test_project_into_polygon_random_points_land_inside():
    rng = np.random.default_rng(1)
    hull = convex_hull_2d(rng.normal(size=(12, 2)))
    for margin in (0.0, 0.1):
        shrunk = shrink_polygon(hull, margin)
        for point in rng.normal(scale=2.0, size=(200, 2)):
            p, was = project_into_polygon(point, hull, margin)
            assert inside(p, shrunk, tol=1e-9)
            if was:  # the projection is the closest point of the shrunk polygon
                samples = shrunk + 0.0
                assert np.linalg.norm(point - p) <= np.min(np.linalg.norm(samples - point, axis=1)) + 1e-12
            else:
                np.testing.assert_allclose(p, point)


def test_project_rejects_bad_hulls():
    clockwise = FOOT[::-1]
    with pytest.raises(ValueError):
        project_into_polygon([0.0, 0.0], clockwise)
    with pytest.raises(ValueError):
        project_into_polygon([0.0, 0.0], np.array([[0, 0], [1, 0], [1, 0], [0, 1]], float))
    with pytest.raises(ValueError):
        project_into_polygon([0.0, 0.0], FOOT, margin_m=-0.1)
    with pytest.raises(ValueError):
        project_into_polygon([0.0, np.inf], FOOT)


def test_shrink_fast_path_matches_half_plane_clipping():
    from atlas_env.controller.icp import _polygon, _shrink_by_clipping, _shrink_by_offsetting

    rng = np.random.default_rng(2)
    for _ in range(30):
        hull, normals, offsets = _polygon(convex_hull_2d(rng.normal(size=(10, 2))))
        radius, _ = polygon_inradius(hull)
        for margin in (0.01, 0.3 * radius, 0.9 * radius, 1.5 * radius):
            fast = _shrink_by_offsetting(hull, normals, margin)
            slow = _shrink_by_clipping(hull, normals, offsets, margin)
            assert margin < radius or fast is None  # an edge must have collapsed
            if fast is not None:
                # same polygon (clipping may list a vertex twice or in another start order)
                for v in fast:
                    assert np.min(np.linalg.norm(slow - v, axis=1)) < 1e-9
                for v in slow:
                    assert np.min(np.linalg.norm(fast - v, axis=1)) < 1e-9
            np.testing.assert_allclose(shrink_polygon(hull, margin), fast if fast is not None else slow)
