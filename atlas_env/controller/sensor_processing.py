"""Sensor processing: the seed's filters between the raw :class:`SensorReadings` and the state estimator.

* Noise: first-order low-pass filters ``y^t = alpha y^(t-1) + (1 - alpha) x^t`` with the reference's
  coefficient ``alpha = (1 - pi f dt) / (1 + pi f dt)`` (the same one as the estimator's complementary filter).
* Link elasticity: the encoders sit on the actuator side of an elastic transmission, so the link angle is
  ``q_proc = q_raw + tau / k`` with the measured joint torque ``tau`` and the stiffness ``k``.
* Backlash: ``qd_proc^t = alpha qd_proc^(t-1) + (1 - alpha) qd_raw^t eta``, ``eta = (t - t0) / Dt`` while
  ``t - t0 < Dt``, else 1, and ``t0 = t`` whenever ``qd_proc`` crosses zero: after each reversal the velocity
  is faded in over ``Dt``, which hides the jump the play in the gears puts on the encoder velocity.

Controller code: this module never imports MuJoCo and sees only ``SensorReadings``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..constants import JOINT_NAMES, joint_group
from .interfaces import SensorReadings
from .config_io import ConfigIO

@dataclass(frozen=True)
class JointGroupValues(ConfigIO):
    """One value per joint group, expanded to the 30 joints in :data:`JOINT_NAMES` order by :meth:`per_joint`."""

    legs_back: float
    arms: float
    wrists_neck: float

    def per_joint(self) -> np.ndarray:
        return np.array([getattr(self, joint_group(n)) for n in JOINT_NAMES], dtype=float)

    def values(self) -> tuple[float, float, float]:
        return (self.legs_back, self.arms, self.wrists_neck)


# Transmission stiffness of Atlas's joints as simulated by default (envs/effects.py uses the same numbers,
# so the controller's compensation matches the simulated robot unless a run says otherwise).
DEFAULT_JOINT_STIFFNESS_NM_PER_RAD = JointGroupValues(legs_back=2.0e4, arms=5.0e3, wrists_neck=1.0e3)


def low_pass_alpha(break_frequency_hz: float, dt_s: float) -> float:
    """``(1 - pi f dt) / (1 + pi f dt)``: weight of the previous output of a first-order low-pass.

    ``f = 0`` freezes the output (alpha 1). Frequencies above ``1 / (pi dt)`` would make alpha negative (an
    oscillating filter), so they are refused.
    """
    if not (math.isfinite(break_frequency_hz) and break_frequency_hz >= 0.0):
        raise ValueError(f"break frequency must be finite and >= 0 Hz, got {break_frequency_hz}")
    if not (math.isfinite(dt_s) and dt_s > 0.0):
        raise ValueError(f"dt must be finite and > 0 s, got {dt_s}")
    k = math.pi * break_frequency_hz * dt_s
    if k > 1.0:
        raise ValueError(f"break frequency {break_frequency_hz} Hz is above 1/(pi dt) = {1 / (np.pi * dt_s):.1f} Hz")
    return float((1.0 - k) / (1.0 + k))


class LowPassFilter:
    """First-order low-pass ``y^t = alpha y^(t-1) + (1 - alpha) x^t``, one state per channel.

    The first sample after a reset initializes the state (no start-up transient from zero).
    """

    def __init__(self, break_frequency_hz: float):
        if not (np.isfinite(break_frequency_hz) and break_frequency_hz >= 0.0):
            raise ValueError(f"break frequency must be finite and >= 0 Hz, got {break_frequency_hz}")
        self.break_frequency_hz = float(break_frequency_hz)
        self._state: np.ndarray | None = None

    def reset(self) -> None:
        self._state = None

    def __call__(self, x: np.ndarray, dt_s: float) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if self._state is None:
            self._state = x.copy()
        else:
            alpha = low_pass_alpha(self.break_frequency_hz, dt_s)
            self._state = alpha * self._state + (1.0 - alpha) * x
        return self._state.copy()


def elasticity_compensation(q_raw: np.ndarray, tau: np.ndarray, stiffness: np.ndarray) -> np.ndarray:
    """``q_raw + tau / k``: the link angle from an actuator-side encoder and the measured torque."""
    return np.asarray(q_raw, dtype=float) + np.asarray(tau, dtype=float) / np.asarray(stiffness, dtype=float)


class BacklashFilter:
    """The seed's backlash filter, vectorized over joints (see the module docstring for the formula).

    ``alpha`` is the low-pass weight of the previous output (``alpha = 0``: no low-pass); ``window_s`` is
    ``Dt`` (0: ``eta = 1`` always). Before the first zero crossing ``t0 = -inf``, so ``eta = 1``. A crossing
    is a change of ``sign(qd_proc)`` between ticks (leaving or reaching exactly zero counts).
    """

    def __init__(self, alpha: float, window_s: float, n: int = len(JOINT_NAMES)):
        if not (0.0 <= alpha < 1.0):
            raise ValueError(f"backlash alpha must be in [0, 1), got {alpha}")
        if not (np.isfinite(window_s) and window_s >= 0.0):
            raise ValueError(f"backlash window must be finite and >= 0 s, got {window_s}")
        self.alpha, self.window_s, self.n = float(alpha), float(window_s), n
        self.reset()

    def reset(self) -> None:
        self._qd = np.zeros(self.n)
        self._t0 = np.full(self.n, -np.inf)

    def eta(self, t: float) -> np.ndarray:
        if self.window_s == 0.0:
            return np.ones(self.n)
        return np.minimum((t - self._t0) / self.window_s, 1.0)

    def __call__(self, qd_raw: np.ndarray, t: float) -> np.ndarray:
        qd = self.alpha * self._qd + (1.0 - self.alpha) * np.asarray(qd_raw, dtype=float) * self.eta(t)
        np.copyto(self._t0, t, where=np.sign(qd) != np.sign(self._qd))  # a zero crossing restarts the fade-in
        self._qd = qd
        return qd.copy()


@dataclass(frozen=True)
class SensorProcessingConfig(ConfigIO):
    """What the controller does to the raw readings. ``None`` switches a stage off.

    Defaults: elasticity compensated with the simulated default stiffness; joint velocity through the
    backlash filter whose alpha is that of a 100 Hz low-pass (at 1 kHz alpha = 0.52: noise std roughly
    halved for 1.6 ms of lag, small next to the 4 ms QP period) and a 10 ms fade-in after reversals (about
    the time the simulated 2 mrad play takes to close at 0.2 rad/s); joint position and IMU signals
    unfiltered (the estimator's complementary filter already low-passes the accelerometer, and lag on the
    gyro or the encoders would cost the balance loops more than their noise does).
    """

    stiffness_nm_per_rad: JointGroupValues | None = DEFAULT_JOINT_STIFFNESS_NM_PER_RAD
    joint_velocity_break_frequency_hz: float | None = 100.0  # sets the backlash filter's alpha
    backlash_window_s: float = 0.01  # Dt of the seed's filter
    joint_position_break_frequency_hz: float | None = None
    gyro_break_frequency_hz: float | None = None
    accelerometer_break_frequency_hz: float | None = None

    def __post_init__(self) -> None:
        if self.stiffness_nm_per_rad is not None and not all(
                np.isfinite(k) and k > 0 for k in self.stiffness_nm_per_rad.values()):
            raise ValueError(f"joint stiffness must be finite and > 0 N m/rad, got {self.stiffness_nm_per_rad}")
        for name in ("joint_velocity_break_frequency_hz", "joint_position_break_frequency_hz",
                     "gyro_break_frequency_hz", "accelerometer_break_frequency_hz"):
            f = getattr(self, name)
            if f is not None and not (np.isfinite(f) and f > 0):
                raise ValueError(f"{name} must be > 0 Hz or None, got {f}")
        if not (np.isfinite(self.backlash_window_s) and self.backlash_window_s >= 0):
            raise ValueError(f"backlash_window_s must be >= 0 s, got {self.backlash_window_s}")

    @classmethod
    def disabled(cls) -> "SensorProcessingConfig":
        """Every stage off: :meth:`SensorProcessor.process` returns its input."""
        return cls(stiffness_nm_per_rad=None, joint_velocity_break_frequency_hz=None, backlash_window_s=0.0,
                   joint_position_break_frequency_hz=None, gyro_break_frequency_hz=None,
                   accelerometer_break_frequency_hz=None)

    @property
    def uses_backlash_filter(self) -> bool:
        """The backlash filter runs when it low-passes the joint velocity or fades it in after reversals."""
        return not (self.joint_velocity_break_frequency_hz is None and self.backlash_window_s == 0.0)

    @property
    def is_disabled(self) -> bool:
        return self == SensorProcessingConfig.disabled()


class SensorProcessor:
    """Per-episode filter state; :meth:`process` once per tick, in time order."""

    def __init__(self, config: SensorProcessingConfig = SensorProcessingConfig()):
        self.config = config
        self._disabled = config.is_disabled
        self._stiffness = (config.stiffness_nm_per_rad.per_joint()
                           if config.stiffness_nm_per_rad is not None else None)
        self._position_lp = _optional_low_pass(config.joint_position_break_frequency_hz)
        self._gyro_lp = _optional_low_pass(config.gyro_break_frequency_hz)
        self._acc_lp = _optional_low_pass(config.accelerometer_break_frequency_hz)
        self._backlash = BacklashFilter(0.0, config.backlash_window_s) if config.uses_backlash_filter else None
        self.reset()

    def reset(self) -> None:
        for f in (self._position_lp, self._gyro_lp, self._acc_lp, self._backlash):
            if f is not None:
                f.reset()

    def process(self, readings: SensorReadings, dt_s: float) -> SensorReadings:
        if self._disabled:
            return readings
        q = readings.joint_position
        if self._stiffness is not None:
            q = elasticity_compensation(q, readings.joint_torque, self._stiffness)
        if self._position_lp is not None:
            q = self._position_lp(q, dt_s)
        qd = readings.joint_velocity
        if self._backlash is not None:
            f = self.config.joint_velocity_break_frequency_hz
            self._backlash.alpha = 0.0 if f is None else low_pass_alpha(f, dt_s)  # alpha follows the tick period
            qd = self._backlash(qd, readings.time_s)
        gyro, acc = readings.imu_angular_velocity, readings.imu_linear_acceleration
        if self._gyro_lp is not None:
            gyro = self._gyro_lp(gyro, dt_s)
        if self._acc_lp is not None:
            acc = self._acc_lp(acc, dt_s)
        return readings.replaced(joint_position=q, joint_velocity=qd, imu_angular_velocity=gyro,
                                 imu_linear_acceleration=acc)


def _optional_low_pass(break_frequency_hz: float | None) -> LowPassFilter | None:
    return None if break_frequency_hz is None else LowPassFilter(break_frequency_hz)


class CompiledSensorProcessor:
    """:class:`SensorProcessor`'s tick in the compiled core (``atlas_env.controller._core.SensorProcessorCore``):
    the same stages with the same elementwise arithmetic, so the same readings bit for bit
    (``tests/test_sensor_processing.py``). The configuration stays Python's; the readings are checked at the
    boundary (a NaN or a wrong size: ValueError naming it)."""

    def __init__(self, config: SensorProcessingConfig = SensorProcessingConfig()):
        from ._core import SensorProcessorCore  # the compiled module: built by the package's install

        self.config = config
        self._disabled = config.is_disabled
        c = config
        stiffness = c.stiffness_nm_per_rad.per_joint() if c.stiffness_nm_per_rad is not None else None
        self._core = SensorProcessorCore(len(JOINT_NAMES), stiffness, c.joint_position_break_frequency_hz,
                                         c.gyro_break_frequency_hz, c.accelerometer_break_frequency_hz,
                                         c.uses_backlash_filter,
                                         c.joint_velocity_break_frequency_hz, float(c.backlash_window_s))

    def reset(self) -> None:
        self._core.reset()

    def process(self, readings: SensorReadings, dt_s: float) -> SensorReadings:
        if self._disabled:
            return readings
        r = readings
        q, qd, gyro, acc = self._core.process(r.time_s, dt_s, r.joint_position, r.joint_velocity, r.joint_torque,
                                              r.imu_angular_velocity, r.imu_linear_acceleration)
        return readings.replaced(joint_position=q, joint_velocity=qd, imu_angular_velocity=gyro,
                                 imu_linear_acceleration=acc)


def make_sensor_processor(core: str, config: SensorProcessingConfig = SensorProcessingConfig()):
    """The sensor processing of the controller ``core`` ("compiled": :class:`CompiledSensorProcessor`; "python":
    the reference :class:`SensorProcessor`)."""
    return CompiledSensorProcessor(config) if core == "compiled" else SensorProcessor(config)
