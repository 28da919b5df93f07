"""The compiled core's per-tick tasks (``WholeBodyCore.tick``) against the Python behaviours, stage by stage.

The Python behaviours (balance.StandingBalance.tasks, walking.WalkingController.swing_task and the functions
they call) are the reference: on recorded states (the Python core's own closed-loop runs, a compiled core fed
the same kinematics and references beside it) and on random ones, the core's stacked task rows, its ICP
quantities, the support-polygon projection, the ICP feedback, the swing-foot reference and the rotation error
equal theirs to 1e-9 relative (they agree to about 1e-14), and the solution and torques of the core's tick equal
the compiled solve of the Python rows.
"""

from __future__ import annotations

import numpy as np
import pytest

from atlas_env.controller import _core
from atlas_env.controller.balance import BALANCE_FRAMES, BalanceInput, StandingBalance
from atlas_env.controller.controller import AtlasController, ControllerConfig
from atlas_env.controller.dynamics import compute_terms
from atlas_env.controller.footsteps import Footstep
from atlas_env.controller.icp import IcpFeedback, IcpFeedbackGains
from atlas_env.controller.qp import QPSettings
from atlas_env.controller.support_polygon import SupportPolygon, _shrink_by_offsetting
from atlas_env.controller.tasks import stack_tasks
from atlas_env.controller.trajectories import plan_swing, replan_swing, rotation_error, so3_exp
from atlas_env.controller.walking import WalkingController, WalkingState, _Swing
from atlas_env.controller.whole_body import CompiledWholeBodyQP
from atlas_env.robot import SIDES

RTOL = 1e-9


def close(a, b, rtol: float = RTOL) -> bool:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return a.shape == b.shape and float(np.abs(a - b).max(initial=0.0)) <= rtol * max(1.0, float(np.abs(a).max(initial=0.0)))


def compiled_core(robot, balance: StandingBalance, walking: WalkingController, settings=QPSettings()):
    core = CompiledWholeBodyQP(robot, settings, balance.config.friction_coefficient)
    core.configure_tasks(balance.config, walking.config.swing_foot, walking.swing_weight, balance.posture_v_indices,
                         balance.task_weights, BALANCE_FRAMES)
    return core


def swing_arrays(trajectory):
    return (trajectory.duration_s, float(trajectory.goal_pos[2]), trajectory.touchdown_velocity_mps,
            trajectory.xy_rot_coeffs_stacked, trajectory.z_knots_s, trajectory.z_coeffs, trajectory.rot_base)


def random_rotation(rng, scale: float = np.pi) -> np.ndarray:
    w = rng.normal(size=3)
    return so3_exp(w / np.linalg.norm(w) * rng.uniform(0.0, scale))


# ---- the functions one by one ---------------------------------------------------------------------------

def random_support_case(rng, kinds: int = 6):
    kind = rng.integers(kinds)
    if kind == 0:  # one foot: a rotated rectangle
        c, s = np.cos(rng.uniform(-np.pi, np.pi)), np.sin(rng.uniform(-np.pi, np.pi))
        corners = np.array([[0.13, 0.06], [0.13, -0.06], [-0.09, 0.06], [-0.09, -0.06]])
        points = corners @ np.array([[c, s], [-s, c]]) + rng.normal(scale=0.3, size=2)
    elif kind == 1:  # two feet
        points = np.concatenate([np.array([[0.13, 0.06], [0.13, -0.06], [-0.09, 0.06], [-0.09, -0.06]]) + [dx, dy]
                                 for dx, dy in rng.normal(scale=0.2, size=(2, 2))])
    elif kind == 2:  # a thin sliver: shrinking by a margin collapses edges (the clipping path)
        points = np.array([[0.0, 0.0], [0.3, 0.0], [0.31, rng.uniform(0.002, 0.03)], [0.1, rng.uniform(0.001, 0.02)]])
    elif kind == 3:  # collinear points: a segment
        points = np.outer(rng.uniform(-1, 1, size=4), rng.normal(size=2)) + rng.normal(size=2)
    elif kind == 4:  # one point, repeated
        points = np.repeat(rng.normal(size=(1, 2)), 3, axis=0)
    else:  # random points
        points = rng.normal(scale=0.2, size=(rng.integers(3, 9), 2))
    point = points.mean(axis=0) + rng.normal(scale=0.15, size=2)
    margin = float(rng.choice([0.0, 0.005, 0.01, 0.05, 0.3]))
    return points, point, margin


def test_support_polygon_projection_equals_the_python_reference():
    rng = np.random.default_rng(1)
    clipped = projected = 0
    for _ in range(600):
        points, point, margin = random_support_case(rng)
        polygon = SupportPolygon.from_points(points)
        expected, moved = polygon.project(point, margin)
        hull, got, got_moved = _core.project_onto_support(points, point, margin)
        assert close(polygon.hull, hull, 1e-12)
        assert got_moved == moved and close(expected, got, 1e-12), (points, point, margin)
        projected += moved
        if polygon.normals is not None and margin > 0 and _shrink_by_offsetting(polygon.hull, polygon.normals, margin) is None:
            clipped += 1
    assert projected > 100 and clipped > 10  # the cases cover the projection's paths, the clipping one too


def test_icp_feedback_sequences_equal_the_python_reference():
    rng = np.random.default_rng(2)
    kinds = set()
    for _ in range(20):
        gains = IcpFeedbackGains(kp_parallel=rng.uniform(2, 10), kp_perpendicular=rng.uniform(2, 10), ki=rng.uniform(0, 4),
                                 integral_cap_m=rng.uniform(0.0, 0.06), integral_leak_rate_per_s=rng.uniform(0, 5),
                                 direction_rate_threshold_mps=rng.uniform(0.01, 0.1))
        gains6 = np.array([gains.kp_parallel, gains.kp_perpendicular, gains.ki, gains.integral_cap_m,
                           gains.integral_leak_rate_per_s, gains.direction_rate_threshold_mps])
        reference, core = IcpFeedback(), _core.IcpFeedback()
        points, _, margin = random_support_case(rng, kinds=2)  # feet: the polygons the controller has
        polygon = SupportPolygon.from_points(points)
        omega0, dt = rng.uniform(2.5, 4.0), 0.004
        for _ in range(60):  # the integral carries over: sequences, inside and outside the polygon
            icp, icp_des = points.mean(axis=0) + rng.normal(scale=0.08, size=(2, 2))
            rate = rng.normal(scale=0.1, size=2) * rng.integers(0, 2)
            expected = reference.compute(polygon, icp, icp_des, rate, omega0, dt, gains, margin)
            cmp_des, moved = core.compute(points, icp, icp_des, rate, omega0, dt, gains6, margin)
            assert moved == expected.projected and close(expected.cmp_des_xy, cmp_des)
            kinds.add(moved)
    assert kinds == {True, False}


def test_rotation_error_equals_the_python_reference():
    rng = np.random.default_rng(3)
    for scale in (1e-6, 0.05, 1.0, np.pi - 1e-4, np.pi):
        for _ in range(50):
            a = random_rotation(rng)
            b = so3_exp(rng.normal(size=3) / np.sqrt(3) * scale * rng.uniform(0.9, 1.0)) @ a
            assert close(rotation_error(b, a), _core.rotation_error(b, a))


def test_swing_reference_equals_the_python_reference():
    rng = np.random.default_rng(4)
    for _ in range(40):
        start, goal = rng.normal(scale=0.2, size=(2, 3)) + [0.0, 0.0, 0.1]
        rot0, rot1 = random_rotation(rng, 0.6), random_rotation(rng, 0.6)
        trajectory = plan_swing(start, rot0, goal, rot1, rng.uniform(0.3, 1.0))
        if rng.uniform() < 0.5:  # a replan from a moving foot, with its rates
            ref = trajectory.evaluate(rng.uniform(0.05, trajectory.duration_s - 0.05))
            # (to another orientation: the angular velocity then is not along the rotation still to go)
            trajectory = replan_swing(ref.pos, ref.vel, ref.rot, goal + rng.normal(scale=0.05, size=3),
                                      random_rotation(rng, 0.6),
                                      rng.uniform(0.1, 0.6), current_acc=ref.acc, current_omega=ref.omega,
                                      current_omegadot=ref.omegadot)
        for t in np.concatenate([rng.uniform(-0.1, trajectory.duration_s + 0.2, size=8), [0.0, trajectory.duration_s]]):
            expected = trajectory.evaluate(float(t))
            got = _core.swing_reference(*swing_arrays(trajectory), float(t))
            for e, g in zip(expected, got):
                assert close(e, g), t


# ---- the tasks of a QP tick --------------------------------------------------------------------------------

def test_random_states_give_the_python_tasks(robot):
    """Random states, references, contacts and swings, ticks in a row (the limiters and the ICP integral carry
    over): the core's rows equal StandingBalance.tasks' and WalkingController.swing_task's."""
    rng = np.random.default_rng(5)
    data = robot.model.createData()
    terms0 = compute_terms(robot, data, robot.q_nominal, np.zeros(robot.nv), BALANCE_FRAMES)
    balance, walking = StandingBalance(robot), WalkingController(robot)
    balance.reset(terms0)
    core = compiled_core(robot, balance, walking)
    dt = 0.004
    for tick in range(80):
        q = robot.q_nominal.copy()
        q[:3] += rng.normal(scale=0.02, size=3)
        q[7:] += rng.normal(scale=0.1, size=robot.nv - 6)
        q[7:] = np.clip(q[7:], robot.position_lower, robot.position_upper)
        v = rng.normal(scale=0.3, size=robot.nv)
        terms = compute_terms(robot, data, q, v, BALANCE_FRAMES)
        t = tick * dt
        if tick % 20 == 0:  # a new swing (or none), the contacts to match
            side = SIDES[rng.integers(2)] if tick % 40 else None
            if side is None:
                walking.state, walking.swing = WalkingState.STANDING, None
                core.clear_swing()
            else:
                foot = terms.frames[BALANCE_FRAMES[2 + SIDES.index(side)]]
                goal = foot.position + [0.3, 0.0, 0.0]
                trajectory = plan_swing(foot.position, foot.rotation, goal, random_rotation(rng, 0.3), 0.6)
                walking.state = WalkingState.SWING
                walking.swing = _Swing(side, Footstep(side=side, position=goal, yaw_rad=0.0), trajectory, t, t + 0.6)
                walking._swing_limiter.reset()
                core.set_swing(side, trajectory, t, True)
        in_contact = walking.feet_in_contact
        walking_asks = rng.uniform() < 0.5
        inp = BalanceInput(terms, t, dt, in_contact,
                           icp_des_xy=terms.com[:2] + rng.normal(scale=0.05, size=2) if walking_asks else None,
                           icp_rate_des_xy=rng.normal(scale=0.2, size=2) if walking_asks else None,
                           icp_gains=IcpFeedbackGains(kp_parallel=rng.uniform(3, 9)) if walking_asks else None,
                           heading=random_rotation(rng, 0.3) if rng.uniform() < 0.3 else None)
        request = balance.core_request(inp)
        expected = balance.tasks(inp)
        rows = list(expected.tasks)
        swing = walking.swing_task(terms, t, dt)
        if swing is not None:
            rows.append(swing)
        jacobian, target, weight = stack_tasks(rows)
        core.terms(q, v, BALANCE_FRAMES)
        sol, r = core.tick(t, dt, balance.omega0, in_contact, request)
        c = core._core
        assert close(jacobian, c.last_task_jacobian) and close(target, c.last_task_target), tick
        assert close(weight, c.last_task_weight), tick
        assert close(expected.icp_xy, r.icp) and close(expected.cmp_des_xy, r.cmp_des), tick
        assert expected.cmp_projected == r.cmp_projected and close(expected.support_hull, r.support_hull), tick


def _shadowed_run(robot, run, monkeypatch):
    """Run the Python core closed loop; on each QP tick feed a compiled core the same kinematics and references
    and collect (the Python rows and ICP quantities, the core's)."""
    pairs = []
    shadow: dict = {}
    original = AtlasController._formulate

    def formulate(self, terms, t):
        inp, walking, balance = original(self, terms, t)
        if "core" not in shadow:
            shadow["core"] = compiled_core(robot, self.balance, self.walking)
            shadow["swing"] = (None, None)
        core = shadow["core"]
        request = self.balance.core_request(BalanceInput(terms, t, self._dt_qp, walking.feet_in_contact,
                                                         walking.icp_des_xy, walking.icp_rate_des_xy, walking.icp_gains,
                                                         walking.heading))
        swing, (known, known_trajectory) = self.walking.swing, shadow["swing"]
        if swing is None:
            core.clear_swing()
        elif swing is not known or swing.trajectory is not known_trajectory:
            core.set_swing(swing.side, swing.trajectory, swing.start_time, swing is not known)
        shadow["swing"] = (swing, None if swing is None else swing.trajectory)
        core.terms(terms.q, terms.v, self.balance.required_frames())
        sol, r = core.tick(t, self._dt_qp, self.balance.omega0, walking.feet_in_contact, request)
        c = core._core
        pairs.append(((inp.task_jacobian, inp.task_target, inp.task_weight, balance.icp_xy, balance.cmp_des_xy,
                       balance.cmp_projected),
                      (c.last_task_jacobian, c.last_task_target, c.last_task_weight, r.icp, r.cmp_des, r.cmp_projected),
                      (inp, sol)))
        return inp, walking, balance

    monkeypatch.setattr(AtlasController, "_formulate", formulate)
    run(ControllerConfig(core="python"))
    return pairs, shadow["core"]


@pytest.mark.parametrize("scenario", ["walk", "stand"])
def test_recorded_runs_give_the_python_tasks_and_solutions(robot, scenario, monkeypatch):
    from atlas_env.envs.standing import run_standing
    from atlas_env.envs.walk import run_walking

    if scenario == "walk":
        run = lambda config: run_walking(speed_mps=0.4, steps=2, effects="none", seed=0, config=config, after_s=0.3)
    else:
        run = lambda config: run_standing(seconds=0.6, effects="default", seed=1, config=config)
    pairs, core = _shadowed_run(robot, run, monkeypatch)
    assert len(pairs) > 100
    solver = CompiledWholeBodyQP(robot, QPSettings(), 0.7)  # the same solver on the Python rows
    single_support = 0
    for k, (expected, got, (inp, sol)) in enumerate(pairs):
        for e, g in zip(expected[:5], got[:5]):
            assert close(e, g), k
        assert expected[5] == got[5], k
        terms = inp.terms
        reference = solver.solve(terms.q, terms.v, inp.task_jacobian, inp.task_target, inp.task_weight,
                                 terms.centroidal_map, terms.centroidal_drift,
                                 np.concatenate([terms.contact_points[s] for s in SIDES]), terms.com, inp.in_contact,
                                 [terms.frames[f].jacobian for f in BALANCE_FRAMES[2:]],
                                 [terms.frames[f].position for f in BALANCE_FRAMES[2:]])
        assert sol.solved == reference.solved and sol.iterations == reference.iterations, k
        for key in ("vdot", "rho", "joint_torque"):
            assert close(getattr(reference, key), getattr(sol, key)), (k, key)
        single_support += not all(inp.in_contact)
    if scenario == "walk":
        assert single_support > 50  # the swing foot's task was compared


# ---- bad input -----------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def configured(robot):
    balance, walking = StandingBalance(robot), WalkingController(robot)
    data = robot.model.createData()
    terms = compute_terms(robot, data, robot.q_nominal, np.zeros(robot.nv), BALANCE_FRAMES)
    balance.reset(terms)
    core = compiled_core(robot, balance, walking)
    request = balance.core_request(BalanceInput(terms, 0.0, 0.004))
    return core, request, robot


def tick_args(core, request, robot, **changes):
    args = dict(time_s=0.0, dt_s=0.004, omega0=3.0, in_contact=(True, True), icp_des=request.icp_des_xy,
                icp_rate_des=request.icp_rate_des_xy, icp_gains=np.array([7.5, 5.0, 2.0, 0.05, 2.0, 0.05]),
                pelvis_rotation_ref=request.pelvis_rotation_ref, chest_rotation_ref=request.chest_rotation_ref,
                chest_orientation_task=True, pelvis_height_ref=np.array(request.pelvis_height_ref),
                posture_ref=request.posture_ref, posture_weight=request.posture_weight,
                extra_jacobian=np.zeros((0, robot.nv)), extra_target=np.zeros(0), extra_weight=np.zeros(0))
    args.update(changes)
    return args


@pytest.mark.parametrize("name, bad, message", [
    ("icp_des", np.zeros(3), "icp_des must have shape"),
    ("icp_des", np.array([np.nan, 0.0]), "icp_des contains NaN"),
    ("pelvis_rotation_ref", np.eye(4), "pelvis_rotation_ref must have shape"),
    ("chest_rotation_ref", np.full((3, 3), np.inf), "chest_rotation_ref contains NaN or inf"),
    ("posture_ref", np.zeros(3), "posture_ref must have shape"),
    ("posture_weight", "heavy", "posture_weight must be an array"),
    ("extra_jacobian", np.zeros((2, 5)), "extra_jacobian must have shape"),
    ("extra_target", np.zeros(1), "extra_target must have shape"),
    ("icp_gains", np.array([7.5, -5.0, 2.0, 0.05, 2.0, 0.05]), "icp_gains"),
    ("dt_s", 0.0, "dt_s must be positive"),
    ("omega0", np.nan, "omega0 must be finite"),
    ("time_s", "now", "time_s must be a number"),
    ("in_contact", (False, False), "at least one foot"),
    ("in_contact", (1, 0), "in_contact must be a pair of bools"),
    ("chest_orientation_task", 1, "chest_orientation_task must be a bool"),
])
def test_bad_tick_input_is_a_value_error_naming_it(configured, name, bad, message):
    core, request, robot = configured
    core._core.terms(robot.q_nominal, np.zeros(robot.nv), BALANCE_FRAMES)
    with pytest.raises(ValueError, match=message):
        core._core.tick(**tick_args(core, request, robot, **{name: bad}))


def test_tick_needs_configured_tasks_and_the_balance_frames_first(configured, robot):
    core, request, _ = configured
    unconfigured = CompiledWholeBodyQP(robot, QPSettings(), 0.7)._core
    with pytest.raises(ValueError, match="tick before configure_tasks"):
        unconfigured.tick(**tick_args(core, request, robot))
    core._core.terms(robot.q_nominal, np.zeros(robot.nv), BALANCE_FRAMES[1:])
    with pytest.raises(ValueError, match="balance frames"):
        core._core.tick(**tick_args(core, request, robot))


def test_bad_swing_and_configuration_are_value_errors(configured, robot):
    core, _, _ = configured
    trajectory = plan_swing(np.zeros(3), np.eye(3), np.array([0.3, 0.0, 0.0]), np.eye(3), 0.6)
    duration, goal_z, v_td, coeffs, knots, z_coeffs, rot = swing_arrays(trajectory)
    with pytest.raises(ValueError, match="z_knots_s must increase"):
        core._core.set_swing(0, duration, goal_z, v_td, coeffs, knots[::-1].copy(), z_coeffs, rot, 0.0, True)
    with pytest.raises(ValueError, match="z_coeffs must have shape"):
        core._core.set_swing(0, duration, goal_z, v_td, coeffs, knots, z_coeffs[:1], rot, 0.0, True)
    with pytest.raises(ValueError, match="swing side"):
        core._core.set_swing(2, duration, goal_z, v_td, coeffs, knots, z_coeffs, rot, 0.0, True)
    with pytest.raises(ValueError, match="xy_rot_coeffs contains NaN"):
        core._core.set_swing(0, duration, goal_z, v_td, np.full((6, 5), np.nan), knots, z_coeffs, rot, 0.0, True)
    fresh = CompiledWholeBodyQP(robot, QPSettings(), 0.7)
    balance = StandingBalance(robot)
    with pytest.raises(ValueError, match="posture_v_indices"):
        fresh.configure_tasks(balance.config, WalkingController(robot).config.swing_foot, np.ones(6), np.array([2]),
                              balance.task_weights, BALANCE_FRAMES)
    with pytest.raises(ValueError, match="balance_frames: unknown frame"):
        fresh.configure_tasks(balance.config, WalkingController(robot).config.swing_foot, np.ones(6),
                              balance.posture_v_indices, balance.task_weights, ("pelvis", "chest", "l_foot", "nose"))
