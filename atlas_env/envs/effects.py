"""Real-robot effects in simulation: the imperfections the seed's controller had to answer on Atlas.

Each effect is a frozen dataclass with documented default magnitudes (SI units in the field names) and is
switched on by being present in :class:`EffectsConfig`. Three kinds of code apply them:

* :class:`SensorEffects` turns the simulator's ideal :class:`SensorReadings` into what the robot's sensors
  give (IMU noise, bias random walk and yaw drift; encoder elasticity, backlash, noise, quantization).
* :func:`apply_model_effects` changes the ``MjModel`` (stiction and viscous friction in the joints, foot
  friction, the chest mass) and :class:`ActuatorModel` lags the torque command.
* :class:`PushSchedule` draws random pushes on the pelvis.

All randomness comes from the ``numpy.random.Generator`` handed in; nothing here keeps global state.
The controller's own model is built from the same MJCF and knows none of this.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, fields, replace
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from ..controller.estimation import EstimatorConfig
from ..controller.interfaces import SensorReadings
from ..controller.sensor_processing import (
    DEFAULT_JOINT_STIFFNESS_NM_PER_RAD, JointGroupValues, SensorProcessingConfig,
)
from ..constants import CHEST_FRAME, FLOOR_GEOM, PELVIS_FRAME, SOLE_FRAMES
from ..robot import JOINT_NAMES, NUM_JOINTS

if TYPE_CHECKING:  # pragma: no cover
    from .simulation import Push

EFFECT_NAMES = ("imu", "encoders", "stiction", "actuator", "slip", "model_error", "pushes")

# "default" is the robot's own imperfections: always there on the hardware, each answered by a controller
# fix (sensor processing, drift compensation, hybrid servo, ICP integral), and the condition the issue's
# standing and walking acceptance must hold under. Slip and pushes are conditions of the world rather than
# of the robot; they are what the residual policy trains under (randomized), and mixing them into the
# default would blur what each benchmark measures (e.g. estimator drift from slipping feet vs from sensors).
DEFAULT_EFFECT_NAMES = ("imu", "encoders", "stiction", "actuator", "model_error")


def _require(ok: bool, message: str) -> None:
    if not ok:
        raise ValueError(message)


def _check_non_negative(obj, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        _require(np.isfinite(value) and value >= 0.0,
                 f"{type(obj).__name__}.{name} must be finite and >= 0, got {value}")


def _check_group(obj, name: str, positive: bool = False) -> None:
    values = getattr(obj, name)
    _require(isinstance(values, JointGroupValues), f"{type(obj).__name__}.{name} must be JointGroupValues")
    for v in values.values():
        _require(np.isfinite(v) and (v > 0.0 if positive else v >= 0.0),
                 f"{type(obj).__name__}.{name} must be finite and {'>' if positive else '>='} 0, got {values}")


def _check_range(obj, name: str, low_min: float = 0.0, strict: bool = False) -> None:
    rng = getattr(obj, name)
    _require(len(rng) == 2 and all(np.isfinite(rng)), f"{type(obj).__name__}.{name} must be (low, high)")
    low, high = rng
    _require((low > low_min if strict else low >= low_min) and low <= high,
             f"{type(obj).__name__}.{name} must have {low_min} {'<' if strict else '<='} low <= high, got {rng}")


# ---------------------------------------------------------------------------------------------------
# The effects
# ---------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class ImuEffect:
    """Pelvis IMU. White noise per sample (independent each tick), biases in the IMU frame.

    * Noise 2e-4 rad/s and 1.7e-2 m/s^2, and the initial gyro bias std 7.5e-6 rad/s, are the simulator
      model's figures (DESIGN.md).
    * The gyro bias random-walks: ``b += sigma_rw sqrt(dt) N(0, 1)`` per axis. 3e-4 rad/s/sqrt(s) makes the
      yaw drift ``int b_z dt`` have a std of ``sigma_rw sqrt(T^3 / 3)`` = 0.080 rad after 60 s (median |drift|
      ~0.054 rad): well above the 0.02 rad the compensated estimator must hold, as the seed's IMU drifted.
      The bias itself reaches ~2.3e-3 rad/s (std) after 60 s.
    * The accelerometer bias has magnitude 0.1 m/s^2 in a random direction, constant per episode.
    * The orientation output comes from the IMU's own filter, which integrates the biased gyro: gravity
      keeps its roll and pitch, but yaw drifts by ``psi = int b_z dt`` (the IMU-frame z bias; the pelvis is
      near upright) and the reported orientation is ``Rz(psi) R_true``.
    """

    gyro_noise_std_rad_s: float = 2.0e-4
    accelerometer_noise_std_m_s2: float = 1.7e-2
    gyro_bias_initial_std_rad_s: float = 7.5e-6
    gyro_bias_random_walk_rad_s_per_sqrt_s: float = 3.0e-4
    accelerometer_bias_m_s2: float = 0.1
    orientation_yaw_drift: bool = True

    def __post_init__(self) -> None:
        _check_non_negative(self, "gyro_noise_std_rad_s", "accelerometer_noise_std_m_s2",
                            "gyro_bias_initial_std_rad_s", "gyro_bias_random_walk_rad_s_per_sqrt_s",
                            "accelerometer_bias_m_s2")


@dataclass(frozen=True)
class EncoderEffect:
    """Joint encoders on the actuator side of an elastic transmission, with backlash.

    Per tick, per joint (``q``, ``qd`` the link's true angle and rate, ``tau`` the actuator torque):

    1. elastic link: ``x = q - tau / k``, stiffness ``k`` per group (legs and back 2e4, arms 5e3, wrists
       and neck 1e3 N m/rad: a knee holding 150 N m reads 7.5 mrad off, ~7 mm at the foot);
    2. backlash: a play of total width ``backlash_rad`` (2 mrad). The reading ``r`` stays put while the
       joint moves inside the play and is dragged along once the play is taken up:
       ``r = clip(r_prev, x - w/2, x + w/2)`` (centred at the first reading of an episode);
    3. ``q_read = quantize(r + N(0, position_noise_std_rad))``, quantization step 2 pi / 2^14 = 3.8e-4 rad
       (a 14-bit encoder), noise 2e-4 rad.

    Velocity: the drive's velocity estimate of the actuator-side shaft, ``qd`` while the play is taken up
    and 0 while the joint crosses the play (which is what the seed's backlash filter answers), plus white
    noise 0.02 rad/s (the residual of a drive's filtered encoder derivative). The elastic term's rate
    ``-dtau/dt / k`` is left out: this kinematic spring has no dynamics of its own, so its rate would be a
    differentiated torque that a real transmission's dynamics filter away, and at 1 kHz it would close a
    loop of gain ``kd / (k dt)`` > 1 through any velocity feedback.
    """

    position_noise_std_rad: float = 2.0e-4
    quantization_rad: float = 2.0 * np.pi / 2**14
    stiffness_nm_per_rad: JointGroupValues | None = DEFAULT_JOINT_STIFFNESS_NM_PER_RAD
    backlash_rad: float = 0.002
    velocity_noise_std_rad_s: float = 0.02

    def __post_init__(self) -> None:
        _check_non_negative(self, "position_noise_std_rad", "quantization_rad", "backlash_rad",
                            "velocity_noise_std_rad_s")
        if self.stiffness_nm_per_rad is not None:
            _check_group(self, "stiffness_nm_per_rad", positive=True)


@dataclass(frozen=True)
class JointFrictionEffect:
    """Stiction (MuJoCo ``dof_frictionloss``) and viscous friction (``dof_damping``) the controller does not model.

    Both are added to the MJCF's values (which the controller's model does know). Stiction: legs and back
    10, arms 3, wrists and neck 1 N m (a few percent of each group's effort limit, enough to stall the
    small corrections of a torque-only servo). Extra damping: 1.0, 0.3, 0.05 N m s/rad. For training,
    ``frictionloss_scale_range`` draws a factor per joint per episode, e.g. (0.5, 2.0).
    """

    frictionloss_nm: JointGroupValues = JointGroupValues(legs_back=10.0, arms=3.0, wrists_neck=1.0)
    extra_damping_nm_s_per_rad: JointGroupValues = JointGroupValues(legs_back=1.0, arms=0.3, wrists_neck=0.05)
    frictionloss_scale_range: tuple[float, float] = (1.0, 1.0)

    def __post_init__(self) -> None:
        _check_group(self, "frictionloss_nm")
        _check_group(self, "extra_damping_nm_s_per_rad")
        _check_range(self, "frictionloss_scale_range")


@dataclass(frozen=True)
class ActuatorEffect:
    """Torque actuators: a first-order lag of ``bandwidth_hz`` (100 Hz, time constant 1.6 ms: a hydraulic
    torque loop's order of magnitude, well above the 4 ms QP's needs) after ``delay_ticks`` (0) ticks of
    pure delay. ``None`` bandwidth: no lag. Effort limits stay MuJoCo's ``forcerange``, applied after this.
    """

    bandwidth_hz: float | None = 100.0
    delay_ticks: int = 0

    def __post_init__(self) -> None:
        if self.bandwidth_hz is not None:
            _require(np.isfinite(self.bandwidth_hz) and self.bandwidth_hz > 0.0,
                     f"ActuatorEffect.bandwidth_hz must be > 0 or None, got {self.bandwidth_hz}")
        _require(isinstance(self.delay_ticks, (int, np.integer)) and self.delay_ticks >= 0,
                 f"ActuatorEffect.delay_ticks must be an integer >= 0, got {self.delay_ticks}")


@dataclass(frozen=True)
class FootSlipEffect:
    """Lower sole-floor friction: mu 0.4 (the model's is 1.0, the low end of the usual U(0.4, 1.0)
    randomization). ``friction_range`` instead draws mu ~ U(low, high) per episode."""

    friction: float = 0.4
    friction_range: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        _check_non_negative(self, "friction")
        if self.friction_range is not None:
            _check_range(self, "friction_range")


@dataclass(frozen=True)
class ModelErrorEffect:
    """The simulated chest (``utorso``, 84.4 kg) is ``chest_mass_fraction`` heavier than the controller's
    model: +5 % = +4.2 kg, what the seed's team found by system identification to matter. The inertia
    scales with the mass (same shape, denser). The fraction is a signed error (a lighter chest is
    negative, above -1); ``chest_mass_spread_kg`` adds U(-s, s) kg per episode (training: 1 kg)."""

    chest_mass_fraction: float = 0.05
    chest_mass_spread_kg: float = 0.0
    body: str = CHEST_FRAME

    def __post_init__(self) -> None:
        _require(np.isfinite(self.chest_mass_fraction) and self.chest_mass_fraction > -1.0,
                 f"ModelErrorEffect.chest_mass_fraction must be > -1, got {self.chest_mass_fraction}")
        _check_non_negative(self, "chest_mass_spread_kg")


@dataclass(frozen=True)
class PushEffect:
    """Random pushes on the pelvis: the first after U(5, 15) s, then every U(5, 15) s (start to start),
    each ``duration_s`` 0.1 s long in a uniformly random horizontal direction, with a force
    ``F = m dv / duration`` for a velocity change dv ~ U(0.1, 0.5) m/s of the whole robot (0.5 m/s is
    ~875 N on 175 kg, about what the controller survives standing without a step)."""

    interval_s: tuple[float, float] = (5.0, 15.0)
    velocity_change_m_s: tuple[float, float] = (0.1, 0.5)
    duration_s: float = 0.1
    body: str = PELVIS_FRAME

    def __post_init__(self) -> None:
        _check_range(self, "interval_s", strict=True)
        _check_range(self, "velocity_change_m_s")
        _require(np.isfinite(self.duration_s) and self.duration_s > 0.0,
                 f"PushEffect.duration_s must be > 0, got {self.duration_s}")


_EFFECT_CLASSES = {"imu": ImuEffect, "encoders": EncoderEffect, "stiction": JointFrictionEffect,
                   "actuator": ActuatorEffect, "slip": FootSlipEffect, "model_error": ModelErrorEffect,
                   "pushes": PushEffect}


@dataclass(frozen=True)
class EffectsConfig:
    """Which effects are on (an instance) or off (``None``). Field names are :data:`EFFECT_NAMES`."""

    imu: ImuEffect | None = None
    encoders: EncoderEffect | None = None
    stiction: JointFrictionEffect | None = None
    actuator: ActuatorEffect | None = None
    slip: FootSlipEffect | None = None
    model_error: ModelErrorEffect | None = None
    pushes: PushEffect | None = None

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            _require(value is None or isinstance(value, _EFFECT_CLASSES[f.name]),
                     f"EffectsConfig.{f.name} must be a {_EFFECT_CLASSES[f.name].__name__} or None")

    @property
    def enabled(self) -> tuple[str, ...]:
        return tuple(name for name in EFFECT_NAMES if getattr(self, name) is not None)

    @classmethod
    def from_names(cls, names) -> "EffectsConfig":
        return cls(**{name: _EFFECT_CLASSES[name]() for name in names})


def parse_effects(spec: str) -> EffectsConfig:
    """``none``, ``default`` (:data:`DEFAULT_EFFECT_NAMES`) or a comma list of :data:`EFFECT_NAMES`, each at
    its default magnitude; ``default`` may be part of the list (``default,slip``)."""
    valid = f"none, default, or a comma list of {', '.join(EFFECT_NAMES)}"
    tokens = [t.strip().lower() for t in str(spec).split(",")]
    if tokens == ["none"]:
        return EffectsConfig()
    names: set[str] = set()
    for token in tokens:
        if token == "default":
            names.update(DEFAULT_EFFECT_NAMES)
        elif token in EFFECT_NAMES:
            names.add(token)
        else:
            raise ValueError(f"unknown effect {token!r} in {spec!r}; use {valid}")
    return EffectsConfig.from_names(n for n in EFFECT_NAMES if n in names)


def matching_sensor_processing(config: EffectsConfig,
                               base: SensorProcessingConfig = SensorProcessingConfig()) -> SensorProcessingConfig:
    """The controller's sensor processing for a robot with these effects, as a real robot's would be set up:
    the joint stages only if the encoders are imperfect, compensating their stiffness as if identified; the
    IMU stages only if the IMU is. With no sensor effect, every stage is off, so the estimate can equal the
    truth. The controller still sees nothing but the readings: this is configuration, chosen by the caller."""
    out = base
    if config.encoders is None:
        out = replace(out, stiffness_nm_per_rad=None, joint_velocity_break_frequency_hz=None, backlash_window_s=0.0,
                      joint_position_break_frequency_hz=None)
    elif base.stiffness_nm_per_rad is not None:
        out = replace(out, stiffness_nm_per_rad=config.encoders.stiffness_nm_per_rad)
    if config.imu is None:
        out = replace(out, gyro_break_frequency_hz=None, accelerometer_break_frequency_hz=None)
    return out


def matching_estimator(config: EffectsConfig, base: EstimatorConfig = EstimatorConfig()) -> EstimatorConfig:
    """The controller's estimator for a robot with these effects: ``base``, or with a perfect IMU (no IMU
    effect) :meth:`EstimatorConfig.for_perfect_imu`. Configuration chosen by the caller, as for
    :func:`matching_sensor_processing`."""
    return base.for_perfect_imu() if config.imu is None else base


# ---------------------------------------------------------------------------------------------------
# Sensors
# ---------------------------------------------------------------------------------------------------

def quat_mul_wxyz(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    aw, ax, ay, az = a.tolist()  # float math: numpy scalars cost ~10x more (this runs at 1 kHz)
    bw, bx, by, bz = b.tolist()
    return np.array([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw])


def yaw_quat_wxyz(yaw_rad: float) -> np.ndarray:
    return np.array([math.cos(yaw_rad / 2), 0.0, 0.0, math.sin(yaw_rad / 2)])


class SensorEffects:
    """Per-episode sensor state: biases, the IMU's yaw drift, the backlash play.

    :meth:`reset` with the episode's generator, then :meth:`apply` once per physics tick in time order
    (``dt_s`` is the time since the previous call, 0 for the first). The IMU and the encoders draw from
    separate child generators, so switching one on does not change the other's samples. With both off,
    :meth:`apply` returns its input unchanged.
    """

    def __init__(self, config: EffectsConfig):
        self.config = config
        enc = config.encoders
        self._stiffness = (enc.stiffness_nm_per_rad.per_joint()
                           if enc is not None and enc.stiffness_nm_per_rad is not None else None)
        self._imu_rng: np.random.Generator | None = None
        self._encoder_rng: np.random.Generator | None = None
        self.gyro_bias_rad_s = np.zeros(3)
        self.accelerometer_bias_m_s2 = np.zeros(3)
        self.yaw_drift_rad = 0.0
        self._play: np.ndarray | None = None

    @property
    def active(self) -> bool:
        return self.config.imu is not None or self.config.encoders is not None

    def reset(self, rng: np.random.Generator) -> None:
        self._imu_rng, self._encoder_rng = rng.spawn(2)
        imu = self.config.imu
        self.gyro_bias_rad_s = np.zeros(3)
        self.accelerometer_bias_m_s2 = np.zeros(3)
        if imu is not None:
            self.gyro_bias_rad_s = self._imu_rng.normal(0.0, imu.gyro_bias_initial_std_rad_s, 3)
            direction = self._imu_rng.normal(size=3)
            self.accelerometer_bias_m_s2 = imu.accelerometer_bias_m_s2 * direction / np.linalg.norm(direction)
        self.yaw_drift_rad = 0.0
        self._play = None

    def apply(self, readings: SensorReadings, dt_s: float) -> SensorReadings:
        if not self.active:
            return readings
        if self._imu_rng is None:
            raise RuntimeError("SensorEffects.apply before reset")
        if not (math.isfinite(dt_s) and dt_s >= 0.0):  # (no message formatted every tick)
            raise ValueError(f"dt_s must be finite and >= 0, got {dt_s}")
        changes = {}
        if self.config.imu is not None:
            changes.update(self._imu(readings, dt_s))
        if self.config.encoders is not None:
            changes.update(self._encoders(readings))
        return readings.replaced(**changes)

    def _imu(self, r: SensorReadings, dt_s: float) -> dict:
        imu, rng = self.config.imu, self._imu_rng
        # Draw every stream every tick, so the sequence does not depend on which magnitudes are zero.
        walk, gyro_noise, acc_noise = rng.normal(size=(3, 3))
        step = imu.gyro_bias_random_walk_rad_s_per_sqrt_s * math.sqrt(dt_s)
        self.gyro_bias_rad_s = self.gyro_bias_rad_s + step * walk
        self.yaw_drift_rad += float(self.gyro_bias_rad_s[2]) * dt_s
        out = {
            "imu_angular_velocity": r.imu_angular_velocity + self.gyro_bias_rad_s + imu.gyro_noise_std_rad_s * gyro_noise,
            "imu_linear_acceleration": (r.imu_linear_acceleration + self.accelerometer_bias_m_s2
                                        + imu.accelerometer_noise_std_m_s2 * acc_noise),
        }
        if imu.orientation_yaw_drift:
            out["imu_orientation_wxyz"] = quat_mul_wxyz(yaw_quat_wxyz(self.yaw_drift_rad), r.imu_orientation_wxyz)
        return out

    def _encoders(self, r: SensorReadings) -> dict:
        enc, rng = self.config.encoders, self._encoder_rng
        position_noise, velocity_noise = rng.normal(size=(2, NUM_JOINTS))
        x = r.joint_position - r.joint_torque / self._stiffness if self._stiffness is not None else r.joint_position
        qd = r.joint_velocity
        if enc.backlash_rad > 0.0:
            half = 0.5 * enc.backlash_rad
            if self._play is None:  # start centred in the play
                self._play = x.copy()
            else:
                engaged = np.abs(x - self._play) >= half
                self._play = np.minimum(np.maximum(self._play, x - half), x + half)  # clip, cheaper on 30
                qd = np.where(engaged, qd, 0.0)
            x = self._play
        q = x + enc.position_noise_std_rad * position_noise
        if enc.quantization_rad > 0.0:
            q = np.rint(q / enc.quantization_rad) * enc.quantization_rad  # (np.round's wrapper costs ~10 us)
        return {"joint_position": q, "joint_velocity": qd + enc.velocity_noise_std_rad_s * velocity_noise}


# ---------------------------------------------------------------------------------------------------
# Model and actuators
# ---------------------------------------------------------------------------------------------------

def hinge_dof_indices(model: mujoco.MjModel) -> np.ndarray:
    """The MuJoCo dof index of each joint in :data:`JOINT_NAMES` order."""
    return np.array([model.joint(name).dofadr[0] for name in JOINT_NAMES])


_MODEL_FIELDS = ("dof_frictionloss", "dof_damping", "geom_friction", "body_mass", "body_inertia")


@dataclass(frozen=True)
class ModelSnapshot:
    """The ``MjModel`` fields :func:`apply_model_effects` changes, to restore them between episodes
    (so a per-episode randomization does not need a fresh model)."""

    values: dict

    @classmethod
    def capture(cls, model: mujoco.MjModel) -> "ModelSnapshot":
        return cls({name: getattr(model, name).copy() for name in _MODEL_FIELDS})

    def restore(self, model: mujoco.MjModel) -> None:
        for name, value in self.values.items():
            getattr(model, name)[:] = value
        mujoco.mj_setConst(model, mujoco.MjData(model))


def apply_model_effects(model: mujoco.MjModel, config: EffectsConfig, rng: np.random.Generator) -> None:
    """Stiction, extra damping, foot friction and chest mass, changed in place on ``model``.

    Call it on a freshly loaded model (or one restored by :class:`ModelSnapshot`) before making the
    ``MjData``: the changes add to what is there, and a second call would stack them.
    """
    dofs = hinge_dof_indices(model)
    if config.stiction is not None:
        s = config.stiction
        low, high = s.frictionloss_scale_range
        scale = rng.uniform(low, high, NUM_JOINTS) if high > low else np.full(NUM_JOINTS, low)
        model.dof_frictionloss[dofs] += s.frictionloss_nm.per_joint() * scale
        model.dof_damping[dofs] += s.extra_damping_nm_s_per_rad.per_joint()
    if config.slip is not None:
        mu = config.slip.friction if config.slip.friction_range is None else rng.uniform(*config.slip.friction_range)
        # The soles have contact priority, so their friction is the contact's; the floor's is set too so
        # that no other pairing gives the feet more grip.
        for name in (SOLE_FRAMES["l"], SOLE_FRAMES["r"], FLOOR_GEOM):
            model.geom_friction[model.geom(name).id, 0] = mu
    if config.model_error is not None:
        e = config.model_error
        body = model.body(e.body).id
        mass0 = float(model.body_mass[body])
        spread = rng.uniform(-e.chest_mass_spread_kg, e.chest_mass_spread_kg) if e.chest_mass_spread_kg > 0 else 0.0
        mass = mass0 * (1.0 + e.chest_mass_fraction) + spread
        _require(mass > 0.0, f"chest mass would be {mass} kg")
        model.body_mass[body] = mass
        model.body_inertia[body] *= mass / mass0
        mujoco.mj_setConst(model, mujoco.MjData(model))  # subtree masses (used for the CoM) derive from it


class ActuatorModel:
    """Per-episode actuator state: ``delay_ticks`` of pure delay, then a first-order lag
    ``y^t = y^(t-1) + (1 - exp(-2 pi f dt)) (u^t - y^(t-1))`` (exact for a command held over the tick;
    ``y^t`` is the torque applied over tick t). The first command after :meth:`reset` fills the delay
    line and the lag state, so a run starts without a transient. With the effect off, the identity.
    """

    def __init__(self, config: ActuatorEffect | None):
        self.config = config
        self.reset()

    def reset(self) -> None:
        self._state: np.ndarray | None = None
        self._queue: deque | None = None

    def __call__(self, torque_cmd: np.ndarray, dt_s: float) -> np.ndarray:
        if self.config is None:
            return torque_cmd
        u = np.array(torque_cmd, dtype=float)
        if self._queue is None:
            self._queue = deque([u.copy() for _ in range(self.config.delay_ticks)])
        self._queue.append(u)
        u = self._queue.popleft()
        if self.config.bandwidth_hz is None:
            return u.copy()
        if self._state is None:
            self._state = u.copy()
        else:
            beta = 1.0 - math.exp(-2.0 * math.pi * self.config.bandwidth_hz * dt_s)
            self._state = self._state + beta * (u - self._state)
        return self._state.copy()


# ---------------------------------------------------------------------------------------------------
# Pushes
# ---------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class PushSchedule:
    """Random pushes for one episode (see :class:`PushEffect`) on a robot of ``total_mass_kg``."""

    config: PushEffect
    total_mass_kg: float

    def __post_init__(self) -> None:
        _require(np.isfinite(self.total_mass_kg) and self.total_mass_kg > 0.0,
                 f"total_mass_kg must be > 0, got {self.total_mass_kg}")

    def force_n(self, velocity_change_m_s: float) -> float:
        return self.total_mass_kg * velocity_change_m_s / self.config.duration_s

    def pushes(self, episode_length_s: float, rng: np.random.Generator) -> list["Push"]:
        from .simulation import Push  # here, not at the top: the simulation may import this module

        _require(np.isfinite(episode_length_s) and episode_length_s >= 0.0,
                 f"episode_length_s must be >= 0, got {episode_length_s}")
        c = self.config
        out = []
        t = rng.uniform(*c.interval_s)
        while t < episode_length_s:
            force = self.force_n(rng.uniform(*c.velocity_change_m_s))
            heading = rng.uniform(0.0, 2.0 * np.pi)
            out.append(Push(force_n=(float(force * np.cos(heading)), float(force * np.sin(heading)), 0.0),
                            start_s=float(t), duration_s=c.duration_s, body=c.body))
            t += rng.uniform(*c.interval_s)
        return out
