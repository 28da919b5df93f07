"""The compiled tick between QP ticks (``AtlasController.compiled_tick``) against the controller's own
``tick``: the same torques and the same estimate bit for bit on a walk with every effect; its bad input."""

from __future__ import annotations

import numpy as np
import pytest

from atlas_env.controller.controller import AtlasController, ControllerConfig
from atlas_env.controller.interfaces import SensorReadings

TICKS = 1500


def _walking_run(robot, seed=3):
    from atlas_env.envs.standing import make_run
    from atlas_env.envs.walk import plan_from_command

    robot, sim, ctrl = make_run("all", seed, 250.0, robot)
    feet = ctrl.walking.feet_from_terms(ctrl.terms)
    ctrl.walk(plan_from_command(0.4, 0.0, 0.0, 6, feet["l"].position, feet["r"].position))
    return sim, ctrl


def test_readings_array_round_trips(robot):
    sim, _ = _walking_run(robot)
    r = sim.readings()
    a = r.as_array()
    assert a.shape == (SensorReadings.ARRAY_SIZE,) and a[0] == r.time_s
    back = SensorReadings.from_array(a)
    for name in ("time_s",) + SensorReadings._FIELDS:
        np.testing.assert_array_equal(getattr(back, name), getattr(r, name), err_msg=name)
    with pytest.raises(ValueError, match="shape"):
        SensorReadings.from_array(a[:-1])


def test_compiled_tick_equals_the_controllers_tick_bit_for_bit_on_a_walk_with_every_effect(robot):
    (sim_a, ctrl_a), (sim_b, ctrl_b) = _walking_run(robot), _walking_run(robot)
    compiled = ctrl_b.compiled_tick()
    assert compiled is not None and ctrl_b.compiled_tick() is compiled  # built once
    steps_before = len(ctrl_a.walking.plan)
    for k in range(TICKS):
        torque_a = ctrl_a.tick(sim_a.readings()).torque
        readings = sim_b.readings()
        if ctrl_b.ticks_to_qp_tick == 0:
            torque_b = ctrl_b.tick(readings).torque
        else:
            compiled.set_last_torque(ctrl_b.last_torque)
            torque_b = compiled.tick(readings.as_array())
            ctrl_b.ticked(1, readings.time_s, torque_b)
        np.testing.assert_array_equal(torque_a, torque_b, err_msg=f"torque at tick {k}")
        sim_a.step(torque_a)
        sim_b.step(torque_b)
    np.testing.assert_array_equal(ctrl_a.state.q, ctrl_b.state.q)
    np.testing.assert_array_equal(ctrl_a.state.v, ctrl_b.state.v)
    assert ctrl_a.time_s == ctrl_b.time_s and ctrl_a._tick == ctrl_b._tick
    assert len(ctrl_a.walking.plan) < steps_before  # it walked


def test_compiled_tick_refuses_bad_readings_and_the_python_core_has_none(robot):
    sim, ctrl = _walking_run(robot)
    ctrl.tick(sim.readings())  # a QP tick: the servo has its reference
    compiled = ctrl.compiled_tick()
    good = sim.readings().as_array()
    for index, name in ((5, "joint_position"), (92, "imu_orientation_wxyz"), (110, "foot_torque")):
        bad = good.copy()
        bad[index] = np.nan
        with pytest.raises(ValueError, match=f"sensor reading {name} is not finite"):
            compiled.tick(bad)
    bad = good.copy()
    bad[91:95] = [3.0, 0.0, 0.0, 0.0]
    with pytest.raises(ValueError, match="unit quaternion"):
        compiled.tick(bad)
    with pytest.raises(ValueError, match="shape"):
        compiled.tick(good[:-1])
    with pytest.raises(ValueError, match="ticks must be"):
        ctrl.ticked(ctrl.ticks_to_qp_tick + 1, 0.0, good[:30])
    assert AtlasController(robot, ControllerConfig(core="python")).compiled_tick() is None
