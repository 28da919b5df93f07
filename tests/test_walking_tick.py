"""The compiled walking QP tick (``atlas_env.controller.walking_tick``, ``_core.WalkingTickCore``) against the
controller's QP ticks in Python over the same compiled stages: the same torques, estimate, diagnostics and
walking state bit for bit through touchdowns, step adjustments, re-timings and a swing moved mid-way; what it
hands back to Python; its bad input."""

from __future__ import annotations

import hashlib
from dataclasses import replace

import numpy as np
import pytest

from atlas_env.envs.simulation import Push


def _walk(robot, effects="all", seed=5, pushes=True, steps=8):
    from atlas_env.envs.standing import make_run
    from atlas_env.envs.walk import plan_from_command

    robot, sim, ctrl = make_run(effects, seed, 250.0, robot)
    feet = ctrl.walking.feet_from_terms(ctrl.terms)
    ctrl.walk(plan_from_command(0.4, 0.0, 0.0, steps, feet["l"].position, feet["r"].position))
    if pushes:  # hard enough to adjust a step (the trigger fires) while the filter runs in the core
        sim.pushes = [Push((0.0, 250.0, 0.0), 1.31, 0.15)]
    return sim, ctrl


def _trace(sim, ctrl, ticks, between=None):
    """A digest of every QP tick's torque, diagnostics and walking plan (``between(ctrl)`` after each QP tick)."""
    h = hashlib.sha256()

    def after_qp_tick():
        d, w = ctrl.diagnostics, ctrl.walking
        for a in (ctrl.last_torque, d.com, d.icp, d.icp_des, d.cmp_des, w.icp_des, w.icp_rate_des):
            h.update(np.asarray(a, dtype=float).tobytes())
        h.update(repr((d.qp_solved, d.qp_status, d.qp_iterations, d.newton_euler_residual, w.steps_taken)).encode())
        h.update(repr(_trigger_state(ctrl)).encode())
        if between is not None:
            between(ctrl)
        return False

    sim.run(ctrl, ticks, after_qp_tick)
    return h.hexdigest()


def _trigger_state(ctrl) -> tuple:
    """The step trigger's state after this QP tick: the core's while it is armed and has updated it (it goes back
    to Python's trigger at the next event), else the Python trigger's."""
    wt = ctrl._walking_core
    if wt is not None and wt.armed and wt.core.trigger[6]:
        return wt.core.trigger[:6]
    t = ctrl.walking._step_trigger
    swing, fired = (-1 if x is None else x for x in (t._swing, t._fired_swing))
    ex, ey = t._error if t._error is not None else (0.0, 0.0)
    return swing, fired, ex, ey, 0.0 if t._last_time_s is None else t._last_time_s, t.recovering


def _pair(robot, **kwargs):
    (sim_a, ctrl_a), (sim_b, ctrl_b) = _walk(robot, **kwargs), _walk(robot, **kwargs)
    ctrl_a.use_walking_core = False  # Python's QP ticks over the same compiled stages
    return (sim_a, ctrl_a), (sim_b, ctrl_b)


def _assert_same_walk(ctrl_a, ctrl_b, sim_a, sim_b):
    ctrl_b._release_walking_tick()  # the trigger's state written back
    np.testing.assert_array_equal(sim_a.data.qpos, sim_b.data.qpos)
    np.testing.assert_array_equal(sim_a.data.qvel, sim_b.data.qvel)
    wa, wb = ctrl_a.walking, ctrl_b.walking
    assert wa.touchdowns == wb.touchdowns and wa.steps_taken == wb.steps_taken
    assert repr(wa.step_adjustments) == repr(wb.step_adjustments)
    ta, tb = wa._step_trigger, wb._step_trigger
    assert (ta._swing, ta._error, ta._last_time_s, ta._fired_swing, ta.recovering, ta.excess_m) == \
        (tb._swing, tb._error, tb._last_time_s, tb._fired_swing, tb.recovering, tb.excess_m)
    da, db = ctrl_a.diagnostics, ctrl_b.diagnostics
    assert (da.rho_min, da.base_residual, da.torque_ratio_max) == (db.rho_min, db.base_residual, db.torque_ratio_max)
    np.testing.assert_array_equal(da.cop, db.cop)
    for name in ("com", "com_velocity", "centroidal_map", "momentum"):
        np.testing.assert_array_equal(getattr(ctrl_a.terms, name), getattr(ctrl_b.terms, name), err_msg=name)
    np.testing.assert_array_equal(ctrl_a.terms.contact_points["l"], ctrl_b.terms.contact_points["l"])
    la, lb = ctrl_a.last_qp_tick, ctrl_b.last_qp_tick
    np.testing.assert_array_equal(la.solution.joint_torque, lb.solution.joint_torque)
    np.testing.assert_array_equal(la.balance.support_hull, lb.balance.support_hull)
    assert la.walking.icp_gains == lb.walking.icp_gains and la.walking.feet_in_contact == lb.walking.feet_in_contact


def test_the_walking_core_equals_pythons_qp_ticks_through_pushes_and_step_adjustments(robot):
    (sim_a, ctrl_a), (sim_b, ctrl_b) = _pair(robot)
    ticks = 7600  # the whole walk of 8 steps and back to standing
    assert _trace(sim_a, ctrl_a, ticks) == _trace(sim_b, ctrl_b, ticks)
    _assert_same_walk(ctrl_a, ctrl_b, sim_a, sim_b)
    qp_ticks = ticks // 4
    assert ctrl_a.walking_core_ticks == 0
    # most walking QP ticks in the core: each step's events (a touchdown, a transfer's end) and the adjusted
    # steps' ticks in Python
    assert ctrl_b.walking_core_ticks > 0.7 * qp_ticks
    assert len(ctrl_b.walking.step_adjustments) >= 2 and ctrl_b.walking.steps_taken >= 8
    assert not ctrl_b.walking.walking  # it stood again (the end of the walk, an event)


def test_knobs_a_retiming_and_a_moved_swing_go_through_python_and_stay_equal(robot):
    (sim_a, ctrl_a), (sim_b, ctrl_b) = _pair(robot, pushes=False)
    counts = {id(ctrl_a): {"knobs": 0, "moved": 0}, id(ctrl_b): {"knobs": 0, "moved": 0}}

    def between(ctrl):  # the same changes on both, after the same QP ticks
        w, t, seen = ctrl.walking, ctrl.time_s, counts[id(ctrl)]
        k = int(round(t * 250))
        if k % 25 == 3:  # new gains and timing every 0.1 s (as the residual's actions)
            gains = replace(w.knobs.icp_gains, kp_parallel=7.5 + 0.5 * ((k // 25) % 3))
            remaining = 0.25 if w.swing is not None and (k // 25) % 2 else None
            ctrl.set_knobs(replace(w.knobs, icp_gains=gains, swing_remaining_s=remaining))
            seen["knobs"] += 1
        if k >= 330 and w.swing is not None and not seen["moved"] and w.swing.start_time < t - 0.1:
            step = w.swing.step
            w.move_swing_step(ctrl.terms, t, replace(step, position=np.asarray(step.position) + [0.02, 0.0, 0.0]))
            seen["moved"] += 1

    assert _trace(sim_a, ctrl_a, 3000, between) == _trace(sim_b, ctrl_b, 3000, between)
    _assert_same_walk(ctrl_a, ctrl_b, sim_a, sim_b)
    assert counts[id(ctrl_a)] == counts[id(ctrl_b)]
    seen = counts[id(ctrl_b)]
    assert seen["knobs"] > 20 and seen["moved"] == 1 and len(ctrl_b.walking.swing_retimings) > 0
    assert ctrl_b.walking_core_ticks > 0.3 * 750


def test_a_reset_mid_walk_starts_the_walking_core_over(robot):
    (sim_a, ctrl_a), (sim_b, ctrl_b) = _pair(robot, pushes=False)
    for sim, ctrl in ((sim_a, ctrl_a), (sim_b, ctrl_b)):
        sim.run(ctrl, 1203)
        ctrl.reset(sim.readings(), sim.data.qpos[:2].copy())
    assert ctrl_b.walking_core_ticks == 0
    assert _trace(sim_a, ctrl_a, 400) == _trace(sim_b, ctrl_b, 400)  # standing again, the same
    assert ctrl_b.walking_core_ticks == 0  # standing: Python's ticks (the capture step's rule runs each)


def test_the_walking_core_refuses_bad_input(robot):
    sim, ctrl = _walk(robot, pushes=False)
    sim.run(ctrl, 41)
    wt = ctrl._walking_core
    assert wt is not None and wt.armed
    plan = ctrl.walking.core_plan(ctrl.balance.omega0)
    constants = ctrl.balance.core_constants()
    args = dict(whole_body=ctrl.whole_body._core, swing=plan["swing"], swing_side=plan["swing_side"],
                times=plan["times"], touchdown=plan["touchdown"], first_cmp=plan["first_cmp"],
                first_segment_end=plan["first_segment_end"], transfer_start_icp=plan["transfer_start_icp"],
                transfer_start_rate=plan["transfer_start_rate"], transfer_end_icp=plan["transfer_end_icp"],
                transfer_end_rate=plan["transfer_end_rate"], trigger_active=plan["trigger_active"],
                steps_taken=plan["steps_taken"], icp_des_previous=plan["icp_des_previous"],
                height_move=constants["height_move"], dt_s=0.004, omega0=constants["omega0"],
                in_contact=plan["in_contact"], icp_gains=ctrl.whole_body.icp_gains_array(plan["icp_gains"]),
                pelvis_rotation_ref=plan["heading"], chest_rotation_ref=plan["heading"],
                posture_ref=constants["posture_ref"], posture_weight=constants["posture_weight"],
                frame_names=constants["frame_names"], trigger=plan["trigger"])
    core = wt.core
    core.arm(**args)  # the good arguments arm it
    bad = [("posture_ref", np.zeros(3), "posture_ref"), ("first_cmp", [np.nan, 0.0], "first_cmp"),
           ("in_contact", (False, False), "in_contact"), ("dt_s", 0.0, "dt_s"), ("swing_side", 2, "swing_side"),
           ("times", [0.0, 1.0, 0.2], "times"), ("frame_names", ["pelvis", "nowhere"], "nowhere"),
           ("trigger", plan["trigger"][:4] + [0.5] + plan["trigger"][5:], "integers"),
           ("trigger", [np.inf] * 11, "only threshold_m"), ("height_move", [1.0, 1.0, -1.0, 0.0], "duration"),
           ("icp_gains", np.zeros(6), "icp_gains")]
    for name, value, message in bad:
        with pytest.raises(ValueError, match=message):
            core.arm(**{**args, name: value})
    core.disarm()
    with pytest.raises(RuntimeError, match="before arm"):
        core.tick(ctrl.time_s)
    core.arm(**args)
    with pytest.raises(ValueError, match="time_s"):
        core.tick(np.nan)
