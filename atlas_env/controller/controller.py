"""AtlasController: sensor readings in, joint torques out.

One call of :meth:`AtlasController.tick` per physics step (1 kHz):

    readings --estimator--> estimated q, v
    every QP period: whole-body terms --behaviour--> motion tasks --momentum QP--> vdot, rho
                     --inverse dynamics--> tau_ff; the joint servo is re-referenced
    joint servo (every tick) --> torque, clipped to the effort limits, never NaN

The controller reads only :class:`SensorReadings`; it never sees simulator state.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..constants import PHYSICS_DT_S
from ..robot import FOOT_FRAMES, SIDES, RobotModel
from .balance import CONTROLLED_FRAMES, POINT_FRAMES, BalanceConfig, ChestRotationGoal, HandGoal, StandingBalance
from .contacts import BASIS_PER_POINT, contact_wrench_matrix, friction_pyramid_basis, point_forces
from .dynamics import compute_terms, gravity_wrench, inverse_dynamics
from .estimation import EstimatorConfig, StateEstimator
from .interfaces import ActuatorCommand, EstimatedState, SensorReadings
from .joint_servo import JointServo, JointServoGains
from .sensor_processing import SensorProcessingConfig, SensorProcessor
from .qp import MomentumQP, QPSettings, joint_limit_acceleration_bounds
from .walking import WalkingConfig, WalkingController, WalkingKnobs
from .config_io import ConfigIO


@dataclass(frozen=True)
class ControllerConfig(ConfigIO):
    """Rates and the configuration of every layer. Rates are configuration, not constants."""

    qp_rate_hz: float = 250.0
    physics_dt_s: float = PHYSICS_DT_S
    qp: QPSettings = QPSettings()
    balance: BalanceConfig = BalanceConfig()
    servo: JointServoGains = JointServoGains()
    estimator: EstimatorConfig = EstimatorConfig()
    walking: WalkingConfig = WalkingConfig()
    # Off by default: the simulated sensors are ideal unless effects are on; runs with effects use
    # atlas_env.envs.effects.matching_sensor_processing(effects).
    sensor_processing: SensorProcessingConfig = SensorProcessingConfig.disabled()

    @property
    def qp_period_ticks(self) -> int:
        ticks = 1.0 / (self.qp_rate_hz * self.physics_dt_s)
        if not np.isfinite(ticks) or ticks < 1 - 1e-9 or abs(ticks - round(ticks)) > 1e-6:
            raise ValueError(f"qp_rate_hz {self.qp_rate_hz} must divide the physics rate "
                             f"{1 / self.physics_dt_s:.0f} Hz")
        return int(round(ticks))


@dataclass
class TickDiagnostics:
    """What the last QP tick did, for invariants, logs and plots."""

    time_s: float = 0.0
    qp_solved: bool = True
    qp_iterations: int = 0
    rho_min: float = 0.0
    newton_euler_residual: float = 0.0
    base_residual: float = 0.0  # |floating-base rows of the inverse dynamics|, N and N m
    torque_ratio_max: float = 0.0  # max |tau| / limit before clipping
    com: np.ndarray = field(default_factory=lambda: np.zeros(3))
    icp: np.ndarray = field(default_factory=lambda: np.zeros(2))
    icp_des: np.ndarray = field(default_factory=lambda: np.zeros(2))
    cmp_des: np.ndarray = field(default_factory=lambda: np.zeros(2))
    cop: np.ndarray = field(default_factory=lambda: np.zeros(2))
    timings_s: dict[str, float] = field(default_factory=dict)


class AtlasController:
    def __init__(self, robot: RobotModel, config: ControllerConfig = ControllerConfig()):
        self.robot, self.config = robot, config
        self._period = config.qp_period_ticks
        self._data = robot.model.createData()
        self.estimator = StateEstimator(robot, config.physics_dt_s, config.estimator)
        self.balance = StandingBalance(robot, config.balance)
        self.walking = WalkingController(robot, self.balance, config.walking)
        self.qp = MomentumQP(robot.nv, len(SIDES) * 4 * BASIS_PER_POINT, config.qp)
        self.servo = JointServo(config.servo)
        self.sensor_processor = SensorProcessor(config.sensor_processing)
        self._basis = friction_pyramid_basis(config.balance.friction_coefficient)
        self._gravity = gravity_wrench(robot.total_mass)
        # QP mask of the basis vectors that may push, for each (left, right) contact combination
        self._active_masks = {c: _read_only(np.repeat(np.repeat(np.array(c), 4), BASIS_PER_POINT))
                              for c in ((True, True), (True, False), (False, True), (False, False))}
        self.diagnostics = TickDiagnostics()
        self._state: EstimatedState | None = None
        self.terms = None
        self._tick = 0
        self.qp_ticked = False
        self._last_torque = np.zeros(robot.model.nv - 6)
        self._lower_effort = -robot.effort_limit
        self._torque_ratio = np.empty(robot.model.nv - 6)  # scratch of the diagnostics

    def reset(self, readings: SensorReadings, base_xy: np.ndarray = np.zeros(2)) -> None:
        readings.validate()
        self.sensor_processor.reset()
        self.servo.reset()
        readings = self.sensor_processor.process(readings, self.config.physics_dt_s)
        self._state = self.estimator.reset(readings, base_xy)
        self.terms = self._compute_terms(self.state)
        self.balance.reset(self.terms)
        self.walking.reset_state()
        self.qp.reset()
        self._tick = 0
        self._time = readings.time_s

    def set_goal(self, goal: ChestRotationGoal | HandGoal) -> None:
        if self.terms is None:
            raise RuntimeError("AtlasController.set_goal before reset")
        terms = compute_terms(self.robot, self._data, self.state.q, self.state.v, CONTROLLED_FRAMES, POINT_FRAMES)
        self.balance.set_goal(goal, terms, self._time)

    def walk(self, steps) -> None:
        """Walk a list of footsteps (sole centres, world), from standing or replacing the plan."""
        if self.terms is None:
            raise RuntimeError("AtlasController.walk before reset")
        self.walking.start(list(steps), self.terms, self._time)

    def set_knobs(self, knobs: WalkingKnobs) -> None:
        """The residual's knobs: ICP feedback gains and step timing."""
        self.walking.set_knobs(knobs)

    @property
    def time_s(self) -> float:
        """Time of the last readings."""
        return self._time

    @property
    def state(self) -> EstimatedState | None:
        """The estimate from the last readings (None before reset). Packaged when asked for: between QP
        ticks the controller itself does not need it."""
        if self._state is None and self.terms is not None:
            self._state = self.estimator.state()
        return self._state

    @property
    def feet_in_contact(self) -> tuple[bool, bool]:
        return self.walking.feet_in_contact

    def _compute_terms(self, state: EstimatedState):
        # Without the position-only frames: they serve set_goal's reach check, which computes its own terms.
        return compute_terms(self.robot, self._data, state.q, state.v, self.balance.required_frames())

    def tick(self, readings: SensorReadings) -> ActuatorCommand:
        if self.terms is None:
            raise RuntimeError("AtlasController.tick before reset")
        readings.validate()
        self._time = readings.time_s
        t0 = time.perf_counter()
        readings = self.sensor_processor.process(readings, self.config.physics_dt_s)
        self.estimator.advance(readings)
        self._state = None
        t_est = time.perf_counter()
        self.qp_ticked = self._tick % self._period == 0
        if self.qp_ticked:
            self._qp_tick(readings, t0, t_est)
        self._tick += 1
        torque = self.servo(readings.joint_position, readings.joint_velocity, readings.joint_torque,
                            self.config.physics_dt_s)
        # Never send NaN: hold the last good command (one sum tests every element; the servo's array is new).
        if not math.isfinite(np.add.reduce(torque)):
            torque = self._last_torque.copy()
        np.maximum(torque, self._lower_effort, out=torque)  # clip in place: np.clip costs twice as much
        np.minimum(torque, self.robot.effort_limit, out=torque)
        self._last_torque = torque
        return ActuatorCommand(torque=torque)

    def _qp_tick(self, readings: SensorReadings, t0: float, t_est: float) -> None:
        dt_qp = self._period * self.config.physics_dt_s
        terms = self._compute_terms(self.state)
        self.terms = terms
        t_kin = time.perf_counter()
        t = readings.time_s
        walking = self.walking
        walking.update(terms, self.state.foot_load_n, t)
        icp_target = gains = None
        if walking.walking:
            icp_target = walking.desired_icp(t, self.balance.omega0)
            walking.icp_des, walking.icp_rate_des = icp_target
            gains = walking.knobs.icp_gains
            heading = walking.heading_rotation()
            self.balance.pelvis_rotation_ref = self.balance.chest_rotation_ref = heading
        in_contact = walking.feet_in_contact
        tasks = self.balance.tasks(terms, t, dt_qp, in_contact, icp_target, gains)
        swing_task = walking.swing_task(terms, t, dt_qp)
        if swing_task is not None:
            tasks.append(swing_task)
        points = np.concatenate([terms.contact_points[s] for s in SIDES])
        wrench = contact_wrench_matrix(points, terms.com, self._basis)
        active = self._active_masks[in_contact]
        t_tasks = time.perf_counter()
        bounds = joint_limit_acceleration_bounds(terms.q[7:], terms.v[6:], self.robot.position_lower,
                                                 self.robot.position_upper, self.config.qp)
        sol = self.qp.solve(tasks, terms.centroidal_map, terms.centroidal_drift, self._gravity, wrench, active,
                            bounds)
        t_qp = time.perf_counter()
        forces = point_forces(sol.rho, self._basis)
        # J^T f through each foot's (6, nv) Jacobian and the wrench of its four point forces
        foot_jacobians = [terms.frames[FOOT_FRAMES[s]].jacobian for s in SIDES]
        tau, base = inverse_dynamics(self.robot, self._data, terms.q, terms.v, sol.vdot, foot_jacobians,
                                     terms.foot_wrenches(forces))
        t_id = time.perf_counter()
        self.servo.set_support_ankles(in_contact)
        self.servo.set_reference(readings.joint_position, readings.joint_velocity, sol.vdot[6:], tau)
        d = self.diagnostics
        d.time_s = readings.time_s
        d.qp_solved, d.qp_iterations = sol.solved, sol.iterations
        # (ufunc reductions here: the array methods .min/.max/.sum add a Python layer around the same ones)
        d.rho_min = float(np.minimum.reduce(sol.rho[active])) if any(in_contact) else 0.0
        d.newton_euler_residual = sol.newton_euler_residual
        d.base_residual = math.sqrt(base @ base)
        ratio = np.divide(np.abs(tau, out=self._torque_ratio), self.robot.effort_limit, out=self._torque_ratio)
        d.torque_ratio_max = float(np.maximum.reduce(ratio))
        d.com = terms.com  # terms' arrays are new every QP tick and never written to
        last = self.balance.last
        d.icp, d.icp_des, d.cmp_des = last["icp"], last["icp_des"], last["cmp_des"]
        fz = forces[:, 2]
        fz_total = np.add.reduce(fz)
        d.cop = fz @ points[:, :2] / fz_total if fz_total > 1e-6 else terms.com[:2].copy()
        d.timings_s = {"estimator": t_est - t0, "kinematics": t_kin - t_est, "tasks": t_tasks - t_kin,
                       "qp_assembly": self.qp.last_assembly_s, "qp_solve": self.qp.last_solve_s,
                       "inverse_dynamics": t_id - t_qp, "total": t_id - t0}


def _read_only(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a
