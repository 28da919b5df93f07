"""State estimation from sensor readings only: IMU for orientation and angular velocity, IMU and leg
kinematics fused for the pelvis position and linear velocity (the seed's complementary filter):

    xd^t = a_v (xd^(t-1) + xdd_IMU dt) + (1 - a_v) xd_kin
    x^t  = a_x (x^(t-1)  + xd^t dt)    + (1 - a_x) x_kin,        a = (1 - pi f dt) / (1 + pi f dt)

with ``x_kin``, ``xd_kin`` from the kinematics of the trusted (loaded, still) feet, each anchored where it
was when it became trusted. A foot is trusted after ``trust_delay_s`` of carrying at least
``trust_load_fraction`` of the robot's weight.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..robot import GRAVITY, SIDES, SOLE_FRAMES, RobotModel, quat_wxyz_to_xyzw, rotation_from_quat_wxyz
from .interfaces import EstimatedState, SensorReadings

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def complementary_alpha(break_frequency_hz: float, dt_s: float) -> float:
    """Discrete first-order filter coefficient ``(1 - pi f dt) / (1 + pi f dt)`` (bilinear transform)."""
    if break_frequency_hz < 0 or dt_s <= 0:
        raise ValueError("break frequency must be >= 0 and dt > 0")
    k = np.pi * break_frequency_hz * dt_s
    return (1.0 - k) / (1.0 + k)


@dataclass(frozen=True)
class EstimatorConfig:
    velocity_break_frequency_hz: float = 0.4261  # the reference's values
    position_break_frequency_hz: float = 11.79
    trust_load_fraction: float = 0.3
    trust_delay_s: float = 0.02


class StateEstimator:
    """Per-tick state of the estimator; the model is static and shared."""

    def __init__(self, robot: RobotModel, dt_s: float, config: EstimatorConfig = EstimatorConfig()):
        self.robot, self.dt, self.config = robot, dt_s, config
        self._data = robot.model.createData()
        self._alpha_v = complementary_alpha(config.velocity_break_frequency_hz, dt_s)
        self._alpha_x = complementary_alpha(config.position_break_frequency_hz, dt_s)
        self._sole_ids = [robot.frame_ids[SOLE_FRAMES[s]] for s in SIDES]
        self._weight = robot.total_mass * GRAVITY
        self.reset_called = False

    def reset(self, readings: SensorReadings, base_xy: np.ndarray = np.zeros(2)) -> EstimatedState:
        """Start at rest with both soles on the ground (z = 0) and the pelvis above ``base_xy``."""
        rot = rotation_from_quat_wxyz(readings.imu_orientation_wxyz)
        rel, _ = self._feet_relative(readings, rot)
        lowest = min(rel[0][2], rel[1][2])
        self._position = np.array([base_xy[0], base_xy[1], -lowest])
        self._velocity = np.zeros(3)
        self._anchor = [self._position + rel[i] for i in range(2)]
        self._trusted = [True, True]
        self._loaded_since = [readings.time_s - self.config.trust_delay_s] * 2
        self.reset_called = True
        return self._state(readings, rot, np.array([self._weight / 2] * 2))

    def _feet_relative(self, readings: SensorReadings, rot: np.ndarray):
        """Sole positions and velocities relative to the pelvis origin, world-aligned."""
        model, data = self.robot.model, self._data
        q = np.zeros(model.nq)
        q[3:7] = pin.Quaternion(rot).coeffs()
        q[7:] = readings.joint_position
        v = np.zeros(model.nv)
        v[3:6] = readings.imu_angular_velocity
        v[6:] = readings.joint_velocity
        pin.forwardKinematics(model, data, q, v)
        rel, vel = [], []
        for fid in self._sole_ids:
            pin.updateFramePlacement(model, data, fid)
            rel.append(data.oMf[fid].translation.copy())
            vel.append(pin.getFrameVelocity(model, data, fid, LWA).linear.copy())
        return rel, vel

    def update(self, readings: SensorReadings) -> EstimatedState:
        if not self.reset_called:
            raise RuntimeError("StateEstimator.update before reset")
        rot = rotation_from_quat_wxyz(readings.imu_orientation_wxyz)
        rel, vel = self._feet_relative(readings, rot)
        load = np.array([max(0.0, readings.foot_force[i][2]) for i in range(2)])
        t = readings.time_s
        for i in range(2):
            loaded = load[i] >= self.config.trust_load_fraction * self._weight
            if not loaded:
                self._loaded_since[i] = None
                self._trusted[i] = False
            elif self._loaded_since[i] is None:
                self._loaded_since[i] = t
            if loaded and not self._trusted[i] and t - self._loaded_since[i] >= self.config.trust_delay_s - 1e-9:
                self._trusted[i] = True
                self._anchor[i] = self._position + rel[i]  # anchor the foot where we believe it is
        acc_world = rot @ readings.imu_linear_acceleration + np.array([0.0, 0.0, -GRAVITY])
        predicted_v = self._velocity + acc_world * self.dt
        weights = np.array([load[i] if self._trusted[i] else 0.0 for i in range(2)])
        if weights.sum() > 0.0:
            w = weights / weights.sum()
            x_kin = sum(w[i] * (self._anchor[i] - rel[i]) for i in range(2))
            v_kin = sum(w[i] * (-vel[i]) for i in range(2))
            self._velocity = self._alpha_v * predicted_v + (1 - self._alpha_v) * v_kin
            self._position = self._alpha_x * (self._position + self._velocity * self.dt) + (1 - self._alpha_x) * x_kin
        else:  # no trusted foot (flight, or both feet slipping): IMU dead reckoning
            self._velocity = predicted_v
            self._position = self._position + self._velocity * self.dt
        return self._state(readings, rot, load)

    def _state(self, readings: SensorReadings, rot: np.ndarray, load: np.ndarray) -> EstimatedState:
        q = np.empty(self.robot.nq)
        q[0:3] = self._position
        q[3:7] = quat_wxyz_to_xyzw(readings.imu_orientation_wxyz / np.linalg.norm(readings.imu_orientation_wxyz))
        q[7:] = readings.joint_position
        v = np.empty(self.robot.nv)
        v[0:3] = rot.T @ self._velocity
        v[3:6] = readings.imu_angular_velocity
        v[6:] = readings.joint_velocity
        return EstimatedState(q=q, v=v, foot_trusted=(self._trusted[0], self._trusted[1]), foot_load_n=load)
