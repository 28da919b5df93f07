"""One whole-body step of the controller with plain arrays in and out: the momentum QP and inverse dynamics.

:meth:`WholeBodyQP.solve` takes the stacked motion tasks and the kinematics of one QP tick and returns the
accelerations, contact forces and joint torques that realize them:

1. joint-limit acceleration bounds from (q, v) (:func:`~atlas_env.controller.qp.joint_limit_acceleration_bounds`);
2. the friction-pyramid contact wrench matrix Q about the CoM for the 8 sole corners (4 per foot, l then r);
   a foot not in contact has no rho in the QP (``rho = 0`` in a solved QP's solution);
3. the momentum QP (:class:`~atlas_env.controller.qp.MomentumQP`, proxsuite dense, warm-started, with the
   previous rho as its rate regularisation: both kept inside);
4. inverse dynamics ``tau = RNEA(q, v, vdot) - sum_feet J_foot^T w_foot + damping v`` with each foot's
   wrench of its four point forces about the foot origin.

This is the seam the compiled core implements (:class:`CompiledWholeBodyQP`, C++ over the same Pinocchio
and a proxsuite dense solver built into the package's own module): nothing here reads the controller's
objects. :class:`WholeBodyQP` is the readable reference and the test oracle; both have the same interface
and agree to about 1e-13 relative on the controller's problems (``tests/test_core.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..robot import SIDES, RobotModel
from .contacts import BASIS_PER_POINT, contact_wrench_matrix, friction_pyramid_basis, point_forces
from .dynamics import (CoreTerms, WholeBodyTerms, compute_terms, gravity_wrench,
                       inverse_dynamics, wrench_about)
from .qp import MomentumQP, QPSettings, joint_limit_acceleration_bounds
from .tasks import stack_tasks

POINTS_PER_FOOT = 4
N_CONTACT_POINTS = len(SIDES) * POINTS_PER_FOOT
N_RHO = N_CONTACT_POINTS * BASIS_PER_POINT


@dataclass(frozen=True)
class WholeBodySolution:
    vdot: np.ndarray  # (nv,) generalized acceleration
    rho: np.ndarray  # (32,) friction-pyramid basis magnitudes, >= 0
    contact_forces: np.ndarray  # (8, 3) world forces at the sole corners (l's four, then r's)
    joint_torque: np.ndarray  # (nv - 6,) inverse dynamics' joint torques (before clipping to the limits)
    base_residual: np.ndarray  # (6,) floating-base rows of the inverse dynamics (~0 when consistent)
    solved: bool  # False: the QP failed and the previous vdot and rho were reused
    status: str  # the solver's status name, or why the QP was not solved
    iterations: int
    newton_euler_residual: float  # |A vdot - Q rho - (W_g - Adot v)|


class WholeBodyQP:
    """Formulated tasks and kinematics in, vdot, contact forces and joint torques out (module docstring).

    Keeps the QP's warm start (while the feet in contact stay the same) and the previous rho (its rate
    regularisation) between calls; :meth:`reset` forgets both.
    """

    evaluates_tasks = False  # the controller's behaviours formulate the tasks in Python (the reference)

    def __init__(self, robot: RobotModel, settings: QPSettings, friction_coefficient: float):
        self.robot, self.settings = robot, settings
        self.nv = robot.nv
        self._data = robot.model.createData()
        self._basis = friction_pyramid_basis(friction_coefficient)
        self._gravity = gravity_wrench(robot.total_mass)
        self.qp = MomentumQP(robot.nv, N_RHO, settings)
        self._active_masks = _active_masks()

    @property
    def basis(self) -> np.ndarray:
        """(4, 3) world friction-pyramid basis shared by every contact point (flat ground)."""
        return self._basis

    @property
    def last_timings_s(self) -> tuple[float, float]:
        """(assembly, solve) of the last call, in seconds."""
        return self.qp.last_assembly_s, self.qp.last_solve_s

    def terms(self, q: np.ndarray, v: np.ndarray, frame_names: tuple[str, ...]) -> WholeBodyTerms:
        """The whole-body terms of (q, v) for ``frame_names`` (:func:`~atlas_env.controller.dynamics.compute_terms`)."""
        return compute_terms(self.robot, self._data, q, v, frame_names)

    def reset(self) -> None:
        self.qp.reset()

    def active_mask(self, in_contact: tuple[bool, bool]) -> np.ndarray:
        """(32,) bool: the basis vectors that may push for feet ``in_contact`` (l, r)."""
        return self._active_masks[in_contact]

    def solve(self, q: np.ndarray, v: np.ndarray, task_jacobian: np.ndarray, task_target: np.ndarray,
              task_weight: np.ndarray, centroidal_map: np.ndarray, centroidal_drift: np.ndarray,
              contact_points: np.ndarray, com: np.ndarray, in_contact: tuple[bool, bool],
              foot_jacobians, foot_positions: np.ndarray) -> WholeBodySolution:
        """One QP tick. Preconditions (not checked: this runs every QP tick on the controller's own arrays):
        finite float arrays of the shapes q (nv + 1,), v (nv,), task_jacobian (k, nv), task_target (k,),
        task_weight (k,) >= 0, centroidal_map (6, nv), centroidal_drift (6,), contact_points (8, 3) world
        (l's four sole corners, then r's), com (3,), in_contact a pair of bools (l, r), foot_jacobians
        (2, 6, nv) world-aligned [linear; angular] (an array or a pair of (6, nv) arrays), foot_positions
        (2, 3) world. A non-finite input is not an error: the QP reports it as not solved."""
        bounds = joint_limit_acceleration_bounds(q[7:], v[6:], self.robot.position_lower,
                                                 self.robot.position_upper, self.settings)
        wrench = contact_wrench_matrix(contact_points, com, self._basis)
        sol = self.qp.solve(task_jacobian, task_target, task_weight, centroidal_map, centroidal_drift,
                            self._gravity, wrench, self._active_masks[in_contact], bounds)
        forces = point_forces(sol.rho, self._basis)
        # J^T f through each foot's (6, nv) Jacobian and the wrench of its four point forces
        per_point, points = forces.tolist(), contact_points.tolist()  # plain floats: 3-vectors
        wrenches = [wrench_about(foot_positions[k].tolist(), points[4 * k:4 * k + 4], per_point[4 * k:4 * k + 4])
                    for k in range(len(SIDES))]
        tau, base = inverse_dynamics(self.robot, self._data, q, v, sol.vdot, foot_jacobians, wrenches)
        return WholeBodySolution(sol.vdot, sol.rho, forces, tau, base, sol.solved, sol.status, sol.iterations,
                                 sol.newton_euler_residual)


class CompiledWholeBodyQP:
    """:class:`WholeBodyQP` computed by the compiled core (``atlas_env.controller._core``): the same
    formulation, solver settings and fallback, with the arithmetic in C++.

    The core checks every argument's shape and finiteness and raises ValueError for a bad one. A non-finite
    state is not a programming error but a failed tick, as in the reference: it returns the previous
    solution with ``solved=False`` (status "non-finite input") without calling the solver.

    It also evaluates the behaviours' per-tick tasks (:meth:`configure_tasks` once, then :meth:`tick` per QP
    tick after :meth:`terms`): standing balance's pelvis, momentum (the ICP law over the support polygon),
    chest, feet and posture tasks and the swing foot's, from the references Python keeps
    (:meth:`~atlas_env.controller.balance.StandingBalance.core_request`, :meth:`set_swing`); the goals'
    tasks come from Python as extra rows.
    """

    evaluates_tasks = True

    def __init__(self, robot: RobotModel, settings: QPSettings, friction_coefficient: float):
        from ._core import WholeBodyCore  # the compiled module: built by the package's install

        self.robot, self.settings = robot, settings
        self.nv = robot.nv
        self._core = WholeBodyCore(str(robot.mjcf_path), settings, friction_coefficient)
        if (self._core.nv != robot.nv or tuple(self._core.joint_names) != tuple(robot.joint_names)
                or self._core.total_mass != robot.total_mass):
            raise ValueError("the compiled core's model does not match the robot model (nv, joint order or mass)")
        self._basis = np.array(self._core.friction_basis)
        self._basis.setflags(write=False)
        self._active_masks = _active_masks()
        self.reset()

    @property
    def basis(self) -> np.ndarray:
        return self._basis

    @property
    def last_timings_s(self) -> tuple[float, float]:
        """(assembly, solve) of the last call, in seconds."""
        return self._timings

    def terms(self, q: np.ndarray, v: np.ndarray, frame_names: tuple[str, ...]) -> WholeBodyTerms:
        """As :meth:`WholeBodyQP.terms`, from the compiled core (the same libpinocchio: equal bit for bit)."""
        return CoreTerms(self.robot, q, v, frame_names, self._core.terms(q, v, frame_names))

    def reset(self) -> None:
        """Forget the previous solution and the tasks' state (limiters, ICP integral, swing foot); the next
        solve starts cold."""
        self._core.reset()
        self._timings = (0.0, 0.0)
        self._tasks_s = 0.0
        n_joints = self.nv - 6
        self._previous = WholeBodySolution(np.zeros(self.nv), np.zeros(N_RHO), np.zeros((N_CONTACT_POINTS, 3)),
                                           np.zeros(n_joints), np.zeros(6), False, "not solved yet", 0, 0.0)

    def active_mask(self, in_contact: tuple[bool, bool]) -> np.ndarray:
        return self._active_masks[in_contact]

    def solve(self, q: np.ndarray, v: np.ndarray, task_jacobian: np.ndarray, task_target: np.ndarray,
              task_weight: np.ndarray, centroidal_map: np.ndarray, centroidal_drift: np.ndarray,
              contact_points: np.ndarray, com: np.ndarray, in_contact: tuple[bool, bool],
              foot_jacobians, foot_positions) -> WholeBodySolution:
        """As :meth:`WholeBodyQP.solve`; wrong shapes are a ValueError naming the argument."""
        args = (q, v, task_jacobian, task_target, task_weight, centroidal_map, centroidal_drift, contact_points,
                com)
        try:
            r = self._core.solve(*args, in_contact, np.asarray(foot_jacobians), np.asarray(foot_positions))
        except ValueError:
            arrays = args + (np.asarray(foot_jacobians), np.asarray(foot_positions))
            if all(np.isfinite(np.asarray(a, dtype=float)).all() for a in arrays):
                raise  # a shape or type error: the caller's bug
            return self._failed("non-finite input")
        return self._solution(r)

    def _solution(self, r) -> WholeBodySolution:
        self.took(r)
        return self.solution_of(r)

    def took(self, r) -> None:
        """The core's solve result ``r`` (``_core.SolveResult``) is the last one: its timings, and the fallback's
        previous solution if it solved (made a :class:`WholeBodySolution` when the fallback needs it)."""
        self._timings = (r.assembly_s, r.solve_s)
        if r.solved:
            self._previous = r

    @staticmethod
    def solution_of(r) -> WholeBodySolution:
        """The core's solve result as a :class:`WholeBodySolution`."""
        # (the arrays view the core's result, a new object every call: no copies; like the copies before, they
        # are writable and nothing writes into them)
        return WholeBodySolution(r.vdot, r.rho, r.contact_forces, r.joint_torque, r.base_residual, r.solved, r.status,
                                 r.iterations, r.newton_euler_residual)

    def _failed(self, status: str) -> WholeBodySolution:
        prev = self._previous
        if not isinstance(prev, WholeBodySolution):
            prev = self._previous = self.solution_of(prev)
        return WholeBodySolution(prev.vdot, prev.rho, prev.contact_forces, prev.joint_torque, prev.base_residual,
                                 False, status, 0, prev.newton_euler_residual)

    # ---- the per-tick tasks ---------------------------------------------------------------------------
    def configure_tasks(self, balance, swing_foot, swing_weight: np.ndarray, posture_v_indices: np.ndarray,
                        task_weights: dict[str, np.ndarray], balance_frames: tuple[str, ...]) -> None:
        """The tasks' configuration: ``balance`` a :class:`~atlas_env.controller.balance.BalanceConfig`,
        ``swing_foot`` the swing foot's PDGains, the weights (6,) of the swing foot and of ``task_weights``
        "pelvis", "chest", "foot", "momentum" (as balance builds them), the posture joints' indices in v, and
        the frames pelvis, chest, l_foot, r_foot (the first four that :meth:`terms` is asked for)."""
        corners = np.concatenate([self.robot.contact_points_foot[s] for s in SIDES])
        self._core.configure_tasks(
            _gains(balance.pelvis_height), _gains(balance.pelvis_orientation), _gains(balance.chest_orientation),
            _gains(balance.posture), _gains(swing_foot), balance.foot_hold_kd, balance.angular_momentum_kd,
            balance.support_margin_m, task_weights["pelvis"], task_weights["chest"], task_weights["foot"],
            task_weights["momentum"], swing_weight, [int(i) for i in posture_v_indices], corners, list(balance_frames))
        self._no_rows = (np.zeros((0, self.nv)), np.zeros(0), np.zeros(0))
        self._icp_gains: tuple[object, np.ndarray] = (None, np.zeros(6))
        self.reset()

    def set_swing(self, side: str, trajectory, start_time_s: float, new_swing: bool) -> None:
        """The swing foot's :class:`~atlas_env.controller.trajectories.SwingTrajectory` from ``start_time_s``;
        ``new_swing`` resets its acceleration limiter (a replanned swing keeps it, as in walking)."""
        self._core.set_swing(SIDES.index(side), trajectory.duration_s, float(trajectory.goal_pos[2]),
                             trajectory.touchdown_velocity_mps, trajectory.xy_rot_coeffs_stacked,
                             trajectory.z_knots_s, trajectory.z_coeffs, trajectory.rot_base, float(start_time_s),
                             bool(new_swing))

    def clear_swing(self) -> None:
        self._core.clear_swing()

    @property
    def last_tasks_s(self) -> float:
        """Seconds the last :meth:`tick` spent evaluating the tasks in the core."""
        return self._tasks_s

    def icp_gains_array(self, g) -> np.ndarray:
        """An :class:`~atlas_env.controller.icp.IcpFeedbackGains` as the core takes it (kept while it is the same)."""
        gains_object, gains = self._icp_gains
        if g is not gains_object:
            gains = np.array([g.kp_parallel, g.kp_perpendicular, g.ki, g.integral_cap_m, g.integral_leak_rate_per_s,
                              g.direction_rate_threshold_mps])
            self._icp_gains = (g, gains)
        return gains

    def tick(self, time_s: float, dt_s: float, omega0: float, in_contact: tuple[bool, bool], request):
        """One QP tick on the last :meth:`terms`: the tasks of ``request`` (a
        :class:`~atlas_env.controller.balance.CoreRequest`) and the swing foot, the QP and inverse dynamics.
        Returns the :class:`WholeBodySolution` and the core's tick result (icp, icp_des, cmp_des,
        cmp_projected, support_hull)."""
        gains = self.icp_gains_array(request.icp_gains)
        rows = stack_tasks(request.goal_tasks) if request.goal_tasks else self._no_rows
        args = (float(time_s), float(dt_s), float(omega0), in_contact, request.icp_des_xy, request.icp_rate_des_xy,
                gains, request.pelvis_rotation_ref, request.chest_rotation_ref, request.chest_orientation_task,
                request.pelvis_height_ref, request.posture_ref, request.posture_weight, *rows)
        try:
            r = self._core.tick(*args)
        except ValueError:
            arrays = [np.asarray(a, dtype=float) for a in args[4:] if not isinstance(a, bool)]
            if all(np.isfinite(a).all() for a in arrays) and all(np.isfinite(args[:3])):
                raise  # a shape or type error: the caller's bug
            self._tasks_s = 0.0
            return self._failed("non-finite input"), None
        self._tasks_s = r.tasks_s
        return self._solution(r.solution), r


CORES = {"compiled": CompiledWholeBodyQP, "python": WholeBodyQP}


def make_whole_body_qp(core: str, robot: RobotModel, settings: QPSettings, friction_coefficient: float):
    """The whole-body QP of ``core`` ("compiled": the C++ core, the default; "python": the reference)."""
    if core not in CORES:
        raise ValueError(f"unknown controller core {core!r}; cores are {sorted(CORES)}")
    return CORES[core](robot, settings, friction_coefficient)


def _gains(g) -> tuple[float, float, float, float]:
    """A PDGains as the core takes it."""
    return (g.kp, g.kd, g.max_acceleration, g.max_jerk)


def _active_masks() -> dict[tuple[bool, bool], np.ndarray]:
    """QP mask of the basis vectors that may push, for each (left, right) contact combination."""
    return {c: _read_only(np.repeat(np.repeat(np.array(c), POINTS_PER_FOOT), BASIS_PER_POINT))
            for c in ((True, True), (True, False), (False, True), (False, False))}


def _read_only(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a
