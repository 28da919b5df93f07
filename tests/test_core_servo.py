"""The compiled joint servo (``joint_servo.CompiledJointServo``) against the Python reference ``JointServo``:
the same torques bit for bit over sequences of references, support changes and ticks, for the default, the
torque-only and a configuration with every term on; and its bad input."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from atlas_env.constants import JOINT_NAMES
from atlas_env.controller.joint_servo import CompiledJointServo, GroupGains, JointServo, JointServoGains

N = len(JOINT_NAMES)
EVERY_TERM = JointServoGains(
    legs_back=GroupGains(k_ff_qd=0.5, k_tau_p=0.3, k_tau_i=5.0, k_qd=40.0),
    arms=GroupGains(k_ff_qd=0.2, k_tau_p=0.3, k_tau_i=3.0, k_q_p=300.0, k_q_v=10.0, k_q_i=100.0),
    integral_limit_nm=2.0)  # small: the clips act


@pytest.mark.parametrize("gains", [JointServoGains(), replace(JointServoGains(), hybrid=False), EVERY_TERM],
                         ids=["default", "torque-only", "every-term"])
def test_compiled_servo_equals_the_python_servo_bit_for_bit(gains):
    rng = np.random.default_rng(7)
    reference, compiled = JointServo(gains), CompiledJointServo(gains)
    for episode in range(3):
        reference.reset()
        compiled.reset()
        for tick in range(400):
            q, qd, tau = rng.normal(scale=0.5, size=N), rng.normal(scale=2.0, size=N), rng.normal(scale=50.0, size=N)
            if tick % 4 == 0:  # a QP tick: the support may change, a new reference
                support = [(True, True), (True, False), (False, True)][rng.integers(3)]
                qdd, tau_ff = rng.normal(scale=20.0, size=N), rng.normal(scale=80.0, size=N)
                for servo in (reference, compiled):
                    servo.set_support_ankles(support)
                    servo.set_reference(q, qd, qdd, tau_ff)
            expected, got = reference(q, qd, tau, 0.001), compiled(q, qd, tau, 0.001)
            np.testing.assert_array_equal(expected, got)
        np.testing.assert_array_equal(reference.q_des, compiled._core.q_des)
        np.testing.assert_array_equal(reference._q_int, compiled._core.q_int)
        np.testing.assert_array_equal(reference._tau_int, compiled._core.tau_int)


def test_compiled_servo_bad_input_is_a_clear_error():
    servo = CompiledJointServo()
    with pytest.raises(RuntimeError, match="before set_reference"):
        servo(np.zeros(N), np.zeros(N), np.zeros(N), 0.001)
    with pytest.raises(ValueError, match="tau_ff contains NaN"):
        servo.set_reference(np.zeros(N), np.zeros(N), np.zeros(N), np.full(N, np.nan))
    servo.set_reference(np.zeros(N), np.zeros(N), np.zeros(N), np.zeros(N))
    with pytest.raises(ValueError, match="qd must have shape"):
        servo(np.zeros(N), np.zeros(N - 1), np.zeros(N), 0.001)
    with pytest.raises(ValueError, match="dt_s must be positive"):
        servo(np.zeros(N), np.zeros(N), np.zeros(N), 0.0)
