"""A walking (or standing) QP tick in one compiled call (``_core.WalkingTickCore``,
src/whole_body_core/walking_tick.hpp).

While a walk follows its plan, or the robot stands, most QP ticks change nothing but numbers: walking checks for
a touchdown or the transfer's end, updates the step adjustment's trigger and evaluates the ICP plan (standing:
the capture step's check that the ICP stays in the CMP's reach); balance evaluates the pelvis height's profile;
the core evaluates the tasks, solves the QP and the inverse dynamics; the servo is re-referenced. The compiled
core runs that whole tick, operation for operation as the Python controller does over the compiled stages (the
same torques bit for bit, ``tests/test_walking_tick.py``). Python keeps every decision: after each of its own QP
ticks the controller arms the core with what stays constant until the next event
(:meth:`~atlas_env.controller.walking.WalkingController.core_plan`,
:meth:`~atlas_env.controller.balance.StandingBalance.core_constants`,
:meth:`~atlas_env.controller.capture_step.CaptureStep.core_check`), and the core hands a tick back, before
changing anything, when it holds an event (a transfer's end, a touchdown, a trigger firing or too near its
threshold, the ICP outside the reach) or when what it was armed with changed (a new plan, a moved swing, a goal,
a reset: the keys; new knobs arm it again without a Python tick).
"""

from __future__ import annotations

import operator

import numpy as np


class CompiledWalkingTick:
    """The compiled walking tick over a controller's compiled stages (``tick_core``: its
    ``_core.ControllerTickCore``, with ``estimator`` and ``servo``) and compiled whole-body core."""

    def __init__(self, tick_core, estimator, servo, whole_body):
        from ._core import WalkingTickCore  # the compiled module: built by the package's install

        self.tick_core, self.servo, self.whole_body = tick_core, servo, whole_body
        self.core = WalkingTickCore(tick_core, estimator._core, servo._core, whole_body._core)
        self._key = None  # the keys of what it was armed with, while armed
        self._standing = False
        self._trigger = None  # the trigger the core runs (walking's or the capture step's; None: none)
        self.frame_names: tuple[str, ...] = ()
        self.in_contact: tuple[bool, bool] = (True, True)
        self.walking_output = None  # (feet in contact, icp_gains, heading) of the walk's WalkingOutput; None standing
        self._capsule = None

    @property
    def capsule(self):
        """The core's QP tick as controller_tick_api.hpp's C ABI, for a physics loop (made once)."""
        if self._capsule is None:
            self._capsule = self.core.capsule()
        return self._capsule

    @property
    def armed(self) -> bool:
        return self._key is not None

    def arm(self, walking, balance, capture, dt_s: float) -> bool:
        """Arm the core for the next QP ticks; False (and not armed) when a tick needs Python."""
        constants = balance.core_constants()
        if constants is None:
            return False
        if walking.walking:
            plan = walking.core_plan(balance.omega0)
            if plan is None:
                return False
            heading = plan.pop("heading")
            args = dict(plan, pelvis_rotation_ref=heading, chest_rotation_ref=heading, standing=False,
                        standing_icp_des=(0.0, 0.0), **_NO_CAPTURE)
            trigger = walking._step_trigger
            self.walking_output = (plan["in_contact"], plan["icp_gains"], heading)
        else:
            check = capture.core_check()
            if check is None:
                return False
            trigger = check.pop("trigger")  # None: the capture step is off
            args = dict(self._standing_walk(walking), **balance.core_standing(), **check, standing=True)
            self.walking_output = None
        gains = self.whole_body.icp_gains_array(args.pop("icp_gains"))
        self.core.arm(self.whole_body._core, **args, icp_gains=gains,
                      trigger=(trigger or walking._step_trigger).as_array(), height_move=constants["height_move"],
                      dt_s=dt_s, omega0=constants["omega0"], posture_ref=constants["posture_ref"],
                      posture_weight=constants["posture_weight"], frame_names=constants["frame_names"])
        # The ankles of the feet in contact torque-only, as Python's QP tick sets them before the servo's new
        # reference (a no-op unless the support changed, e.g. after the servo's reset).
        self.servo.set_support_ankles(args["in_contact"])
        self.frame_names, self.in_contact = tuple(constants["frame_names"]), args["in_contact"]
        self._standing, self._trigger = not walking.walking, trigger
        self._key = self._keys(walking, balance, capture)
        return True

    @staticmethod
    def _standing_walk(walking) -> dict:
        """The walking part of the core's arguments while standing (no transfer, swing or step trigger)."""
        return dict(swing=False, swing_side=0, times=(0.0, 0.0, 0.0), touchdown=(0.0, 0.0, 0.0),
                    icp_plan=np.zeros((6, 2)), trigger_active=False, steps_taken=walking.steps_taken,
                    icp_des_previous=(0.0, 0.0), in_contact=(True, True))

    def _keys(self, walking, balance, capture) -> tuple:
        """What the arming read, as (objects, values) pairs: walking's, balance's, and standing balance's
        references and the capture step's (walking: the heading is walking's, the capture step's check is off)."""
        if self._standing:
            return walking.core_plan_key(), balance.core_constants_key(), balance.core_standing_key(), \
                capture.core_check_key()
        return walking.core_plan_key(), balance.core_constants_key()

    def matches(self, walking, balance, capture) -> bool:
        """Whether what the core was armed with still holds (the same objects, the same numbers)."""
        for (objects, values), (now_objects, now_values) in zip(self._key, self._keys(walking, balance, capture)):
            if now_values != values or not all(map(operator.is_, now_objects, objects)):
                return False
        return True

    def write_back(self, omega0: float) -> None:
        """The trigger's state as the core updated it, into the trigger it was armed with (after every tick of
        the core: the Python object reads as Python's own tick would have left it)."""
        state = self.core.trigger
        if state[6] and self._trigger is not None:  # updated since the arming
            swing, fired, ex, ey, last, recovering, _, remaining = state
            self._trigger.restore(swing, fired, ex, ey, last, recovering, remaining, omega0)

    def release(self) -> None:
        """Disarm (the trigger was written back after the core's last tick)."""
        if self._key is not None:
            self._key = None
            self.core.disarm()


# The capture step's part of the core's arguments while walking (its check runs standing only).
_NO_CAPTURE = dict(capture_active=False, capture_planes=np.zeros((0, 3)), capture_marks=np.zeros(8),
                   capture_reuse_m=0.0, capture_trigger_index=0, capture_horizon_s=0.0)
