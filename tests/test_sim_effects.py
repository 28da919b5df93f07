"""The compiled sensor effects and actuator model (atlas_env.envs._sim) against the Python reference: the same
readings and torques bit for bit, tick after tick, in every configuration, across episodes and noise refills;
and the boundary's errors."""

import functools
from dataclasses import fields, replace

import gymnasium as gym
import numpy as np
import pytest

import atlas_env.envs.standing as standing
from atlas_env.controller.interfaces import SensorReadings
from atlas_env.controller.sensor_processing import JointGroupValues
from atlas_env.envs import _sim
from atlas_env.envs.effects import (
    ActuatorEffect, ActuatorModel, CompiledActuatorModel, CompiledSensorEffects, EffectsConfig, EncoderEffect,
    ForceTorqueSensorEffect, ImuEffect, JointTorqueSensorEffect, NoiseBlock, SensorEffects, make_actuator_model,
    make_sensor_effects, parse_effects,
)
from atlas_env.envs.randomization import draw_episode, randomization_config
from atlas_env.envs.simulation import AtlasSimulation
from atlas_env.robot import NUM_JOINTS

DT = 0.001
FIELDS = SensorReadings._FIELDS
STATE = ("gyro_bias_rad_s", "yaw_drift_rad", "attitude_wxyz", "accelerometer_bias_m_s2", "joint_torque_bias_nm",
         "foot_force_offset_n", "foot_torque_offset_nm", "true_stiffness_nm_per_rad")


def hard_effects(seed: int = 0) -> EffectsConfig:
    """A `hard` walking episode's effects (IMU and encoder noise scaled up, all sensor effects on)."""
    draw = draw_episode(randomization_config("hard", "walk"), np.random.default_rng(seed), 10.0, 175.0)
    return draw.effects()


@functools.lru_cache(maxsize=8)
def varying_readings(n: int, seed: int = 0, dt_pattern=(DT,)) -> list[tuple[SensorReadings, float]]:
    """n ticks of readings that change every tick: joints swinging through the backlash play under varying
    torque, a tumbling orientation, the specific force crossing the attitude filter's gate, loaded feet;
    with the ``dt`` of each tick (0 for the first, then ``dt_pattern`` in turn). Cached: do not change them."""
    rng = np.random.default_rng(seed)
    phase = rng.uniform(0, 2 * np.pi, NUM_JOINTS)
    amplitude = rng.uniform(5e-4, 0.05, NUM_JOINTS)  # some inside the 2 mrad play, most through it
    out, t = [], 0.0
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    for k in range(n):
        dt = 0.0 if k == 0 else dt_pattern[(k - 1) % len(dt_pattern)]
        t += dt
        w = 2 * np.pi * 1.5
        angle = 0.2 + 0.3 * np.sin(0.7 * t)  # (not the identity at the start: the filter aligns to it)
        quat = np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * axis])
        acc = np.array([0.3, -0.2, 9.81]) + rng.normal(size=3) * (3.0 if k % 97 < 10 else 0.2)  # impacts
        r = SensorReadings(
            time_s=t,
            joint_position=amplitude * np.sin(w * t + phase),
            joint_velocity=amplitude * w * np.cos(w * t + phase),
            joint_torque=150 * np.sin(0.5 * w * t + phase) + rng.normal(size=NUM_JOINTS),
            imu_orientation_wxyz=quat,
            imu_angular_velocity=rng.uniform(-1, 1, 3),
            imu_linear_acceleration=acc,
            foot_force=rng.uniform(0, 800, (2, 3)),
            foot_torque=rng.uniform(-20, 20, (2, 3)),
        )
        out.append((r, dt))
    return out


def assert_same_readings(a: SensorReadings, b: SensorReadings, tick: int) -> None:
    assert a.time_s == b.time_s
    for name in FIELDS:
        x, y = getattr(a, name), getattr(b, name)
        assert x.shape == y.shape and x.dtype == y.dtype, (tick, name)
        assert np.array_equal(x, y), (tick, name, x - y)


def assert_same_state(python: SensorEffects, compiled: CompiledSensorEffects) -> None:
    for name in STATE:
        x, y = getattr(python, name), getattr(compiled, name)
        if x is None or y is None:
            assert x is None and y is None, name
        else:
            assert np.array_equal(x, y) and np.shape(x) == np.shape(y), name


def run_both(config: EffectsConfig, ticks, seed: int = 0, python=None, compiled=None):
    python = python or SensorEffects(config)
    compiled = compiled or CompiledSensorEffects(config)
    python.reset(np.random.default_rng(seed))
    compiled.reset(np.random.default_rng(seed))
    assert_same_state(python, compiled)
    for k, (r, dt) in enumerate(ticks):
        assert_same_readings(python.apply(r, dt), compiled.apply(r, dt), k)
        if k % 100 == 0:
            assert_same_state(python, compiled)
    assert_same_state(python, compiled)
    return python, compiled


ALL_ON = EffectsConfig(imu=ImuEffect(), encoders=EncoderEffect(), joint_torque=JointTorqueSensorEffect(),
                       force_torque=ForceTorqueSensorEffect())
CONFIGS = {
    "default": parse_effects("default"),
    "hard": hard_effects(0),
    "yaw_drift_model": replace(ALL_ON, imu=ImuEffect(attitude_filter_time_constant_s=None)),
    "no_orientation_change": replace(ALL_ON, imu=ImuEffect(attitude_filter_time_constant_s=None,
                                                           orientation_yaw_drift=False)),
    "fast_filter_narrow_gate": replace(ALL_ON, imu=ImuEffect(attitude_filter_time_constant_s=0.05,
                                                             attitude_filter_gate_m_s2=0.3,
                                                             gyro_bias_initial_std_rad_s=1e-2)),
    "no_backlash": replace(ALL_ON, encoders=EncoderEffect(backlash_rad=0.0)),
    "wide_backlash": replace(ALL_ON, encoders=EncoderEffect(backlash_rad=0.02)),
    "no_quantization": replace(ALL_ON, encoders=EncoderEffect(quantization_rad=0.0)),
    "no_stiffness": replace(ALL_ON, encoders=EncoderEffect(stiffness_nm_per_rad=None)),
    "nominal_stiffness": replace(ALL_ON, encoders=EncoderEffect(stiffness_spread_fraction=0.0,
                                                                stiffness_nm_per_rad=JointGroupValues(1e4, 2e3, 5e2))),
    "quiet_noise": replace(ALL_ON, encoders=EncoderEffect(position_noise_std_rad=0.0, velocity_noise_std_rad_s=0.0),
                           imu=ImuEffect(gyro_noise_std_rad_s=0.0, accelerometer_noise_std_m_s2=0.0,
                                         gyro_bias_random_walk_rad_s_per_sqrt_s=0.0)),
    "imu_only": EffectsConfig(imu=ImuEffect()),
    "encoders_only": EffectsConfig(encoders=EncoderEffect()),
    "torque_and_force_torque": EffectsConfig(joint_torque=JointTorqueSensorEffect(),
                                             force_torque=ForceTorqueSensorEffect()),
    "imu_and_force_torque": EffectsConfig(imu=ImuEffect(), force_torque=ForceTorqueSensorEffect(),
                                          stiction=parse_effects("stiction").stiction),
}


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_compiled_sensor_effects_are_the_python_ones_bit_for_bit(name, monkeypatch):
    monkeypatch.setattr(NoiseBlock, "TICKS", 37)  # small blocks: the noise is drawn again many times
    config = CONFIGS[name]
    ticks = varying_readings(2100, seed=1, dt_pattern=(DT, DT, 0.0005, DT, 0.002, 0.0, DT))
    python, compiled = run_both(config, ticks, seed=5)
    # a second episode on the same objects, from another generator, with other readings
    run_both(config, varying_readings(600, seed=2), seed=6, python=python, compiled=compiled)


def test_the_default_block_size_and_the_python_block_size_give_the_same_readings(monkeypatch):
    # the compiled effects draw whole blocks ahead; the rows are the per-tick draws whatever the block size
    ticks = varying_readings(700, seed=3)
    python = SensorEffects(CONFIGS["hard"])
    python.reset(np.random.default_rng(4))
    expected = [python.apply(r, dt) for r, dt in ticks]
    for block in (1, 256):
        monkeypatch.setattr(NoiseBlock, "TICKS", block)
        compiled = CompiledSensorEffects(CONFIGS["hard"])
        compiled.reset(np.random.default_rng(4))
        for k, ((r, dt), e) in enumerate(zip(ticks, expected)):
            assert_same_readings(e, compiled.apply(r, dt), k)


def test_quantization_rounds_ties_to_even():
    enc = EncoderEffect(position_noise_std_rad=0.0, stiffness_nm_per_rad=None, backlash_rad=0.0,
                        velocity_noise_std_rad_s=0.0)
    step = enc.quantization_rad
    halves = (np.arange(NUM_JOINTS) - 15 + 0.5) * step
    assert np.sum(halves / step == np.round(halves / step * 2) / 2) > 10  # many exact ties
    r = varying_readings(1)[0][0].replaced(joint_position=halves)
    python, compiled = run_both(EffectsConfig(encoders=enc), [(r, 0.0), (r, DT)])
    assert np.array_equal(compiled.apply(r, DT).joint_position, np.rint(halves / step) * step)


def test_unchanged_fields_are_the_input_arrays_as_in_the_python_effects():
    r, _ = varying_readings(1)[0]
    for config in (EffectsConfig(imu=ImuEffect(attitude_filter_time_constant_s=None, orientation_yaw_drift=False)),
                   EffectsConfig(encoders=EncoderEffect()), EffectsConfig()):
        python, compiled = SensorEffects(config), CompiledSensorEffects(config)
        python.reset(np.random.default_rng(0))
        compiled.reset(np.random.default_rng(0))
        a, b = python.apply(r, 0.0), compiled.apply(r, 0.0)
        for name in FIELDS:
            assert (getattr(a, name) is getattr(r, name)) == (getattr(b, name) is getattr(r, name)), name
    assert compiled.apply(r, DT) is r  # no sensor effect: the identity


def test_ensure_rows_lets_the_core_run_ticks_on_its_own():
    """What a compiled loop does: ensure_rows(n), then n ticks on the core with no Python in between; the
    facade carries on from there, and all of it is the Python reference's sequence."""
    config = CONFIGS["hard"]
    ticks = varying_readings(1500, seed=7)
    python = SensorEffects(config)
    python.reset(np.random.default_rng(8))
    expected = [python.apply(r, dt) for r, dt in ticks]
    compiled = CompiledSensorEffects(config)
    compiled.reset(np.random.default_rng(8))
    for k in range(100):
        assert_same_readings(expected[k], compiled.apply(*ticks[k]), k)
    compiled.ensure_rows(1000)
    core = compiled.core
    assert core.ticks_available() >= 1000
    for name in _sim.NOISE_STREAMS:
        assert core.stream_active(name) and core.rows_available(name) >= 1000
    for k in range(100, 1100):
        r, dt = ticks[k]
        out = core.apply(r.time_s, dt, r.joint_position, r.joint_velocity, r.joint_torque, r.imu_orientation_wxyz,
                         r.imu_angular_velocity, r.imu_linear_acceleration, r.foot_force, r.foot_torque)
        assert_same_readings(expected[k], r.replaced(**dict(zip(core.changed_fields, out))), k)
    for k in range(1100, 1500):
        assert_same_readings(expected[k], compiled.apply(*ticks[k]), k)
    assert_same_state(python, compiled)


def test_make_sensor_effects_and_actuator_model_choose_the_core():
    config = parse_effects("default")
    assert type(make_sensor_effects(config)) is CompiledSensorEffects
    assert type(make_sensor_effects(config, "python")) is SensorEffects
    assert type(make_actuator_model(config.actuator)) is CompiledActuatorModel
    assert type(make_actuator_model(config.actuator, "python")) is ActuatorModel
    for make in (make_sensor_effects, make_actuator_model):
        with pytest.raises(ValueError, match="compiled"):
            make(config if make is make_sensor_effects else config.actuator, "fast")
    sim = AtlasSimulation(effects=config)
    assert sim.core == "compiled" and isinstance(sim.sensor_effects.core, _sim.SensorEffectsCore)
    assert isinstance(sim.actuator.core, _sim.ActuatorCore)
    assert type(AtlasSimulation(effects=config, core="python").sensor_effects) is SensorEffects
    with pytest.raises(ValueError, match="python"):
        AtlasSimulation(core="cpp")


# --- actuator ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("effect", [ActuatorEffect(), ActuatorEffect(bandwidth_hz=30.0, delay_ticks=3),
                                    ActuatorEffect(bandwidth_hz=None, delay_ticks=2),
                                    ActuatorEffect(bandwidth_hz=250, delay_ticks=1)])
def test_compiled_actuator_is_the_python_one_bit_for_bit(effect):
    rng = np.random.default_rng(0)
    python, compiled = ActuatorModel(effect), CompiledActuatorModel(effect)
    for episode in range(2):
        python.reset()
        compiled.reset()
        for k in range(1500):
            u = rng.uniform(-300, 300, NUM_JOINTS) if k % 50 != 7 else np.zeros(NUM_JOINTS)  # (the first is not 0)
            dt = (DT, 0.0005, DT, 0.002, DT, 0.0)[k % 6] if k > 300 else DT  # the lag's factor recomputed
            a, b = python(u, dt), compiled(u, dt)
            assert a.shape == b.shape and np.array_equal(a, b), (episode, k)
            assert not np.shares_memory(b, u)
    off = CompiledActuatorModel(None)
    u = np.ones(NUM_JOINTS)
    assert off(u, DT) is u and off.core is None


def test_compiled_actuator_checks_its_input():
    actuator = CompiledActuatorModel(ActuatorEffect(delay_ticks=1))
    assert np.array_equal(actuator(list(range(NUM_JOINTS)), DT), np.arange(NUM_JOINTS))  # a list is converted
    with pytest.raises(ValueError, match="torque_cmd"):
        actuator(np.zeros(NUM_JOINTS - 1), DT)
    with pytest.raises(ValueError, match="torque_cmd"):
        actuator(np.full(NUM_JOINTS, np.nan), DT)
    with pytest.raises(ValueError, match="dt_s"):
        actuator(np.zeros(NUM_JOINTS), -DT)
    with pytest.raises(ValueError, match="out must be"):
        actuator.core.apply_into(np.empty(NUM_JOINTS - 1), np.zeros(NUM_JOINTS), DT)
    a, b = (CompiledActuatorModel(ActuatorEffect(delay_ticks=1)) for _ in range(2))
    for k in range(5):  # the binding's two paths (a new array, or into one) are one tick
        u = np.full(NUM_JOINTS, float(k))
        assert np.array_equal(a.core.apply(u, DT), b(u, DT))
    with pytest.raises(ValueError, match="delay_ticks"):
        _sim.ActuatorCore(-1, 100.0)
    with pytest.raises(ValueError, match="bandwidth_hz"):
        _sim.ActuatorCore(0, 0.0)
    assert _sim.ActuatorCore(2, None).bandwidth_hz is None and _sim.ActuatorCore(2, None).delay_ticks == 2


# --- the boundary -----------------------------------------------------------------------------------

def test_bad_input_is_a_clear_error():
    config = CONFIGS["default"]
    effects = CompiledSensorEffects(config)
    r, _ = varying_readings(1)[0]
    with pytest.raises(RuntimeError, match="before reset"):
        effects.apply(r, DT)
    with pytest.raises(RuntimeError, match="before reset"):
        effects.ensure_rows(3)
    with pytest.raises(RuntimeError, match="before reset"):
        effects.core.apply(r.time_s, DT, r.joint_position, r.joint_velocity, r.joint_torque, r.imu_orientation_wxyz,
                           r.imu_angular_velocity, r.imu_linear_acceleration, r.foot_force, r.foot_torque)
    effects.reset(np.random.default_rng(0))
    for dt in (-DT, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="dt_s must be finite and >= 0"):
            effects.apply(r, dt)
    for name, bad in (("joint_position", np.zeros(NUM_JOINTS - 1)), ("imu_orientation_wxyz", np.zeros((2, 2))),
                      ("foot_force", np.zeros(6)), ("joint_torque", "a"), ("imu_angular_velocity", None)):
        with pytest.raises(ValueError, match=name):
            effects.apply(r.replaced(**{name: bad}), DT)
    for name in FIELDS:
        value = getattr(r, name).copy()
        value.flat[-1] = np.nan
        with pytest.raises(ValueError, match=f"sensor reading {name} is not finite"):
            effects.apply(r.replaced(**{name: value}), DT)
    with pytest.raises(ValueError, match="n_ticks"):
        effects.ensure_rows(-1)
    # the errors above changed nothing: the next ticks are the reference's first ones
    python = SensorEffects(config)
    python.reset(np.random.default_rng(0))
    for k, (reading, dt) in enumerate(varying_readings(300, seed=4)):
        assert_same_readings(python.apply(reading, dt), effects.apply(reading, dt), k)


def test_the_core_refuses_to_run_out_of_noise_or_take_bad_rows():
    core = CompiledSensorEffects(CONFIGS["default"]).core
    zeros = dict(gyro_bias=np.zeros(3), accelerometer_bias=np.zeros(3), stiffness=None,
                 joint_torque_bias=np.zeros(NUM_JOINTS), ft_offset=np.zeros((2, 2, 3)))
    with pytest.raises(RuntimeError, match="before reset"):
        core.push_noise("imu", np.zeros((1, 3, 3)))
    core.reset(**zeros)
    assert core.ticks_available() == 0
    r, _ = varying_readings(1)[0]
    args = (r.time_s, DT, r.joint_position, r.joint_velocity, r.joint_torque, r.imu_orientation_wxyz,
            r.imu_angular_velocity, r.imu_linear_acceleration, r.foot_force, r.foot_torque)
    with pytest.raises(RuntimeError, match="no noise row left for imu"):
        core.apply(*args)
    core.push_noise("imu", np.zeros((2, 3, 3)))
    core.push_noise("encoders", np.zeros((2, 2, NUM_JOINTS)))
    core.push_noise("joint_torque", np.zeros((1, NUM_JOINTS)))
    core.push_noise("force_torque", np.zeros((2, 2, 2, 3)))
    assert core.ticks_available() == 1 and core.rows_available("imu") == 2
    with pytest.raises(ValueError, match=r"out must be .* \(%d,\)" % core.changed_size):
        core.apply_into(np.empty(core.changed_size + 1), *args)
    with pytest.raises(ValueError, match="out must be"):
        core.apply_into(np.empty(core.changed_size, dtype=np.float32), *args)
    core.apply(*args)
    with pytest.raises(RuntimeError, match="no noise row left for joint_torque"):
        core.apply_into(np.empty(core.changed_size), *args)
    assert core.rows_available("imu") == 1  # nothing consumed by the failed tick
    with pytest.raises(ValueError, match="rows must have shape"):
        core.push_noise("imu", np.zeros((2, 9)))
    with pytest.raises(ValueError, match="NaN"):
        core.push_noise("joint_torque", np.full((1, NUM_JOINTS), np.nan))
    with pytest.raises(ValueError, match="unknown noise stream"):
        core.push_noise("gps", np.zeros((1, 3)))
    imu_only = CompiledSensorEffects(EffectsConfig(imu=ImuEffect())).core
    imu_only.reset(**zeros)
    with pytest.raises(RuntimeError, match="encoders effect is off"):
        imu_only.push_noise("encoders", np.zeros((1, 2, NUM_JOINTS)))
    with pytest.raises(ValueError, match="stiffness must be empty"):
        imu_only.reset(**{**zeros, "stiffness": np.ones(NUM_JOINTS)})
    for name, bad in (("gyro_bias", np.zeros(4)), ("ft_offset", np.zeros((2, 3))),
                      ("joint_torque_bias", np.full(NUM_JOINTS, np.inf)), ("stiffness", np.ones(3))):
        with pytest.raises(ValueError, match=name):
            core.reset(**{**zeros, name: bad})
    core.reset(**zeros)  # a new episode drops the rows left
    assert core.rows_available("imu") == 0 and core.attitude_wxyz is None and core.yaw_drift_rad == 0.0


def test_a_bad_core_configuration_is_a_value_error():
    for kwargs, name in (({"imu": True, "attitude_filter_time_constant_s": 0.0, "orientation_yaw_drift": True},
                          "attitude_filter_time_constant_s"),
                         ({"imu": True, "attitude_filter_time_constant_s": 1.0}, "orientation_yaw_drift"),
                         ({"encoders": True, "backlash_rad": -1e-3}, "backlash_rad"),
                         ({"encoders": True, "quantization_rad": float("nan")}, "quantization_rad"),
                         ({"encoders": True, "stiffness_nm_per_rad": np.zeros(NUM_JOINTS)}, "stiffness_nm_per_rad"),
                         ({"encoders": True, "stiffness_nm_per_rad": np.ones(3)}, "stiffness_nm_per_rad"),
                         ({"imu": 1}, "imu"),
                         ({"imu": True, "gyro_bias_random_walk_rad_s_per_sqrt_s": -1.0},
                          "gyro_bias_random_walk_rad_s_per_sqrt_s")):
        with pytest.raises(ValueError, match=name):
            _sim.SensorEffectsCore(**kwargs)


# --- the whole env ----------------------------------------------------------------------------------

def _same(a, b, path="") -> None:
    if isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), path
        for key in a:
            _same(a[key], b[key], f"{path}.{key}")
    elif isinstance(a, (list, tuple)):
        assert type(a) is type(b) and len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            _same(x, y, f"{path}[{i}]")
    elif isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        assert np.array_equal(a, b, equal_nan=True), path
    elif isinstance(a, float) and np.isnan(a):
        assert isinstance(b, float) and np.isnan(b), path
    else:
        assert a == b, path


def _walk_rollout(monkeypatch, core: str, steps: int):
    monkeypatch.setattr(standing, "AtlasSimulation", functools.partial(AtlasSimulation, core=core))
    env = gym.make("AtlasWalk-v1", randomization="hard", episode_s=10.0).unwrapped
    obs, info = env.reset(seed=11)
    assert env.sim.core == core
    action_rng = np.random.default_rng(0)
    out = [(obs, info)]
    for _ in range(steps):
        action = action_rng.uniform(-0.3, 0.3, env.action_space.shape).astype(np.float32)
        obs, reward, terminated, truncated, info = env.step(action)
        out.append((obs, reward, terminated, truncated, info))
        if terminated or truncated:
            break
    env.close()
    return out


@pytest.mark.slow
def test_a_hard_walk_is_the_same_with_either_effects_core(monkeypatch):
    compiled = _walk_rollout(monkeypatch, "compiled", 100)
    python = _walk_rollout(monkeypatch, "python", 100)
    assert len(compiled) == len(python) > 50
    for k, (a, b) in enumerate(zip(compiled, python)):
        _same(a, b, f"step {k}")
