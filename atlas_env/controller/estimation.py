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

from ..robot import GRAVITY, SIDES, SOLE_FRAMES, RobotModel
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
        self._q = np.zeros(robot.nq)  # scratch: the base at the origin, IMU orientation, joints
        self._v = np.zeros(robot.nv)
        self.reset_called = False

    def reset(self, readings: SensorReadings, base_xy: np.ndarray = np.zeros(2)) -> EstimatedState:
        """Start at rest with both soles on the ground (z = 0) and the pelvis above ``base_xy``."""
        rel, _, rot = self._feet_relative(readings)
        lowest = min(rel[0][2], rel[1][2])
        self._position = np.array([base_xy[0], base_xy[1], -lowest])
        self._velocity = np.zeros(3)
        self._anchor = [self._position + rel[i] for i in range(2)]
        self._trusted = [True, True]
        self._loaded_since = [readings.time_s - self.config.trust_delay_s] * 2
        self.reset_called = True
        return self._state(readings, rot, np.array([self._weight / 2] * 2))

    def _feet_relative(self, readings: SensorReadings):
        """Sole positions and velocities relative to the pelvis origin (world-aligned), and the
        pelvis rotation, from one kinematics pass with the base at the origin."""
        model, data, q, v = self.robot.model, self._data, self._q, self._v
        quat = readings.imu_orientation_wxyz
        q[3:6], q[6] = quat[1:4], quat[0]
        q[3:7] /= np.linalg.norm(q[3:7])
        q[7:] = readings.joint_position
        v[3:6] = readings.imu_angular_velocity
        v[6:] = readings.joint_velocity
        pin.forwardKinematics(model, data, q, v)
        rel, vel = [], []
        for fid in self._sole_ids:
            rel.append(pin.updateFramePlacement(model, data, fid).translation.copy())
            vel.append(pin.getFrameVelocity(model, data, fid, LWA).linear)
        return rel, vel, data.oMi[1].rotation.copy()

    def update(self, readings: SensorReadings) -> EstimatedState:
        if not self.reset_called:
            raise RuntimeError("StateEstimator.update before reset")
        rel, vel, rot = self._feet_relative(readings)
        load = np.maximum(readings.foot_force[:, 2], 0.0)
        t, cfg = readings.time_s, self.config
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
        acc_world = rot @ readings.imu_linear_acceleration
        acc_world[2] -= GRAVITY
        predicted_v = self._velocity + acc_world * self.dt
        w0 = load[0] if self._trusted[0] else 0.0
        w1 = load[1] if self._trusted[1] else 0.0
        if w0 + w1 > 0.0:
            a0 = w0 / (w0 + w1)
            x_kin = a0 * (self._anchor[0] - rel[0]) + (1.0 - a0) * (self._anchor[1] - rel[1])
            v_kin = -(a0 * vel[0] + (1.0 - a0) * vel[1])
            self._velocity = self._alpha_v * predicted_v + (1 - self._alpha_v) * v_kin
            self._position = self._alpha_x * (self._position + self._velocity * self.dt) + (1 - self._alpha_x) * x_kin
        else:  # no trusted foot (flight, or both feet slipping): IMU dead reckoning
            self._velocity = predicted_v
            self._position = self._position + self._velocity * self.dt
        return self._state(readings, rot, load)

    def _state(self, readings: SensorReadings, rot: np.ndarray, load: np.ndarray) -> EstimatedState:
        q = self._q.copy()  # orientation and joints as read in _feet_relative
        q[0:3] = self._position
        v = self._v.copy()
        v[0:3] = rot.T @ self._velocity
        return EstimatedState(q=q, v=v, foot_trusted=(self._trusted[0], self._trusted[1]), foot_load_n=load)
