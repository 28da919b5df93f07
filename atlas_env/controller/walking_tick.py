"""A walking QP tick in one compiled call (``_core.WalkingTickCore``, src/whole_body_core/walking_tick.hpp).

While a walk follows its plan, most QP ticks change nothing but numbers: walking checks for a touchdown or the
transfer's end, updates the step adjustment's trigger and evaluates the ICP plan; balance evaluates the pelvis
height's profile; the core evaluates the tasks, solves the QP and the inverse dynamics; the servo is
re-referenced. The compiled core runs that whole tick, operation for operation as the Python controller does
over the compiled stages (the same torques bit for bit, ``tests/test_walking_tick.py``). Python keeps every
decision: after each of its own QP ticks the controller arms the core with what stays constant until the walk's
next event (:meth:`~atlas_env.controller.walking.WalkingController.core_plan`,
:meth:`~atlas_env.controller.balance.StandingBalance.core_constants`), and the core hands a tick back, before
changing anything, when it holds an event (a transfer's end, a touchdown, the trigger firing) or when what it was
armed with changed (new knobs, a replanned swing, a goal, a reset: the keys).
"""

from __future__ import annotations

import operator


class CompiledWalkingTick:
    """The compiled walking tick over a controller's compiled stages (``tick_core``: its
    ``_core.ControllerTickCore``) and compiled whole-body core."""

    def __init__(self, tick_core, estimator, servo, whole_body):
        from ._core import WalkingTickCore  # the compiled module: built by the package's install

        self.tick_core, self.whole_body = tick_core, whole_body
        self.core = WalkingTickCore(tick_core, estimator._core, servo._core, whole_body._core)
        self._key = None  # ((objects, values) of walking, of balance) while armed
        self._trigger = None  # the walking's trigger the core was armed with (its state written back there)
        self.frame_names: tuple[str, ...] = ()
        self.in_contact: tuple[bool, bool] = (True, True)
        self.icp_gains = None
        self.heading = None

    @property
    def armed(self) -> bool:
        return self._key is not None

    def arm(self, walking, balance, dt_s: float) -> bool:
        """Arm the core for the walk's next QP ticks; False (and not armed) when a tick needs Python."""
        plan = walking.core_plan(balance.omega0)
        constants = balance.core_constants() if plan is not None else None
        if constants is None:
            return False
        gains = self.whole_body.icp_gains_array(plan["icp_gains"])
        heading = plan["heading"]
        self.core.arm(
            self.whole_body._core, plan["swing"], plan["swing_side"], plan["times"], plan["touchdown"],
            plan["first_cmp"], plan["first_segment_end"], plan["transfer_start_icp"], plan["transfer_start_rate"],
            plan["transfer_end_icp"], plan["transfer_end_rate"], plan["trigger_active"], plan["steps_taken"],
            plan["icp_des_previous"], constants["height_move"], dt_s, constants["omega0"], plan["in_contact"], gains,
            heading, heading, constants["posture_ref"], constants["posture_weight"], constants["frame_names"],
            plan["trigger"])
        balance.pelvis_rotation_ref = balance.chest_rotation_ref = heading  # (as balance.core_request sets them)
        self.frame_names, self.in_contact = tuple(constants["frame_names"]), plan["in_contact"]
        self.icp_gains, self.heading = plan["icp_gains"], heading
        self._key = (walking.core_plan_key(), balance.core_constants_key())
        self._trigger = walking._step_trigger
        return True

    def matches(self, walking, balance) -> bool:
        """Whether what the core was armed with still holds (the same objects, the same numbers)."""
        (objects, values), (balance_objects, balance_values) = self._key
        now_objects, now_values = walking.core_plan_key()
        now_balance_objects, now_balance_values = balance.core_constants_key()
        return (now_values == values and now_balance_values == balance_values
                and all(map(operator.is_, now_objects, objects))
                and all(map(operator.is_, now_balance_objects, balance_objects)))

    def release(self, omega0: float) -> None:
        """Disarm; the trigger's state as the core left it goes back to the trigger it was armed with."""
        if self._key is None:
            return
        self._key = None
        self.core.disarm()
        state = self.core.trigger
        if state[6]:  # updated
            swing, fired, ex, ey, last, recovering, _, remaining = state
            self._trigger.restore(swing, fired, ex, ey, last, recovering, remaining, omega0)
