"""Joint-level servo at the physics rate (1 kHz), between the slower QP ticks.

The QP gives a feed-forward torque ``tau_ff`` and joint accelerations ``qdd_d``. At each QP tick the
desired joint state is reset to the measured one and then integrated from ``qdd_d``:
``qd_d += qdd_d dt``, ``q_d += qd_d dt``; the servo adds ``Kp (q_d - q) + Kd (qd_d - qd)``. This is the
seed's "velocity from integrating the QP's accelerations", and it is what keeps a 250 Hz QP with held
torques stable at high task gains (measured on the throwaway prototype, see DESIGN.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..robot import JOINT_NAMES


@dataclass(frozen=True)
class JointServoGains:
    """Per-group PD gains (N m/rad, N m s/rad); light links get low gains so the explicit loop is stable."""

    legs_back: tuple[float, float] = (1000.0, 30.0)
    arms: tuple[float, float] = (300.0, 10.0)
    wrists_neck: tuple[float, float] = (50.0, 2.0)

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        kp, kd = np.empty(len(JOINT_NAMES)), np.empty(len(JOINT_NAMES))
        for i, name in enumerate(JOINT_NAMES):
            if name.startswith("neck") or name.endswith(("uwy", "mwx", "lwy")):
                kp[i], kd[i] = self.wrists_neck
            elif "_arm_" in name:
                kp[i], kd[i] = self.arms
            else:
                kp[i], kd[i] = self.legs_back
        return kp, kd


class JointServo:
    def __init__(self, gains: JointServoGains = JointServoGains()):
        self.kp, self.kd = gains.arrays()
        n = len(JOINT_NAMES)
        self.q_des, self.qd_des, self.qdd_des, self.tau_ff = (np.zeros(n) for _ in range(4))

    def set_reference(self, q: np.ndarray, qd: np.ndarray, qdd_des: np.ndarray, tau_ff: np.ndarray) -> None:
        self.q_des, self.qd_des = q.copy(), qd.copy()
        self.qdd_des, self.tau_ff = qdd_des.copy(), tau_ff.copy()

    def __call__(self, q: np.ndarray, qd: np.ndarray, dt_s: float) -> np.ndarray:
        tau = self.tau_ff + self.kp * (self.q_des - q) + self.kd * (self.qd_des - qd)
        self.qd_des = self.qd_des + self.qdd_des * dt_s
        self.q_des = self.q_des + self.qd_des * dt_s
        return tau
