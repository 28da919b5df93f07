"""Standing acceptance on the simulated Atlas: balance, pushes, whole-body tasks, per-tick invariants."""

from __future__ import annotations

import json

import numpy as np
import pytest

from atlas_env.cli import main
from atlas_env.controller.balance import HandGoal
from atlas_env.controller.controller import AtlasController
from atlas_env.envs.simulation import AtlasSimulation, Push
from atlas_env.envs.standing import WHOLE_BODY_TASKS, parse_push, run_standing


@pytest.mark.slow
@pytest.mark.parametrize("qp_rate_hz", [250.0, 1000.0])
def test_stands_30_seconds(qp_rate_hz):
    result = run_standing(seconds=30.0, qp_rate_hz=qp_rate_hz)
    assert not result.fell
    assert result.seconds > 29.9
    assert result.com_xy_max_dev_m < 0.01


@pytest.mark.parametrize("force", [(150, 0), (-150, 0), (0, 150), (0, -150)], ids=["fwd", "back", "left", "right"])
def test_push_recovery_without_stepping(force):
    push = Push(force_n=(force[0], force[1], 0.0), start_s=1.0, duration_s=0.1)
    result = run_standing(seconds=4.1, pushes=(push,))
    assert not result.fell
    log = result.log
    # The push moved the CoM measurably, and 3 s after it ended the CoM is back within 1 cm.
    dev = np.linalg.norm(log.com[:, :2] - log.com[0, :2], axis=1)
    assert dev.max() > 0.003
    assert result.com_xy_final_dev_m < 0.01


@pytest.mark.parametrize("task", WHOLE_BODY_TASKS)
def test_whole_body_task_converges_while_balancing(task):
    result = run_standing(seconds=3.6, task=task)  # the task starts at 0.5 s
    assert not result.fell
    assert result.task_converged_s is not None and result.task_converged_s <= 3.0
    assert result.task_error_m <= 0.02 and result.task_error_rad <= 0.05
    assert result.com_xy_max_dev_m < 0.01


def test_invariants_on_every_qp_tick():
    push = Push(force_n=(0.0, 150.0, 0.0), start_s=0.8, duration_s=0.1)
    result = run_standing(seconds=2.5, task="reach-torus", pushes=(push,))
    log = result.log
    assert not result.fell
    assert log.qp_solved.all()
    assert (log.rho_min >= 0.0).all()
    assert log.newton_euler_residual.max() < 1e-3  # N, of a ~1700 N weight
    assert log.base_residual.max() < 1e-2
    assert log.torque_ratio_max.max() <= 1.0


def test_standing_is_deterministic():
    """Same inputs, same run. Not bit for bit: the solvers' SIMD paths depend on array alignment and
    differ in the last bit (seen: 4e-16) from one run to the next in one process."""
    a = run_standing(seconds=0.6, task="chest")
    b = run_standing(seconds=0.6, task="chest")
    assert np.allclose(a.log.com, b.log.com, rtol=0, atol=1e-9)


def test_goal_out_of_reach_is_refused(robot):
    sim = AtlasSimulation()
    sim.reset(robot.q_nominal)
    ctrl = AtlasController(robot)
    ctrl.reset(sim.readings())
    with pytest.raises(ValueError, match="out of reach"):
        ctrl.set_goal(HandGoal(side="l", position=(1.5, 0.3, 1.2)))
    with pytest.raises(ValueError, match="side"):
        ctrl.set_goal(HandGoal(side="x", position=(0.4, 0.3, 1.2)))
    with pytest.raises(ValueError, match="frame"):
        ctrl.set_goal(HandGoal(side="l", position=(0.4, 0.3, 1.2), frame="nope"))


def test_bad_cli_input_gives_clear_errors(capsys):
    with pytest.raises(SystemExit):
        main(["stand", "--task", "dance"])
    assert main(["stand", "--seconds", "0.1", "--push", "1,2", "--quiet"]) == 2
    assert "FX,FY,DURATION_S" in capsys.readouterr().err
    assert main(["stand", "--seconds", "-1", "--quiet"]) == 2
    with pytest.raises(ValueError):
        parse_push("1,2,-0.1", 0.0)


@pytest.mark.slow
def test_cli_stand_json_plot_and_video(tmp_path):
    out = tmp_path / "stand.json"
    code = main(["stand", "--seconds", "0.4", "--quiet", "--json", str(out), "--plot", str(tmp_path / "s.png"),
                 "--video", str(tmp_path / "s.mp4"), "--push=0,-100,0.05", "--push-at", "0.1"])
    assert code == 0
    metrics = json.loads(out.read_text())
    assert metrics["fell"] is False
    assert isinstance(metrics["com_xy_max_dev_m"], float)
    assert (tmp_path / "s.png").stat().st_size > 10_000
    assert (tmp_path / "s.mp4").stat().st_size > 1_000


def test_the_fall_rule(robot):
    """Fallen: the true CoM below the fall height, or a body other than the feet on the floor."""
    from atlas_env.constants import FALL_COM_HEIGHT_M
    from atlas_env.envs.simulation import AtlasSimulation

    sim = AtlasSimulation()
    sim.reset(robot.q_nominal)
    sim.step(np.zeros(30))
    assert not sim.has_fallen(sim.truth().com[2])
    assert sim.has_fallen(FALL_COM_HEIGHT_M - 1e-3) and not sim.has_fallen(FALL_COM_HEIGHT_M + 1e-3)
    lying = robot.q_nominal.copy()
    lying[2] = 0.1  # the pelvis at 10 cm: the body is on the floor
    sim.reset(lying)
    sim.step(np.zeros(30))
    assert sim.has_fallen(FALL_COM_HEIGHT_M + 1.0)
