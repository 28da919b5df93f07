"""The capture step: its rule (where, which foot, when, when not), its config, and the physics it buys."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from atlas_env.benchmark import stands_still
from atlas_env.cli import main
from atlas_env.controller.capture_step import (CaptureStep, CaptureStepConfig, CaptureStepKnobs, capture_footstep,
                                               swing_side)
from atlas_env.controller.config_io import ConfigError
from atlas_env.controller.controller import ControllerConfig
from atlas_env.controller.dynamics import compute_terms
from atlas_env.controller.balance import CONTROLLED_FRAMES, POINT_FRAMES
from atlas_env.controller.footsteps import Footstep, FootstepLimits, reachable_step
from atlas_env.controller.support_polygon import SupportPolygon
from atlas_env.envs.atlas_stand import AtlasStandEnv
from atlas_env.envs.simulation import Push
from atlas_env.envs.standing import make_run, run_standing

OMEGA0 = 3.0
HALF_LENGTH_M, HALF_WIDTH_M = 0.13, 0.06  # a sole about Atlas's


def _sole(centre_xy) -> np.ndarray:
    x, y = centre_xy
    return np.array([[x + dx, y + dy] for dx in (-HALF_LENGTH_M, HALF_LENGTH_M)
                     for dy in (-HALF_WIDTH_M, HALF_WIDTH_M)])


def _feet(left_xy=(0.0, 0.125), right_xy=(0.0, -0.125)):
    feet = {"l": Footstep("l", np.array([*left_xy, 0.0]), 0.0), "r": Footstep("r", np.array([*right_xy, 0.0]), 0.0)}
    return feet, {s: _sole(f.position[:2]) for s, f in feet.items()}


# ---- the rule ---------------------------------------------------------------------------------------------

def test_the_step_goes_to_the_predicted_icp_at_touchdown_within_reach():
    feet, soles = _feet()
    icp = np.array([0.2, -0.02])
    step, predicted = capture_footstep(icp, feet["r"], soles["r"], "l", OMEGA0, 0.4, 0.01, FootstepLimits())
    cmp = np.array([HALF_LENGTH_M - 0.01, -0.125 + HALF_WIDTH_M - 0.01])  # the stance sole's nearest point, shrunk
    expected = cmp + math.exp(OMEGA0 * 0.4) * (icp - cmp)
    assert predicted == pytest.approx(expected, abs=1e-12)
    assert step.side == "l" and step.position[:2] == pytest.approx(expected, abs=1e-12) and step.yaw_rad == 0.0
    # Past the leg's reach the step is clamped to it, in the stance foot's frame.
    far, predicted = capture_footstep(np.array([0.4, 0.0]), feet["r"], soles["r"], "l", OMEGA0, 0.4, 0.01,
                                      FootstepLimits())
    assert predicted[0] > 1.0 and far.position[0] == pytest.approx(0.5) and far.position[1] > 0.05
    crossing = reachable_step(feet["r"], "l", np.array([0.1, -0.3]))
    assert crossing.position[1] == pytest.approx(-0.125 + 0.18)  # never across the stance foot


def test_the_swing_foot_follows_the_push():
    feet, _ = _feet()
    assert swing_side(np.array([0.01, 0.05]), feet) == "l"  # sideways: the foot on the push's side
    assert swing_side(np.array([0.01, -0.05]), feet) == "r"
    assert swing_side(np.array([0.05, 0.001]), feet) == "l"  # straight ahead, feet level: the side it leans to
    assert swing_side(np.array([0.05, -0.001]), feet) == "r"
    staggered, _ = _feet(left_xy=(0.2, 0.125))
    assert swing_side(np.array([0.05, 0.01]), staggered) == "r"  # forward: the foot behind
    assert swing_side(np.array([-0.05, -0.01]), staggered) == "l"  # backward: the foot behind the push


def test_the_trigger_ignores_an_icp_over_the_feet_and_fires_when_it_leaves_them():
    feet, soles = _feet()
    capture = CaptureStep(CaptureStepConfig(), cmp_margin_m=0.01)
    rng = np.random.default_rng(0)
    t = 0.0
    for _ in range(2500):  # 10 s at 250 Hz, the ICP jittering over the feet up to the shrunk polygon's edge
        t += 0.004
        icp = np.array([rng.uniform(-0.11, 0.11), rng.uniform(-0.17, 0.17)])
        assert not capture.fires(icp, soles, t, OMEGA0)
    fired_at = None
    for k in range(100):  # pushed forward at 1 m/s
        t += 0.004
        if capture.fires(np.array([0.1 + 0.004 * k, 0.0]), soles, t, OMEGA0):
            fired_at = 0.1 + 0.004 * k
            break
    # predicted exp(w 0.2) |xi - cmp| = 1.82 x |xi - 0.12| > 0.02 m: past 0.131 m, after the low-pass's lag
    assert fired_at is not None and 0.131 < fired_at < 0.16
    decision = capture.plan(np.array([fired_at, 0.0]), soles, feet, t, OMEGA0)
    assert decision is not None and capture.steps_taken == 1
    assert decision.swing_duration_s == CaptureStepConfig().swing_duration_s


def test_a_step_that_would_make_things_worse_is_declined():
    """Pushed sideways past the outer foot, the step must first unload that foot: with a slow step the ICP
    would run from the other foot farther than standing lets it (the default 0.05 + 0.2 s step reaches)."""
    feet, soles = _feet()
    capture = CaptureStep(CaptureStepConfig(swing_duration_s=0.4, transfer_duration_s=0.1), cmp_margin_m=0.01)
    icp = np.array([0.0, 0.125 + HALF_WIDTH_M + 0.01])
    assert capture.plan(icp, soles, feet, 0.0, OMEGA0) is None
    assert capture.declined == 1 and capture.steps_taken == 0
    fast = CaptureStep(CaptureStepConfig(), cmp_margin_m=0.01).plan(icp, soles, feet, 0.0, OMEGA0)
    assert fast is not None and fast.step.side == "l" and fast.step.position[1] > 0.4
    forward = capture.plan(np.array([HALF_LENGTH_M + 0.01, 0.0]), soles, feet, 0.0, OMEGA0)
    assert forward is not None and forward.step.position[0] > HALF_LENGTH_M


def test_the_knobs_time_the_next_capture_step_and_move_the_trigger():
    feet, soles = _feet()
    capture = CaptureStep(CaptureStepConfig(), cmp_margin_m=0.01)
    capture.set_knobs(CaptureStepKnobs(swing_duration_s=0.21, trigger_margin_m=0.5))
    icp = np.array([HALF_LENGTH_M + 0.05, 0.0])
    for k in range(50):  # 0.03 m past the shrunk polygon: 0.055 m predicted, below the 0.5 m margin
        assert not capture.fires(icp, soles, 0.004 * k, OMEGA0)
    decision = capture.plan(icp, soles, feet, 0.2, OMEGA0)
    assert decision.swing_duration_s == 0.21
    # the rule's prediction over the knob's timing, from the stance (right) sole's nearest corner, shrunk
    assert decision.step.side == "l"
    cmp = np.array([HALF_LENGTH_M - 0.01, -0.125 + HALF_WIDTH_M - 0.01])
    assert decision.predicted_touchdown_icp_xy == pytest.approx(
        cmp + math.exp(OMEGA0 * (0.21 + CaptureStepConfig().transfer_duration_s)) * (icp - cmp), abs=1e-12)


# ---- bad input ----------------------------------------------------------------------------------------------

@pytest.mark.parametrize("kwargs, message", [
    ({"trigger_margin_m": -0.01}, "trigger_margin_m must be >= 0"),
    ({"prediction_horizon_s": float("nan")}, "prediction_horizon_s must be finite"),
    ({"release_fraction": 1.5}, r"release_fraction must be in \[0, 1\]"),
    ({"swing_duration_s": 0.01}, r"swing_duration_s must be in \[0.05, 3.0\] s"),
    ({"transfer_duration_s": 5.0}, r"transfer_duration_s must be in"),
    ({"enabled": "yes"}, "enabled must be True or False"),
    ({"retarget_threshold_m": -1.0}, "retarget_threshold_m must be >= 0"),
])
def test_bad_config_values_are_clear_errors(kwargs, message):
    with pytest.raises(ValueError, match=message):
        CaptureStepConfig(**kwargs)


def test_bad_config_files_and_knobs_are_clear_errors():
    with pytest.raises(ConfigError, match=r"capture_step: CaptureStepConfig.swing_duration_s must be in"):
        ControllerConfig.from_dict({"capture_step": {"swing_duration_s": 0.0}})
    with pytest.raises(ConfigError, match=r"unknown config key capture_step\.margin"):
        ControllerConfig.from_dict({"capture_step": {"margin": 0.02}})
    with pytest.raises(ConfigError, match=r"capture_step\.enabled: expected true or false"):
        ControllerConfig.from_dict({"capture_step": {"enabled": 1}})
    assert ControllerConfig.from_dict(ControllerConfig().to_dict()).capture_step == CaptureStepConfig()
    with pytest.raises(ValueError, match="CaptureStepKnobs.swing_duration_s"):
        CaptureStepKnobs(swing_duration_s=-0.3, trigger_margin_m=0.02)
    with pytest.raises(ValueError, match="an action of -1 would give CaptureStepKnobs.swing_duration_s"):
        AtlasStandEnv(residual_scales={"capture_swing_fraction": 0.9})  # 0.2 s x 0.1 < 0.05 s
    with pytest.raises(ValueError, match="cannot be taken from"):
        reachable_step(Footstep("r", np.zeros(3), 0.0), "r", np.zeros(2))


# ---- physics --------------------------------------------------------------------------------------------

def _config(capture_step: bool) -> ControllerConfig:
    default = ControllerConfig()
    return replace(default, capture_step=replace(default.capture_step, enabled=capture_step))


@pytest.mark.slow
@pytest.mark.parametrize("force_n", [(1000.0, 0.0), (-900.0, 0.0)], ids=["forward", "backward"])
def test_a_push_the_ankles_cannot_hold_is_survived_with_a_capture_step(force_n):
    push = Push((*force_n, 0.0), 1.0, 0.1)
    without = run_standing(seconds=4.0, pushes=(push,), config=_config(False))
    with_step = run_standing(seconds=4.0, pushes=(push,), config=_config(True))
    assert without.fell and without.capture_steps == 0
    assert stands_still(with_step) and with_step.capture_steps >= 1  # not fallen, and not still falling


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1])
def test_no_capture_step_standing_10_s_with_the_default_effects(seed):
    robot, sim, controller = make_run("default", seed, None, None, ControllerConfig(), episode_length_s=10.0)
    offsets = []
    for _ in range(10_000):
        sim.step(controller.tick(sim.readings()).torque)
        if controller.qp_ticked:
            offsets.append(controller.capture_step.predicted_offset_m)
    assert controller.capture_step.steps_taken == 0 and controller.capture_step.declined == 0
    assert controller.diagnostics.capture_steps == 0 and not controller.walking.walking
    assert max(offsets) < 0.25 * CaptureStepConfig().trigger_margin_m  # far from firing, not just below


@pytest.mark.slow
@pytest.mark.parametrize("force_n", [900.0, -900.0], ids=["forward", "backward"])
def test_the_step_lands_where_the_capture_point_rule_says(robot, force_n):
    """The swing foot lands where the rule, given the ICP that actually came at touchdown, puts a step
    (the ICP over the new foot, within reach), and that true ICP is inside the new support polygon."""
    _, sim, controller = make_run("none", 0, None, robot, ControllerConfig(), episode_length_s=3.0)
    sim.pushes = [Push((force_n, 0.0, 0.0), 1.0, 0.1)]
    data = robot.model.createData()
    walking = controller.walking
    touchdown = swing_s = None
    for _ in range(3000):
        sim.step(controller.tick(sim.readings()).torque)
        if walking.swing is not None and swing_s is None:
            swing_s = walking.swing.planned_end_time - walking.state_start_time
        if controller.qp_ticked and walking.touchdowns and touchdown is None:
            truth = sim.truth()
            touchdown = (compute_terms(robot, data, truth.q, truth.v, CONTROLLED_FRAMES, POINT_FRAMES), truth,
                         walking.footprints[-1].side)
    assert controller.capture_step.steps_taken == 1 and not sim.has_fallen(sim.truth().com[2])
    assert swing_s == pytest.approx(controller.capture_step.decisions[0].swing_duration_s)  # its own timing
    terms, truth, side = touchdown
    feet = walking.feet_from_terms(terms)  # the true soles (the true state's kinematics)
    icp = truth.com[:2] + truth.com_velocity[:2] / controller.balance.omega0
    rule = reachable_step(feet["l" if side == "r" else "r"], side, icp, controller.config.capture_step.limits)
    assert np.linalg.norm(feet[side].position[:2] - rule.position[:2]) < 0.03
    assert np.sign(feet[side].position[0]) == np.sign(force_n)  # stepped along the push
    polygon = SupportPolygon.from_points(np.concatenate([terms.contact_points[s][:, :2] for s in ("l", "r")]))
    projected, outside = polygon.project(icp, 0.0)
    assert not outside, f"true ICP {icp} at touchdown is {np.linalg.norm(icp - projected):.3f} m outside"


@pytest.mark.slow
def test_the_stand_command_line_takes_the_capture_step_switch(tmp_path):
    out = tmp_path / "stand.json"
    args = ["stand", "--seconds", "3", "--quiet", "--push=1000,0,0.1", "--json", str(out)]
    assert main(args + ["--no-capture-step"]) == 1  # fell
    assert json.loads(out.read_text())["capture_steps"] == 0
    assert main(args) == 0  # the default: on
    assert json.loads(out.read_text())["capture_steps"] >= 1
