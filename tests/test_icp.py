"""ICP planner (against the analytic ICP solution), feedback (error dynamics in a point-mass simulation),
support polygons, momentum rate."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from atlas_env.controller.icp import (
    IcpFeedback,
    IcpFeedbackGains,
    SwingPhase,
    TransferPhase,
    cubic_hermite,
    linear_momentum_rate,
    plan_icp,
)
from atlas_env.controller.support_polygon import SupportPolygon, convex_hull, polygon_inradius

OMEGA0 = 3.0
BIG_POLYGON = np.array([[-10.0, -10.0], [10.0, -10.0], [10.0, 10.0], [-10.0, 10.0]])
FOOT = np.array([[-0.1, -0.05], [0.15, -0.05], [0.15, 0.05], [-0.1, 0.05]])  # a sole, CCW


def convex_hull_2d(points):
    return np.array(convex_hull(np.asarray(points, float).tolist()))


def project_into_polygon(point, hull, margin_m=0.0):
    return SupportPolygon.from_hull(hull).project(np.asarray(point, float), margin_m)


def shrink_polygon(hull, margin_m):
    return SupportPolygon.from_hull(hull).shrunk(margin_m)


def compute(feedback, icp, icp_des, rate_des, omega0, hull, dt, gains, margin=0.0):
    return feedback.compute(SupportPolygon.from_hull(hull), np.asarray(icp, float), np.asarray(icp_des, float),
                            np.asarray(rate_des, float), omega0, dt, gains, margin)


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
            res = compute(feedback, plant.xi, icp_des, rate_des, plant.omega0, hull, dt, gains)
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


def test_linear_momentum_rate():
    ldot = linear_momentum_rate(175.0, 3.0, [0.1, -0.05], [0.0, 0.05], 0.2)
    np.testing.assert_allclose(ldot, 175.0 * np.array([0.9, -0.9, 0.2]))


# ----------------------------------------------------------------------------------------------
# planner: against the analytic solution xi(t) = cmp + exp(omega0 t) (xi(0) - cmp) per segment
# ----------------------------------------------------------------------------------------------

SWING_S, TRANSFER_S = 0.6, 0.25
STANCES = [(0.0, -0.12), (0.3, 0.12), (0.6, -0.12)]  # the CMP of the current and two previewed steps
FINAL = (0.6, 0.0)


def analytic(xi0, cmp, duration):
    """The ICP after ``duration`` at a constant CMP, from ``xi0``."""
    return np.asarray(cmp) + np.exp(OMEGA0 * duration) * (np.asarray(xi0) - np.asarray(cmp))


def forward(xi0, cmps, first_segment_s):
    """The analytic ICP at the end of the preview: segments of first_segment_s, then transfer + swing."""
    xi = analytic(xi0, cmps[0], first_segment_s)
    for cmp in cmps[1:]:
        xi = analytic(xi, cmp, TRANSFER_S + SWING_S)
    return xi


@pytest.mark.parametrize("remaining_s", [0.0, 0.17, 0.6])
def test_swing_plan_reaches_the_final_icp_along_the_analytic_solution(remaining_s):
    """The CMP switches at mid-transfer: the analytic ICP from the plan's state lands on the final ICP."""
    icp, rate = plan_icp(STANCES, FINAL, OMEGA0, SWING_S, TRANSFER_S, SwingPhase(remaining_s))
    np.testing.assert_allclose(forward(icp, STANCES, remaining_s + 0.5 * TRANSFER_S), FINAL, atol=1e-12)
    np.testing.assert_allclose(rate, OMEGA0 * (icp - np.asarray(STANCES[0])), atol=1e-12)  # xi_dot = w (xi - r)


def test_swing_plan_moves_along_the_analytic_solution_in_time():
    """Re-planned later in the same swing, the plan is where the analytic ICP has gone meanwhile."""
    start, _ = plan_icp(STANCES, FINAL, OMEGA0, SWING_S, TRANSFER_S, SwingPhase(0.5))
    for remaining_s in (0.4, 0.2, 0.0):
        later, _ = plan_icp(STANCES, FINAL, OMEGA0, SWING_S, TRANSFER_S, SwingPhase(remaining_s))
        np.testing.assert_allclose(later, analytic(start, STANCES[0], 0.5 - remaining_s), atol=1e-12)


def test_single_stance_plan_is_one_exponential():
    icp, _ = plan_icp(STANCES[:1], FINAL, OMEGA0, SWING_S, TRANSFER_S, SwingPhase(0.3))
    expected = np.asarray(STANCES[0]) + np.exp(-OMEGA0 * (0.3 + 0.5 * TRANSFER_S)) * (np.subtract(FINAL, STANCES[0]))
    np.testing.assert_allclose(icp, expected, atol=1e-15)


def test_transfer_plan_is_c1_from_its_start_into_the_swing():
    """The Hermite starts at the transfer's start state and ends at the next swing's plan (position and
    rate), and its rate is its derivative."""
    p0, v0 = np.array([0.05, 0.02]), np.array([0.1, -0.3])
    start = plan_icp(STANCES, FINAL, OMEGA0, SWING_S, TRANSFER_S, TransferPhase(0.0, p0, v0))
    np.testing.assert_allclose(start[0], p0)
    np.testing.assert_allclose(start[1], v0)
    end = plan_icp(STANCES, FINAL, OMEGA0, SWING_S, TRANSFER_S, TransferPhase(TRANSFER_S, p0, v0))
    swing = plan_icp(STANCES, FINAL, OMEGA0, SWING_S, TRANSFER_S, SwingPhase(SWING_S))
    np.testing.assert_allclose(end[0], swing[0], atol=1e-15)
    np.testing.assert_allclose(end[1], swing[1], atol=1e-15)
    h = 1e-6
    for t in (0.05, 0.125, 0.2):
        icp, rate = plan_icp(STANCES, FINAL, OMEGA0, SWING_S, TRANSFER_S, TransferPhase(t, p0, v0))
        ahead = plan_icp(STANCES, FINAL, OMEGA0, SWING_S, TRANSFER_S, TransferPhase(t + h, p0, v0))[0]
        behind = plan_icp(STANCES, FINAL, OMEGA0, SWING_S, TRANSFER_S, TransferPhase(t - h, p0, v0))[0]
        np.testing.assert_allclose(rate, (ahead - behind) / (2 * h), atol=1e-6)


def test_final_transfer_comes_to_rest_at_the_final_icp():
    p0, v0 = np.array([0.5, -0.05]), np.array([0.2, 0.1])
    icp, rate = plan_icp([], FINAL, OMEGA0, SWING_S, TRANSFER_S, TransferPhase(TRANSFER_S, p0, v0))
    np.testing.assert_allclose(icp, FINAL)
    np.testing.assert_allclose(rate, 0.0)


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
    # one stance at the origin, the ICP planned to reach (0.3, 0) at the end of the step

    def plan(t):
        return plan_icp([(0.0, 0.0)], (0.3, 0.0), OMEGA0, 0.6, 0.0, SwingPhase(0.6 - t))

    xi0 = plan(0.0)[0] + np.array([0.01, 0.01])
    plant = Lipm(com=xi0, com_vel=[0.0, 0.0])
    times, errors, _ = simulate(plant, plan, gains, 0.5, 1e-3)
    for axis, kp in ((0, 7.5), (1, 5.0)):
        rate = -np.polyfit(times, np.log(np.abs(errors[:, axis])), 1)[0]
        assert rate == pytest.approx(kp, rel=0.02)


def test_gain_is_continuous_when_standing_still():
    gains = IcpFeedbackGains()
    np.testing.assert_allclose(gains.gain_matrix(0.0, 0.0), 6.25 * np.eye(2))
    tiny = gains.gain_matrix(1e-9, 0.0)
    np.testing.assert_allclose(tiny, 6.25 * np.eye(2), atol=1e-6)
    np.testing.assert_allclose(gains.gain_matrix(0.0, 1.0), np.diag([5.0, 7.5]))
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


def test_flipped_proportional_sign_diverges():
    """The law with the proportional sign flipped, r = xi + (Kp/omega0)(xi_d - xi) - xi_dot_d/omega0,
    gives e_dot = +Kp e: a 1 mm error grows by exp(Kp t). This is why the stable form is used."""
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
    """Integrating m c_ddot = l_dot from linear_momentum_rate gives the same ICP convergence as the
    exact LIPM."""
    mass, dt, kp = 175.0, 1e-3, 6.0
    gains = IcpFeedbackGains(kp_parallel=kp, kp_perpendicular=kp, ki=0.0)
    feedback = IcpFeedback()
    com, vel = np.array([0.0, 0.0]), np.array([0.2, -0.1])
    e0 = np.linalg.norm(com + vel / OMEGA0)
    for _ in range(500):
        res = compute(feedback, com + vel / OMEGA0, np.zeros(2), np.zeros(2), OMEGA0, BIG_POLYGON, dt, gains)
        for _ in range(10):  # sub-steps: the plant is continuous, the controller holds its CMP
            acc = np.array(linear_momentum_rate(mass, OMEGA0, com.tolist(), res.cmp_des_xy.tolist(), 0.0)[:2]) / mass
            vel = vel + acc * dt / 10
            com = com + vel * dt / 10
    assert np.linalg.norm(com + vel / OMEGA0) / e0 == pytest.approx(np.exp(-kp * 0.5), rel=0.05)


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
        res = compute(feedback, np.array([0.05, 0.05]), np.zeros(2), np.zeros(2), OMEGA0, BIG_POLYGON, 4e-3, gains)
    assert np.linalg.norm(res.integral_xy) == pytest.approx(0.02)
    np.testing.assert_allclose(res.integral_xy / 0.02, [2**-0.5, 2**-0.5])
    feedback.reset()
    assert np.all(feedback.integral_xy == 0.0)


def test_feedback_reports_projection_and_margin():
    feedback = IcpFeedback()
    res = compute(feedback, np.array([0.3, 0.0]), np.array([0.0, 0.0]), np.zeros(2), OMEGA0, FOOT, 4e-3,
                  IcpFeedbackGains(), margin=0.02)
    assert res.projected
    np.testing.assert_allclose(res.cmp_des_xy, [0.13, 0.0])
    np.testing.assert_allclose(res.icp_error_xy, [0.3, 0.0])
    assert res.cmp_unprojected_xy[0] > 0.3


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
        project_into_polygon([0.0, 0.0], np.array([[0.0, 0.0], [1.0, np.inf], [0.0, 1.0]]))


def test_shrink_fast_path_matches_half_plane_clipping():
    from atlas_env.controller.support_polygon import _polygon, _shrink_by_clipping, _shrink_by_offsetting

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


def test_cubic_hermite_meets_its_end_states_and_is_numpys_arithmetic():
    """The transfer's Hermite: p0, v0 at its start, p1, v1 at its end, clamped outside [0, T]; computed in floats
    element by element, it is bit for bit the vector formula numpy evaluates."""
    rng = np.random.default_rng(5)
    for _ in range(200):
        p0, v0, p1, v1 = (rng.normal(0.0, 0.5, 2) for _ in range(4))
        duration = float(rng.uniform(0.05, 1.0))
        np.testing.assert_allclose(cubic_hermite(p0, v0, p1, v1, duration, 0.0), [p0, v0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(cubic_hermite(p0, v0, p1, v1, duration, duration), [p1, v1], rtol=0, atol=1e-12)
        assert np.array_equal(cubic_hermite(p0, v0, p1, v1, duration, 2 * duration)[0], cubic_hermite(
            p0, v0, p1, v1, duration, duration)[0])
        tau = float(rng.uniform(0.0, duration))
        x = tau / duration
        h00, h10, h01, h11 = 2 * x**3 - 3 * x**2 + 1, x**3 - 2 * x**2 + x, -2 * x**3 + 3 * x**2, x**3 - x**2
        d00, d10, d01, d11 = 6 * x**2 - 6 * x, 3 * x**2 - 4 * x + 1, -6 * x**2 + 6 * x, 3 * x**2 - 2 * x
        pos, rate = cubic_hermite(p0, v0, p1, v1, duration, tau)
        assert np.array_equal(pos, h00 * p0 + h10 * duration * v0 + h01 * p1 + h11 * duration * v1)
        assert np.array_equal(rate, (d00 * p0 + d01 * p1) / duration + d10 * v0 + d11 * v1)
        # the rate is the position's derivative
        eps = 1e-6 * duration
        ahead = cubic_hermite(p0, v0, p1, v1, duration, min(tau + eps, duration))[0]
        behind = cubic_hermite(p0, v0, p1, v1, duration, max(tau - eps, 0.0))[0]
        span = min(tau + eps, duration) - max(tau - eps, 0.0)
        np.testing.assert_allclose((ahead - behind) / span, rate, rtol=1e-5, atol=1e-6)
    pos, rate = cubic_hermite(p0, v0, p1, v1, 0.0, 0.0)  # a zero duration: the end state
    assert np.array_equal(pos, p1) and np.array_equal(rate, v1)
