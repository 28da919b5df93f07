"""State estimation from sensor readings only.

* Orientation and angular velocity: the IMU, after drift compensation. The IMU's own orientation
  output drifts in yaw (its filter integrates a biased gyro about the vertical, which gravity cannot
  correct). A trusted foot does not turn, so its yaw is anchored when it becomes trusted and any later
  change of its estimated yaw is IMU drift: a yaw correction ``dpsi`` integrates it away
  (``yaw_correction_rate_per_s``). Gyro and accelerometer biases are learned (slow low-pass of what
  the sensors read minus what a still robot would read) while both feet are trusted and the robot is
  still.
* Tilt: the IMU's roll and pitch come from its own attitude filter, which integrates the biased gyro and
  pulls towards the accelerometer's gravity direction; they carry ``tau b_g`` from the gyro bias, the
  accelerometer bias over g (up to 0.01 rad at 0.1 m/s^2) and what walking's accelerations leave. The
  accelerometer cannot correct this itself: a tilt and a horizontal accelerometer bias read the same. So,
  as IHMC's estimator fuses the IMU with the kinematics, the legs give the reference: a trusted foot that
  does not rotate (world angular velocity, from the gyro and the joint rates, below
  ``tilt_flat_foot_angular_velocity_radps``) is flat on level ground (terrain tiles have level tops), so its
  sole normal, seen through the corrected IMU orientation and the joint encoders, should be vertical. A
  world-frame tilt correction ``c = (c_x, c_y, 0)`` (a rotation vector, prepended to the IMU orientation)
  integrates the normal's error ``n x e_z`` of those feet (weighted by their loads) at
  ``tilt_correction_rate_per_s``; with the tilt right, the still-robot accelerometer bias learning
  separates the bias from tilt. The encoders' errors (backlash 2 mrad, stiffness spread, quantization)
  are what the correction leaves, a few mrad.
* Pelvis position and linear velocity: the IMU and leg kinematics fused by the seed's complementary
  filter

      xd^t = a_v (xd^(t-1) + xdd_IMU dt) + (1 - a_v) xd_kin
      x^t  = a_x (x^(t-1)  + xd^t dt)    + (1 - a_x) x_kin,        a = (1 - pi f dt) / (1 + pi f dt)

  with ``x_kin``, ``xd_kin`` from the kinematics of the trusted feet, each anchored where it was when it
  became trusted. A foot is trusted after ``trust_delay_s`` of carrying at least ``trust_load_fraction``
  of the robot's weight.
* Slip: a trusted foot is assumed still. With both feet trusted, each tick their world velocities are
  predicted from the IMU-propagated base velocity and the legs' kinematics, ``v_foot = v_pred + v_sole_rel``;
  if the faster one's horizontal part exceeds ``slip_velocity_mps`` that foot is slipping: it is distrusted
  at once (no kinematic position or velocity from it, and its yaw anchor dropped) and trusted again,
  re-anchored where it then is, after ``trust_delay_s``. Meanwhile the base follows the IMU and the other
  foot instead of being dragged along by the sliding one. A lone stance foot is never distrusted (see
  ``_detect_slip``). The base velocity used is mostly the IMU's (the kinematics
  enter the fused velocity with a 0.43 Hz break frequency), so a foot sliding under a still base shows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields as dataclass_fields, replace
from types import SimpleNamespace

import numpy as np
import pinocchio as pin

from ..constants import GRAVITY_MPS2
from ..robot import SIDES, SOLE_FRAMES, RobotModel
from .interfaces import EstimatedState, SensorReadings
from .footsteps import wrap_angle
from .sensor_processing import low_pass_alpha
from .trajectories import yaw_of
from .config_io import ConfigIO

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@dataclass(frozen=True)
class EstimatorConfig(ConfigIO):
    velocity_break_frequency_hz: float = 0.4261  # the reference's values
    position_break_frequency_hz: float = 11.79
    trust_load_fraction: float = 0.3
    trust_delay_s: float = 0.02
    yaw_drift_compensation: bool = True
    yaw_correction_rate_per_s: float = 2.0
    tilt_correction: bool = True
    # 1 / time constant of the tilt correction: slow against the gait (a 1 s swing), so that one foot's
    # loaded roll-over is averaged out, fast against the IMU's tilt error, which changes over tens of seconds.
    tilt_correction_rate_per_s: float = 0.5
    # A foot rotating faster than this is rolling over its heel or toe, not flat. Well above what a still
    # foot shows through the sensors (joint velocity noise 0.02 rad/s over three pitch joints).
    tilt_flat_foot_angular_velocity_radps: float = 0.2
    bias_learning: bool = True
    bias_break_frequency_hz: float = 0.05  # ~3 s time constant
    still_joint_velocity_radps: float = 0.05  # "still": every joint slower than this
    still_angular_velocity_radps: float = 0.02
    # While walking, the accelerometer bias is learned from the kinematic velocity: the fused velocity
    # lags a biased accelerometer by b / (2 pi f_v), and integrating (v_kin - v) into the bias removes it.
    accelerometer_bias_gain_per_s2: float = 0.5
    # A stance foot faster than this (horizontal, world) is slipping. Well above what a still foot shows
    # through the sensors (joint velocity noise 0.02 rad/s over a ~1 m leg, the fused velocity's error:
    # a few cm/s), well below a slip worth the name. None: no slip detection.
    slip_velocity_mps: float | None = 0.15

    def __post_init__(self) -> None:
        v = self.slip_velocity_mps
        if v is not None and not (math.isfinite(v) and v > 0.0):
            raise ValueError(f"EstimatorConfig.slip_velocity_mps must be > 0 or None, got {v!r}")
        for name in ("tilt_correction_rate_per_s", "tilt_flat_foot_angular_velocity_radps"):
            x = getattr(self, name)
            if not (math.isfinite(x) and x > 0.0):
                raise ValueError(f"EstimatorConfig.{name} must be > 0, got {x!r}")
        if self.tilt_correction_rate_per_s * 1e-3 >= 1.0:  # one 1 kHz tick would overshoot
            raise ValueError("EstimatorConfig.tilt_correction_rate_per_s must be < 1000 /s, "
                             f"got {self.tilt_correction_rate_per_s!r}")

    def for_perfect_imu(self) -> "EstimatorConfig":
        """This configuration for a perfect IMU: it has no drift or bias to learn, and dead reckoning on it is
        exact (the leg kinematics would only add the soft contact's sinking and creep), so the filters hold
        the integrated IMU alone and the estimate equals the truth."""
        return replace(self, yaw_drift_compensation=False, tilt_correction=False, bias_learning=False,
                       velocity_break_frequency_hz=0.0, position_break_frequency_hz=0.0)


Vec3 = tuple[float, float, float]
Mat3 = tuple[Vec3, Vec3, Vec3]  # rows

# The estimator runs at 1 kHz on 3-vectors: plain float math costs ~50 ns an operation where a numpy call
# on a 3-array costs ~1 us, so its state and intermediates are tuples of floats.


def _add(a: Vec3, b: Vec3) -> Vec3:
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def _sub(a: Vec3, b: Vec3) -> Vec3:
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def _scale(s: float, a: Vec3) -> Vec3:
    return (s * a[0], s * a[1], s * a[2])


def _add_scaled(a: Vec3, b: Vec3, s: float) -> Vec3:
    """``a + b s``"""
    return (a[0] + b[0] * s, a[1] + b[1] * s, a[2] + b[2] * s)


def _blend(w: float, a: Vec3, b: Vec3) -> Vec3:
    """``w a + (1 - w) b``: the low-pass and complementary filters' weighting."""
    u = 1.0 - w
    return (w * a[0] + u * b[0], w * a[1] + u * b[1], w * a[2] + u * b[2])


def _mat_vec(r: Mat3, x: Vec3) -> Vec3:
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = r
    x0, x1, x2 = x
    return (r00 * x0 + r01 * x1 + r02 * x2, r10 * x0 + r11 * x1 + r12 * x2, r20 * x0 + r21 * x1 + r22 * x2)


def _mat_t_vec(r: Mat3, x: Vec3) -> Vec3:
    """``r.T @ x``"""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = r
    x0, x1, x2 = x
    return (r00 * x0 + r10 * x1 + r20 * x2, r01 * x0 + r11 * x1 + r21 * x2, r02 * x0 + r12 * x1 + r22 * x2)


def _rotation_of_quat_xyzw(x: float, y: float, z: float, w: float) -> Mat3:
    """The rotation matrix of a unit quaternion, in Eigen's operation order (so it equals Pinocchio's)."""
    tx, ty, tz = 2.0 * x, 2.0 * y, 2.0 * z
    twx, twy, twz = tx * w, ty * w, tz * w
    txx, txy, txz = tx * x, ty * x, tz * x
    tyy, tyz, tzz = ty * y, tz * y, tz * z
    return ((1.0 - (tyy + tzz), txy - twz, txz + twy),
            (txy + twz, 1.0 - (txx + tzz), tyz - twx),
            (txz - twy, tyz + twx, 1.0 - (txx + tyy)))


class StateEstimator:
    """Per-tick state of the estimator; the model is static and shared.

    :meth:`advance` runs the filter once per tick; :meth:`state` packages its result as an
    :class:`EstimatedState` (the controller asks for it only when something uses it); :meth:`update` is both.
    """

    def __init__(self, robot: RobotModel, dt_s: float, config: EstimatorConfig = EstimatorConfig()):
        self.robot, self.dt, self.config = robot, dt_s, config
        self._data = robot.model.createData()
        self._alpha_v = low_pass_alpha(config.velocity_break_frequency_hz, dt_s)
        self._alpha_x = low_pass_alpha(config.position_break_frequency_hz, dt_s)
        self._alpha_bias = low_pass_alpha(config.bias_break_frequency_hz, dt_s)
        # With both break frequencies 0 (make_run's configuration for a perfect IMU) the filter weights the
        # kinematics by 0: it is IMU dead reckoning. Unless the yaw compensation or the accelerometer bias
        # learning need them, the feet's kinematics are then computed only to anchor a newly trusted foot.
        self._kinematics_every_tick = (
            self._alpha_v != 1.0 or self._alpha_x != 1.0 or config.yaw_drift_compensation or config.tilt_correction
            or (config.bias_learning and config.accelerometer_bias_gain_per_s2 > 0.0))
        self._sole_ids = [robot.frame_ids[SOLE_FRAMES[s]] for s in SIDES]
        self._weight = robot.total_mass * GRAVITY_MPS2
        self._q = np.zeros(robot.nq)  # scratch: the base at the origin, corrected orientation, joints
        self._v = np.zeros(robot.nv)
        self.reset_called = False

    def reset(self, readings: SensorReadings, base_xy: np.ndarray = np.zeros(2)) -> EstimatedState:
        """Start at rest with both soles on the ground (z = 0) and the pelvis above ``base_xy``."""
        self.yaw_correction_rad = 0.0
        self.tilt_correction_rad: tuple[float, float] = (0.0, 0.0)  # (c_x, c_y) of the world-frame rotation vector
        self.gyro_bias: Vec3 = (0.0, 0.0, 0.0)
        self.accelerometer_bias: Vec3 = (0.0, 0.0, 0.0)
        rot = self._set_configuration(readings)
        rel, _, foot_yaw, _, _ = self._feet_relative()
        lowest = min(rel[0][2], rel[1][2])
        self._position: Vec3 = (float(base_xy[0]), float(base_xy[1]), -lowest)
        self._velocity: Vec3 = (0.0, 0.0, 0.0)
        self._anchor = [_add(self._position, rel[i]) for i in range(2)]
        self._anchor_yaw = list(foot_yaw)
        self._trusted = [True, True]
        self._rotation = self._previous_rotation = rot
        self._load = (self._weight / 2, self._weight / 2)
        self._last_time = readings.time_s
        self._loaded_since = [readings.time_s - self.config.trust_delay_s] * 2
        self.slipping = [False, False]
        self.slip_detections = 0
        self.reset_called = True
        return self.state()

    def _set_configuration(self, readings: SensorReadings) -> Mat3:
        """Fill the scratch configuration and velocity (the base at the origin, the IMU orientation with the
        yaw correction, the joints) and return the pelvis rotation."""
        q, v = self._q, self._v
        w, x, y, z = readings.imu_orientation_wxyz.tolist()
        half = 0.5 * self.yaw_correction_rad
        cz, sz = math.cos(half), math.sin(half)
        # Rz(dpsi) * q_imu, stored (x, y, z, w) as Pinocchio wants it
        x, y, z, w = (cz * x - sz * y, cz * y + sz * x, cz * z + sz * w, cz * w - sz * z)
        cx, cy = self.tilt_correction_rad
        angle = math.sqrt(cx * cx + cy * cy)
        if angle > 0.0:  # Exp((c_x, c_y, 0)) * q, the quaternion (u sin(a/2), cos(a/2)) with u = (ux, uy, 0)
            s = math.sin(0.5 * angle) / angle
            ux, uy, c = cx * s, cy * s, math.cos(0.5 * angle)
            x, y, z, w = (c * x + ux * w + uy * z, c * y + uy * w - ux * z,
                          c * z + ux * y - uy * x, c * w - ux * x - uy * y)
        norm = math.sqrt(x * x + y * y + z * z + w * w)
        x, y, z, w = x / norm, y / norm, z / norm, w / norm
        q[3:7] = (x, y, z, w)
        q[7:] = readings.joint_position
        gyro, bias = readings.imu_angular_velocity.tolist(), self.gyro_bias
        v[3:6] = (gyro[0] - bias[0], gyro[1] - bias[1], gyro[2] - bias[2])
        v[6:] = readings.joint_velocity
        return _rotation_of_quat_xyzw(x, y, z, w)

    def _feet_relative(self) -> tuple[list[Vec3], list[Vec3], list[float], list[Vec3], list[float]]:
        """Sole positions, velocities, yaws, normals (z axes) and angular speeds (world, with the gyro),
        relative to the pelvis origin (world-aligned, with the yaw and tilt corrections), from one kinematics
        pass on the scratch configuration."""
        model, data = self.robot.model, self._data
        pin.forwardKinematics(model, data, self._q, self._v)
        rel, vel, yaw, normal, spin = [], [], [], [], []
        for fid in self._sole_ids:
            m = pin.updateFramePlacement(model, data, fid).homogeneous.tolist()  # one conversion for all
            rel.append((m[0][3], m[1][3], m[2][3]))
            yaw.append(yaw_of(m))
            normal.append((m[0][2], m[1][2], m[2][2]))
            twist = pin.getFrameVelocity(model, data, fid, LWA)
            vel.append(tuple(twist.linear.tolist()))
            wx, wy, wz = twist.angular.tolist()
            spin.append(math.sqrt(wx * wx + wy * wy + wz * wz))
        return rel, vel, yaw, normal, spin

    def update(self, readings: SensorReadings) -> EstimatedState:
        self.advance(readings)
        return self.state()

    def advance(self, readings: SensorReadings) -> None:
        if not self.reset_called:
            raise RuntimeError("StateEstimator.update before reset")
        cfg = self.config
        rot = self._set_configuration(readings)
        feet = self._feet_relative() if self._kinematics_every_tick else None
        force_z = readings.foot_force[:, 2].tolist()
        load = (max(force_z[0], 0.0), max(force_z[1], 0.0))
        t = readings.time_s
        threshold = cfg.trust_load_fraction * self._weight
        for i in range(2):
            if load[i] < threshold:
                self._loaded_since[i] = None
                self._trusted[i] = False
                continue
            if self._loaded_since[i] is None:
                self._loaded_since[i] = t
            if not self._trusted[i] and t - self._loaded_since[i] >= cfg.trust_delay_s - 1e-9:
                feet = feet or self._feet_relative()
                rel, foot_yaw = feet[0], feet[2]
                self._trusted[i] = True
                self._anchor[i] = _add(self._position, rel[i])  # anchor the foot where we believe it is
                self._anchor_yaw[i] = foot_yaw[i]
        if cfg.yaw_drift_compensation:
            foot_yaw = feet[2]
            errors = [wrap_angle(self._anchor_yaw[i] - foot_yaw[i]) for i in range(2) if self._trusted[i]]
            if errors:
                self.yaw_correction_rad += cfg.yaw_correction_rate_per_s * self.dt * sum(errors) / len(errors)
        if cfg.tilt_correction:
            self._correct_tilt(feet[3], feet[4], load)
        acc = tuple(readings.imu_linear_acceleration.tolist())
        if cfg.bias_learning and self._trusted[0] and self._trusted[1] and self._is_still(readings):
            a = self._alpha_bias
            self.gyro_bias = _blend(a, self.gyro_bias, tuple(readings.imu_angular_velocity.tolist()))
            still_specific_force = _scale(GRAVITY_MPS2, rot[2])  # rot.T @ (0, 0, g)
            self.accelerometer_bias = _blend(a, self.accelerometer_bias, _sub(acc, still_specific_force))
        # The accelerometer reports the step just taken (see AtlasSimulation.ideal_readings): rotate it with
        # the orientation of that step.
        ax, ay, az = _mat_vec(self._previous_rotation, _sub(acc, self.accelerometer_bias))
        self._rotation = self._previous_rotation = rot
        self._load = load
        acc_world = (ax, ay, az - GRAVITY_MPS2)
        # Integrate over the time since the last readings: none at the first tick after reset, where no
        # step has been taken yet and the accelerometer's value is not of this run.
        dt = readings.time_s - self._last_time
        self._last_time = readings.time_s
        predicted_v = _add_scaled(self._velocity, acc_world, dt)
        if cfg.slip_velocity_mps is not None and self._kinematics_every_tick:  # (no kinematics: nothing to distrust)
            self._detect_slip(predicted_v, feet[1], t)
        w0 = load[0] if self._trusted[0] else 0.0
        w1 = load[1] if self._trusted[1] else 0.0
        if w0 + w1 > 0.0 and self._kinematics_every_tick:
            rel, vel = feet[0], feet[1]
            a0 = w0 / (w0 + w1)  # the feet weighted by their loads
            x_kin = _blend(a0, _sub(self._anchor[0], rel[0]), _sub(self._anchor[1], rel[1]))
            v_kin = _scale(-1.0, _blend(a0, vel[0], vel[1]))
            self._velocity = _blend(self._alpha_v, predicted_v, v_kin)
            if cfg.bias_learning and cfg.accelerometer_bias_gain_per_s2 > 0.0:
                # world-frame velocity error -> body-frame accelerometer bias (the bias adds to a_world)
                error = _mat_t_vec(rot, _sub(v_kin, self._velocity))
                self.accelerometer_bias = _sub(self.accelerometer_bias,
                                               _scale(cfg.accelerometer_bias_gain_per_s2 * dt, error))
            self._position = _blend(self._alpha_x, _add_scaled(self._position, self._velocity, dt), x_kin)
        else:  # no trusted foot (flight, or both feet slipping), or no kinematics in the filter: dead reckoning
            self._velocity = predicted_v
            self._position = _add_scaled(self._position, self._velocity, dt)

    def _correct_tilt(self, sole_normal: list[Vec3], sole_spin_radps: list[float], load: tuple[float, float]) -> None:
        """Turn the tilt correction towards making the flat trusted feet's sole normals vertical."""
        cfg = self.config
        ex = ey = total = 0.0
        for i in range(2):
            if self._trusted[i] and sole_spin_radps[i] < cfg.tilt_flat_foot_angular_velocity_radps:
                nx, ny, _ = sole_normal[i]
                ex, ey, total = ex + load[i] * ny, ey - load[i] * nx, total + load[i]  # n x e_z = (n_y, -n_x, 0)
        if total > 0.0:
            gain = cfg.tilt_correction_rate_per_s * self.dt / total
            cx, cy = self.tilt_correction_rad
            self.tilt_correction_rad = (cx + gain * ex, cy + gain * ey)

    def _detect_slip(self, base_velocity: Vec3, sole_velocity_rel: list[Vec3], time_s: float) -> None:
        """Distrust the faster of two trusted feet if its predicted world velocity says it is sliding.

        Only with both feet trusted: the other foot keeps correcting the base velocity the test relies on.
        With one trusted foot there is no second witness, and distrusting it would leave the velocity to
        the IMU alone, whose error would then flag the foot again: a loop that made walks fall.
        """
        self.slipping = [False, False]
        if not (self._trusted[0] and self._trusted[1]):
            return
        limit = self.config.slip_velocity_mps
        speed2 = []
        for i in range(2):
            vx = base_velocity[0] + sole_velocity_rel[i][0]
            vy = base_velocity[1] + sole_velocity_rel[i][1]
            speed2.append(vx * vx + vy * vy)
        i = 0 if speed2[0] >= speed2[1] else 1
        if speed2[i] > limit * limit:
            self.slipping[i] = True
            self.slip_detections += 1
            self._trusted[i] = False
            self._loaded_since[i] = time_s  # trusted again (and re-anchored) after the trust delay

    def _is_still(self, readings: SensorReadings) -> bool:
        cfg = self.config
        qd = readings.joint_velocity
        limit = cfg.still_joint_velocity_radps
        # max |qd| >= limit, without an |qd| temporary (and the ufuncs' reduce: the methods add a Python layer)
        if np.maximum.reduce(qd) >= limit or np.minimum.reduce(qd) <= -limit:
            return False
        (gx, gy, gz), (bx, by, bz) = readings.imu_angular_velocity.tolist(), self.gyro_bias
        return max(abs(gx - bx), abs(gy - by), abs(gz - bz)) < cfg.still_angular_velocity_radps

    def state(self) -> EstimatedState:
        """The estimate after the last :meth:`reset` or :meth:`advance`."""
        q = self._q.copy()  # corrected orientation and joints as set in _set_configuration
        q[0:3] = self._position
        v = self._v.copy()
        v[0:3] = _mat_t_vec(self._rotation, self._velocity)
        return EstimatedState(q, v, (self._trusted[0], self._trusted[1]), np.array(self._load))


class CompiledStateEstimator:
    """:class:`StateEstimator`'s tick in the compiled core (``atlas_env.controller._core.StateEstimatorCore``):
    the same filter, operation for operation, over the core's own copy of the model (its MJCF), so the same
    estimate to rounding (``tests/test_core_estimator.py``). The configuration stays Python's: the core is
    given :class:`EstimatorConfig`'s fields and the filter weights derived from them. Its inputs are checked at
    the boundary (a NaN or a wrong size: ValueError naming the reading)."""

    def __init__(self, robot: RobotModel, dt_s: float, config: EstimatorConfig = EstimatorConfig()):
        from ._core import StateEstimatorCore  # the compiled module: built by the package's install

        self.robot, self.dt, self.config = robot, dt_s, config
        self._core = StateEstimatorCore(str(robot.mjcf_path), [SOLE_FRAMES[s] for s in SIDES], dt_s, GRAVITY_MPS2,
                                        robot.total_mass, _core_settings(config, dt_s))
        if self._core.nq != robot.nq or self._core.nv != robot.nv:
            raise ValueError("the compiled estimator's model does not match the robot model (nq, nv)")

    @property
    def reset_called(self) -> bool:
        return self._core.is_reset

    def reset(self, readings: SensorReadings, base_xy: np.ndarray = np.zeros(2)) -> EstimatedState:
        r = readings
        self._core.reset(r.time_s, r.imu_orientation_wxyz, r.imu_angular_velocity, r.imu_linear_acceleration,
                         r.joint_position, r.joint_velocity, r.foot_force, base_xy)
        return self.state()

    def update(self, readings: SensorReadings) -> EstimatedState:
        self.advance(readings)
        return self.state()

    def advance(self, readings: SensorReadings) -> None:
        r = readings
        self._core.advance(r.time_s, r.imu_orientation_wxyz, r.imu_angular_velocity, r.imu_linear_acceleration,
                           r.joint_position, r.joint_velocity, r.foot_force)

    def state(self) -> EstimatedState:
        q, v, trusted, load = self._core.state()
        return EstimatedState(q, v, trusted, np.array(load))

    # The filter's state, as StateEstimator's attributes.
    yaw_correction_rad = property(lambda self: self._core.yaw_correction_rad)
    tilt_correction_rad = property(lambda self: self._core.tilt_correction_rad)
    gyro_bias = property(lambda self: self._core.gyro_bias)
    accelerometer_bias = property(lambda self: self._core.accelerometer_bias)
    slip_detections = property(lambda self: self._core.slip_detections)
    slipping = property(lambda self: list(self._core.slipping))


def _core_settings(config: EstimatorConfig, dt_s: float) -> SimpleNamespace:
    """What the compiled estimator reads: the configuration's fields and the weights the reference derives."""
    fields = {f.name: getattr(config, f.name) for f in dataclass_fields(config)}
    slip = fields.pop("slip_velocity_mps")
    for name in ("velocity_break_frequency_hz", "position_break_frequency_hz", "bias_break_frequency_hz"):
        fields.pop(name)
    return SimpleNamespace(
        **fields, velocity_alpha=low_pass_alpha(config.velocity_break_frequency_hz, dt_s),
        position_alpha=low_pass_alpha(config.position_break_frequency_hz, dt_s),
        bias_alpha=low_pass_alpha(config.bias_break_frequency_hz, dt_s),
        slip_detection=slip is not None, slip_velocity_mps=1.0 if slip is None else float(slip))


def make_state_estimator(core: str, robot: RobotModel, dt_s: float, config: EstimatorConfig = EstimatorConfig()):
    """The state estimator of the controller ``core`` ("compiled": :class:`CompiledStateEstimator`; "python":
    the reference :class:`StateEstimator`)."""
    return CompiledStateEstimator(robot, dt_s, config) if core == "compiled" else StateEstimator(robot, dt_s, config)
