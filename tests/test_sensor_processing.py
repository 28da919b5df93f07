"""The controller's sensor processing: each filter against its formula on hand-computed sequences."""

import numpy as np
import pytest

from atlas_env.controller.interfaces import SensorReadings
from atlas_env.controller.sensor_processing import (
    DEFAULT_JOINT_STIFFNESS_NM_PER_RAD, BacklashFilter, JointGroupValues, LowPassFilter, SensorProcessingConfig,
    SensorProcessor, elasticity_compensation, low_pass_alpha,
)
from atlas_env.constants import GRAVITY_MPS2, PHYSICS_DT_S, joint_group
from atlas_env.robot import JOINT_NAMES, NUM_JOINTS

DT = PHYSICS_DT_S


def make_readings(t: float = 0.0, seed: int = 0, qd=None) -> SensorReadings:
    rng = np.random.default_rng(seed)
    return SensorReadings(
        time_s=t,
        joint_position=rng.uniform(-1, 1, NUM_JOINTS),
        joint_velocity=rng.uniform(-1, 1, NUM_JOINTS) if qd is None else np.asarray(qd, dtype=float),
        joint_torque=rng.uniform(-200, 200, NUM_JOINTS),
        imu_orientation_wxyz=np.array([1.0, 0.0, 0.0, 0.0]),
        imu_angular_velocity=rng.uniform(-1, 1, 3),
        imu_linear_acceleration=rng.uniform(-1, 1, 3) + np.array([0, 0, GRAVITY_MPS2]),
        foot_force=rng.uniform(0, 800, (2, 3)),
        foot_torque=rng.uniform(-20, 20, (2, 3)),
    )


def test_low_pass_alpha_formula():
    assert low_pass_alpha(0.4261, 0.001) == pytest.approx((1 - np.pi * 0.4261e-3) / (1 + np.pi * 0.4261e-3), rel=1e-15)
    assert low_pass_alpha(100.0, 0.001) == pytest.approx((1 - 0.1 * np.pi) / (1 + 0.1 * np.pi))
    assert low_pass_alpha(0.0, 0.001) == 1.0
    assert low_pass_alpha(1 / (np.pi * 0.001), 0.001) == pytest.approx(0.0, abs=1e-15)
    for f, dt in ((-1.0, 0.001), (10.0, 0.0), (400.0, 0.001), (float("nan"), 0.001)):
        with pytest.raises(ValueError):
            low_pass_alpha(f, dt)


def test_low_pass_filter_hand_sequence():
    f = 1 / (3 * np.pi * DT)  # pi f dt = 1/3: alpha = (2/3) / (4/3) = 1/2
    lp = LowPassFilter(f)
    xs = [np.array([4.0, -2.0]), np.array([0.0, 2.0]), np.array([0.0, 2.0]), np.array([8.0, 0.0])]
    out = [lp(x, DT) for x in xs]
    expected = [[4.0, -2.0], [2.0, 0.0], [1.0, 1.0], [4.5, 0.5]]
    np.testing.assert_allclose(out, expected, rtol=1e-14, atol=1e-15)
    lp.reset()
    np.testing.assert_array_equal(lp(np.array([1.0, 1.0]), DT), [1.0, 1.0])


def test_low_pass_filter_step_approaches_the_input_with_its_time_constant():
    lp = LowPassFilter(10.0)
    lp(np.zeros(1), DT)
    y = np.array([lp(np.ones(1), DT)[0] for _ in range(1000)])
    alpha = low_pass_alpha(10.0, DT)
    np.testing.assert_allclose(y, 1 - alpha ** np.arange(1, 1001), rtol=1e-12)
    # ~ a continuous 10 Hz filter: 63 % after tau = 1/(2 pi 10) = 15.9 ms (y[k] is after k + 1 ticks)
    assert y[14] < 1 - np.exp(-1) < y[15]


def test_elasticity_compensation_formula_and_inverse_of_the_simulated_reading():
    from atlas_env.envs.effects import EffectsConfig, EncoderEffect, SensorEffects

    q, tau = np.array([0.1, -0.2, 0.3]), np.array([200.0, -50.0, 10.0])
    k = np.array([2e4, 5e3, 1e3])
    np.testing.assert_array_equal(elasticity_compensation(q, tau, k), q + tau / k)
    enc = EncoderEffect(position_noise_std_rad=0.0, quantization_rad=0.0, backlash_rad=0.0,
                        velocity_noise_std_rad_s=0.0, stiffness_spread_fraction=0.0)  # the stiffness known exactly
    effects = SensorEffects(EffectsConfig(encoders=enc))
    effects.reset(np.random.default_rng(0))
    truth = make_readings()
    raw = effects.apply(truth, 0.0)
    assert np.abs(raw.joint_position - truth.joint_position).max() > 1e-3  # the elastic reading is off
    processor = SensorProcessor(SensorProcessingConfig(joint_velocity_break_frequency_hz=None, backlash_window_s=0.0))
    processed = processor.process(raw, DT)
    np.testing.assert_allclose(processed.joint_position, truth.joint_position, rtol=0, atol=1e-15)


def _backlash_reference(qd_raw, times, alpha, window):
    """Scalar loop, straight from the seed's formula."""
    out, prev, t0 = [], 0.0, -np.inf
    for qd, t in zip(qd_raw, times):
        eta = (t - t0) / window if (t - t0) < window else 1.0
        new = alpha * prev + (1 - alpha) * qd * eta
        if np.sign(new) != np.sign(prev):
            t0 = t
        out.append(new)
        prev = new
    return np.array(out)


def test_backlash_filter_hand_sequence():
    f = BacklashFilter(alpha=0.5, window_s=0.002, n=1)
    times = [0.0, 0.001, 0.002, 0.003, 0.004, 0.005]
    raw = [1.0, 1.0, 1.0, -1.0, -1.0, -1.0]
    out = [f(np.array([x]), t)[0] for x, t in zip(raw, times)]
    # t0 = 0 (0 -> +0.5 crosses), eta 0.5 at 1 ms, 1 from 2 ms; reversal at 3 ms, eta 0.5 at 4 ms.
    assert out == pytest.approx([0.5, 0.5, 0.75, -0.125, -0.3125, -0.65625], abs=1e-12)


def test_backlash_filter_vectorized_matches_the_formula():
    rng = np.random.default_rng(0)
    n, steps = 5, 400
    times = np.arange(steps) * DT
    raw = np.sin(2 * np.pi * 3 * times)[:, None] * rng.uniform(0.5, 2, n) + 0.3 * rng.normal(size=(steps, n))
    f = BacklashFilter(alpha=0.7, window_s=0.01, n=n)
    out = np.array([f(raw[k], times[k]) for k in range(steps)])
    for j in range(n):
        np.testing.assert_allclose(out[:, j], _backlash_reference(raw[:, j], times, 0.7, 0.01), rtol=1e-13, atol=1e-15)
    f.reset()
    np.testing.assert_allclose(f(raw[0], 0.0), 0.3 * raw[0])


def test_backlash_filter_without_window_or_alpha_is_the_identity():
    f = BacklashFilter(alpha=0.0, window_s=0.0, n=3)
    for k in range(5):
        x = np.array([1.0, -2.0, 0.5]) * (-1) ** k
        np.testing.assert_array_equal(f(x, k * DT), x)
    with pytest.raises(ValueError):
        BacklashFilter(alpha=1.0, window_s=0.01)
    with pytest.raises(ValueError):
        BacklashFilter(alpha=0.5, window_s=-0.01)


def test_sensor_processor_disabled_is_the_identity():
    processor = SensorProcessor(SensorProcessingConfig.disabled())
    for k in range(10):
        r = make_readings(t=k * DT, seed=k)
        out = processor.process(r, DT)
        for name in ("joint_position", "joint_velocity", "joint_torque", "imu_orientation_wxyz",
                     "imu_angular_velocity", "imu_linear_acceleration", "foot_force", "foot_torque"):
            assert np.array_equal(getattr(out, name), getattr(r, name)), name


def test_sensor_processor_default_stages():
    config = SensorProcessingConfig()
    processor = SensorProcessor(config)
    reference = BacklashFilter(low_pass_alpha(config.joint_velocity_break_frequency_hz, DT), config.backlash_window_s)
    k = DEFAULT_JOINT_STIFFNESS_NM_PER_RAD.per_joint()
    for step in range(50):
        r = make_readings(t=step * DT, seed=step)
        out = processor.process(r, DT)
        np.testing.assert_array_equal(out.joint_position, r.joint_position + r.joint_torque / k)
        np.testing.assert_array_equal(out.joint_velocity, reference(r.joint_velocity, r.time_s))
        for name in ("imu_angular_velocity", "imu_linear_acceleration", "imu_orientation_wxyz", "joint_torque",
                     "foot_force"):
            assert np.array_equal(getattr(out, name), getattr(r, name)), name
    processor.reset()
    reference.reset()
    r = make_readings(t=1.0, seed=99)
    np.testing.assert_array_equal(processor.process(r, DT).joint_velocity, reference(r.joint_velocity, 1.0))


def test_sensor_processor_optional_low_passes():
    config = SensorProcessingConfig(stiffness_nm_per_rad=None, joint_velocity_break_frequency_hz=None,
                                    backlash_window_s=0.0, joint_position_break_frequency_hz=20.0,
                                    gyro_break_frequency_hz=50.0, accelerometer_break_frequency_hz=5.0)
    processor = SensorProcessor(config)
    lps = {"joint_position": LowPassFilter(20.0), "imu_angular_velocity": LowPassFilter(50.0),
           "imu_linear_acceleration": LowPassFilter(5.0)}
    for step in range(30):
        r = make_readings(t=step * DT, seed=step)
        out = processor.process(r, DT)
        for name, lp in lps.items():
            np.testing.assert_allclose(getattr(out, name), lp(getattr(r, name), DT), rtol=1e-15)
        np.testing.assert_array_equal(out.joint_velocity, r.joint_velocity)


def test_backlash_filter_fades_in_velocity_after_a_reversal():
    config = SensorProcessingConfig(stiffness_nm_per_rad=None, joint_velocity_break_frequency_hz=None,
                                    backlash_window_s=0.005)
    processor = SensorProcessor(config)
    out = []
    for step in range(20):
        qd = np.full(NUM_JOINTS, 1.0 if step < 10 else -1.0)
        out.append(processor.process(make_readings(t=step * DT, qd=qd), DT).joint_velocity[0])
    # alpha 0: qd_proc = qd_raw eta, with eta ramping 0 .. 1 over 5 ms after each sign change
    expected = [0.0, 0.2, 0.4, 0.6, 0.8, 1.0, 1.0, 1.0, 1.0, 1.0, -1.0, -0.2, -0.4, -0.6, -0.8, -1.0, -1, -1, -1, -1]
    # First tick: t0 = -inf so eta = 1; the sign change at t = 0 (0 -> +1) then restarts the ramp.
    expected[0] = 1.0
    assert out == pytest.approx(expected, abs=1e-12)


def test_joint_groups_and_config_validation():
    groups = {name: joint_group(name) for name in JOINT_NAMES}
    assert groups["l_leg_kny"] == groups["back_bkz"] == "legs_back"
    assert groups["r_arm_elx"] == groups["l_arm_shz"] == "arms"
    assert groups["neck_ay"] == groups["l_arm_uwy"] == groups["r_arm_lwy"] == "wrists_neck"
    values = JointGroupValues(1.0, 2.0, 3.0).per_joint()
    assert values.shape == (NUM_JOINTS,) and values[JOINT_NAMES.index("r_arm_mwx")] == 3.0
    for bad in (dict(stiffness_nm_per_rad=JointGroupValues(2e4, -5e3, 1e3)),
                dict(joint_velocity_break_frequency_hz=-1.0), dict(backlash_window_s=-0.01),
                dict(gyro_break_frequency_hz=0.0)):
        with pytest.raises(ValueError):
            SensorProcessingConfig(**bad)
    assert SensorProcessingConfig.disabled().is_disabled and not SensorProcessingConfig().is_disabled


EVERY_STAGE = SensorProcessingConfig(joint_position_break_frequency_hz=40.0, gyro_break_frequency_hz=60.0,
                                     accelerometer_break_frequency_hz=30.0)


@pytest.mark.parametrize("config", [SensorProcessingConfig(), EVERY_STAGE,
                                    SensorProcessingConfig(joint_velocity_break_frequency_hz=None, stiffness_nm_per_rad=None),
                                    SensorProcessingConfig(backlash_window_s=0.0)],
                         ids=["default", "every-stage", "backlash-window-only", "low-pass-only"])
def test_compiled_sensor_processing_equals_the_python_reference_bit_for_bit(config):
    """Over 600 ticks of random readings whose joint velocities reverse often (the backlash fade-in restarts),
    with a tick period that changes (the filters' weights follow it), and across a reset."""
    from atlas_env.controller.sensor_processing import CompiledSensorProcessor

    reference, compiled = SensorProcessor(config), CompiledSensorProcessor(config)
    rng = np.random.default_rng(11)
    for episode in range(2):
        reference.reset()
        compiled.reset()
        t = 0.0
        for k in range(300):
            dt = DT if k % 50 else 2 * DT
            t += dt
            r = make_readings(t, seed=1000 * episode + k, qd=rng.normal(scale=0.05, size=NUM_JOINTS))
            a, b = reference.process(r, dt), compiled.process(r, dt)
            for name in ("joint_position", "joint_velocity", "imu_angular_velocity", "imu_linear_acceleration"):
                np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=f"{name} at tick {k}")
            assert b.joint_torque is r.joint_torque and b.foot_force is r.foot_force  # the rest passes through


def test_compiled_sensor_processing_disabled_is_the_identity_and_bad_input_is_a_clear_error():
    from atlas_env.controller.sensor_processing import CompiledSensorProcessor

    r = make_readings()
    assert CompiledSensorProcessor(SensorProcessingConfig.disabled()).process(r, DT) is r
    p = CompiledSensorProcessor()
    with pytest.raises(ValueError, match="joint_velocity contains NaN"):
        p.process(r.replaced(joint_velocity=np.full(NUM_JOINTS, np.nan)), DT)
    with pytest.raises(ValueError, match="joint_torque must have shape"):
        p.process(r.replaced(joint_torque=np.zeros(3)), DT)
    with pytest.raises(ValueError, match="dt_s must be positive"):
        p.process(r, 0.0)
    with pytest.raises(ValueError, match="above 1/\\(pi dt\\)"):
        p.process(r, 0.1)  # the 100 Hz velocity low-pass cannot run at 10 Hz
