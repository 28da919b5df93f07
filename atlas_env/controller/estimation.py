"""State estimation from sensor readings only.

* Orientation and angular velocity: the IMU, after drift compensation. The IMU's own orientation
  output drifts in yaw (its filter integrates a biased gyro about the vertical, which gravity cannot
  correct). A trusted foot does not turn, so its yaw is anchored when it becomes trusted and any later
  change of its estimated yaw is IMU drift: a yaw correction ``dpsi`` integrates it away
  (``yaw_correction_rate_per_s``). Gyro and accelerometer biases are learned (slow low-pass of what
  the sensors read minus what a still robot would read) while both feet are trusted and the robot is
  still.
* Pelvis position and linear velocity: the IMU and leg kinematics fused by the seed's complementary
  filter

      xd^t = a_v (xd^(t-1) + xdd_IMU dt) + (1 - a_v) xd_kin
      x^t  = a_x (x^(t-1)  + xd^t dt)    + (1 - a_x) x_kin,        a = (1 - pi f dt) / (1 + pi f dt)

  with ``x_kin``, ``xd_kin`` from the kinematics of the trusted feet, each anchored where it was when it
  became trusted. A foot is trusted after ``trust_delay_s`` of carrying at least ``trust_load_fraction``
  of the robot's weight.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..robot import GRAVITY, SIDES, SOLE_FRAMES, RobotModel
from .interfaces import EstimatedState, SensorReadings
from .footsteps import wrap_angle
from .sensor_processing import low_pass_alpha
from .trajectories import yaw_of

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@dataclass(frozen=True)
class EstimatorConfig:
    velocity_break_frequency_hz: float = 0.4261  # the reference's values
    position_break_frequency_hz: float = 11.79
    trust_load_fraction: float = 0.3
    trust_delay_s: float = 0.02
    yaw_drift_compensation: bool = True
    yaw_correction_rate_per_s: float = 2.0
    bias_learning: bool = True
    bias_break_frequency_hz: float = 0.05  # ~3 s time constant
    still_joint_velocity_radps: float = 0.05  # "still": every joint slower than this
    still_angular_velocity_radps: float = 0.02
    # While walking, the accelerometer bias is learned from the kinematic velocity: the fused velocity
    # lags a biased accelerometer by b / (2 pi f_v), and integrating (v_kin - v) into the bias removes it.
    accelerometer_bias_gain_per_s2: float = 0.5


class StateEstimator:
    """Per-tick state of the estimator; the model is static and shared."""

    def __init__(self, robot: RobotModel, dt_s: float, config: EstimatorConfig = EstimatorConfig()):
        self.robot, self.dt, self.config = robot, dt_s, config
        self._data = robot.model.createData()
        self._alpha_v = low_pass_alpha(config.velocity_break_frequency_hz, dt_s)
        self._alpha_x = low_pass_alpha(config.position_break_frequency_hz, dt_s)
        self._alpha_bias = low_pass_alpha(config.bias_break_frequency_hz, dt_s)
        self._sole_ids = [robot.frame_ids[SOLE_FRAMES[s]] for s in SIDES]
        self._weight = robot.total_mass * GRAVITY
        self._q = np.zeros(robot.nq)  # scratch: the base at the origin, corrected orientation, joints
        self._v = np.zeros(robot.nv)
        self.reset_called = False

    def reset(self, readings: SensorReadings, base_xy: np.ndarray = np.zeros(2)) -> EstimatedState:
        """Start at rest with both soles on the ground (z = 0) and the pelvis above ``base_xy``."""
        self.yaw_correction_rad = 0.0
        self.gyro_bias = np.zeros(3)
        self.accelerometer_bias = np.zeros(3)
        rel, _, rot, foot_yaw = self._feet_relative(readings)
        lowest = min(rel[0][2], rel[1][2])
        self._position = np.array([base_xy[0], base_xy[1], -lowest])
        self._velocity = np.zeros(3)
        self._anchor = [self._position + rel[i] for i in range(2)]
        self._anchor_yaw = list(foot_yaw)
        self._trusted = [True, True]
        self._previous_rotation = rot
        self._last_time = readings.time_s
        self._loaded_since = [readings.time_s - self.config.trust_delay_s] * 2
        self.reset_called = True
        return self._state(rot, np.array([self._weight / 2] * 2))

    def _feet_relative(self, readings: SensorReadings):
        """Sole positions, velocities and yaws relative to the pelvis origin (world-aligned, with the yaw
        correction), and the pelvis rotation, from one kinematics pass with the base at the origin."""
        model, data, q, v = self.robot.model, self._data, self._q, self._v
        quat = readings.imu_orientation_wxyz
        half = 0.5 * self.yaw_correction_rad
        cz, sz = math.cos(half), math.sin(half)
        w, x, y, z = quat
        # Rz(dpsi) * q_imu, stored (x, y, z, w) as Pinocchio wants it
        q[3:7] = (cz * x - sz * y, cz * y + sz * x, cz * z + sz * w, cz * w - sz * z)
        q[3:7] /= np.linalg.norm(q[3:7])
        q[7:] = readings.joint_position
        v[3:6] = readings.imu_angular_velocity - self.gyro_bias
        v[6:] = readings.joint_velocity
        pin.forwardKinematics(model, data, q, v)
        rel, vel, yaw = [], [], []
        for fid in self._sole_ids:
            placement = pin.updateFramePlacement(model, data, fid)
            rel.append(placement.translation.copy())
            yaw.append(yaw_of(placement.rotation))
            vel.append(pin.getFrameVelocity(model, data, fid, LWA).linear)
        return rel, vel, data.oMi[1].rotation.copy(), yaw

    def update(self, readings: SensorReadings) -> EstimatedState:
        if not self.reset_called:
            raise RuntimeError("StateEstimator.update before reset")
        cfg = self.config
        rel, vel, rot, foot_yaw = self._feet_relative(readings)
        load = np.maximum(readings.foot_force[:, 2], 0.0)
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
                self._trusted[i] = True
                self._anchor[i] = self._position + rel[i]  # anchor the foot where we believe it is
                self._anchor_yaw[i] = foot_yaw[i]
        if cfg.yaw_drift_compensation:
            errors = [wrap_angle(self._anchor_yaw[i] - foot_yaw[i]) for i in range(2) if self._trusted[i]]
            if errors:
                self.yaw_correction_rad += cfg.yaw_correction_rate_per_s * self.dt * sum(errors) / len(errors)
        if cfg.bias_learning and self._trusted[0] and self._trusted[1] and self._is_still(readings):
            a = self._alpha_bias
            self.gyro_bias = a * self.gyro_bias + (1 - a) * readings.imu_angular_velocity
            still_specific_force = rot.T @ np.array([0.0, 0.0, GRAVITY])
            self.accelerometer_bias = a * self.accelerometer_bias + (1 - a) * (
                readings.imu_linear_acceleration - still_specific_force)
        # The accelerometer reports the step just taken (see AtlasSimulation.ideal_readings): rotate it with
        # the orientation of that step.
        acc_world = self._previous_rotation @ (readings.imu_linear_acceleration - self.accelerometer_bias)
        self._previous_rotation = rot
        acc_world[2] -= GRAVITY
        # Integrate over the time since the last readings: none at the first tick after reset, where no
        # step has been taken yet and the accelerometer's value is not of this run.
        dt = readings.time_s - self._last_time
        self._last_time = readings.time_s
        predicted_v = self._velocity + acc_world * dt
        w0 = load[0] if self._trusted[0] else 0.0
        w1 = load[1] if self._trusted[1] else 0.0
        if w0 + w1 > 0.0:
            a0 = w0 / (w0 + w1)
            x_kin = a0 * (self._anchor[0] - rel[0]) + (1.0 - a0) * (self._anchor[1] - rel[1])
            v_kin = -(a0 * vel[0] + (1.0 - a0) * vel[1])
            self._velocity = self._alpha_v * predicted_v + (1 - self._alpha_v) * v_kin
            if cfg.bias_learning and cfg.accelerometer_bias_gain_per_s2 > 0.0:
                # world-frame velocity error -> body-frame accelerometer bias (the bias adds to a_world)
                self.accelerometer_bias -= cfg.accelerometer_bias_gain_per_s2 * dt * (
                    self._previous_rotation.T @ (v_kin - self._velocity))
            self._position = self._alpha_x * (self._position + self._velocity * dt) + (1 - self._alpha_x) * x_kin
        else:  # no trusted foot (flight, or both feet slipping): IMU dead reckoning
            self._velocity = predicted_v
            self._position = self._position + self._velocity * dt
        return self._state(rot, load)

    def _is_still(self, readings: SensorReadings) -> bool:
        cfg = self.config
        return (np.abs(readings.joint_velocity).max() < cfg.still_joint_velocity_radps
                and np.abs(readings.imu_angular_velocity - self.gyro_bias).max() < cfg.still_angular_velocity_radps)

    def _state(self, rot: np.ndarray, load: np.ndarray) -> EstimatedState:
        q = self._q.copy()  # corrected orientation and joints as set in _feet_relative
        q[0:3] = self._position
        v = self._v.copy()
        v[0:3] = rot.T @ self._velocity
        return EstimatedState(q=q, v=v, foot_trusted=(self._trusted[0], self._trusted[1]), foot_load_n=load)
