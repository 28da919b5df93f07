"""What crosses the boundary between the robot (simulated or real) and the controller.

The controller sees :class:`SensorReadings` only (what Atlas's sensors give), never simulator state.
"""

from __future__ import annotations

from dataclasses import dataclass

import math

import numpy as np


@dataclass(frozen=True)
class SensorReadings:
    time_s: float
    joint_position: np.ndarray  # (30,) rad, encoders
    joint_velocity: np.ndarray  # (30,) rad/s
    joint_torque: np.ndarray  # (30,) N m, measured actuator torque
    imu_orientation_wxyz: np.ndarray  # (4,) pelvis IMU orientation in its (drifting) world frame
    imu_angular_velocity: np.ndarray  # (3,) rad/s, gyro, IMU frame
    imu_linear_acceleration: np.ndarray  # (3,) m/s^2, accelerometer specific force, IMU frame
    foot_force: np.ndarray  # (2, 3) N, ankle force-torque sensors (l, r), force on the foot, foot frame
    foot_torque: np.ndarray  # (2, 3) N m

    _FIELDS = ("joint_position", "joint_velocity", "joint_torque", "imu_orientation_wxyz",
               "imu_angular_velocity", "imu_linear_acceleration", "foot_force", "foot_torque")

    ARRAY_SIZE = 113  # as_array's length: time, 3 x 30 joint values, 4 + 3 + 3 IMU values, 2 x (2, 3) foot wrenches

    def as_array(self) -> np.ndarray:
        """The readings as one float64 array: ``time_s``, then the fields in ``_FIELDS`` order, flattened
        row-major (the layout compiled code takes them in: src/common/controller_tick_api.hpp)."""
        return np.concatenate([[self.time_s]] + [getattr(self, f) for f in self._FIELDS], axis=None).astype(float)

    @classmethod
    def from_array(cls, values: np.ndarray, copy: bool = True) -> "SensorReadings":
        """:meth:`as_array`'s inverse: copies, or with ``copy=False`` views ``values`` (a float64 array the
        caller gives away)."""
        v = np.array(values, dtype=float, copy=True if copy else None)
        if v.shape != (cls.ARRAY_SIZE,):
            raise ValueError(f"readings array must have shape ({cls.ARRAY_SIZE},), got {v.shape}")
        return cls(float(v[0]), v[1:31], v[31:61], v[61:91], v[91:95], v[95:98], v[98:101], v[101:107].reshape(2, 3),
                   v[107:113].reshape(2, 3))

    def replaced(self, **changes: np.ndarray) -> "SensorReadings":
        """A copy with some fields changed: ``dataclasses.replace`` without its per-call introspection
        (effects and sensor processing do this at 1 kHz; there is no ``__post_init__`` to skip)."""
        if not changes.keys() <= _FIELD_SET:
            raise TypeError(f"SensorReadings has no field(s) {sorted(changes.keys() - _FIELD_SET)}")
        new = object.__new__(SensorReadings)
        new.__dict__.update(self.__dict__, **changes)
        return new

    def validate(self) -> None:
        # A sum is NaN or inf when any element is. This runs at 1 kHz: one concatenation and one sum of
        # all fields (cheaper than a sum per field), and the field by field search only on failure.
        values = (  # in _FIELDS order
            self.joint_position, self.joint_velocity, self.joint_torque, self.imu_orientation_wxyz,
            self.imu_angular_velocity, self.imu_linear_acceleration, self.foot_force, self.foot_torque)
        if math.isfinite(np.add.reduce(np.concatenate(values, axis=None))):
            return
        for name, value in zip(self._FIELDS, values):  # (all finite: only the sum overflowed)
            if not np.isfinite(value).all():
                raise ValueError(f"sensor reading {name} is not finite")


_FIELD_SET = frozenset(("time_s",) + SensorReadings._FIELDS)


@dataclass(frozen=True)
class EstimatedState:
    """The controller's belief of the robot state, in Pinocchio's convention (body-frame base velocity)."""

    q: np.ndarray  # (37,)
    v: np.ndarray  # (36,)
    foot_trusted: tuple[bool, bool]  # (l, r) feet used as kinematic anchors
    foot_load_n: np.ndarray  # (2,) vertical load measured on each foot


@dataclass(frozen=True)
class ActuatorCommand:
    torque: np.ndarray  # (30,) N m, within the effort limits, always finite
