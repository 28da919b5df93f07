"""Smoke test of PPO training and evaluation (real training runs are long: `atlas-env train`)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

pytest.importorskip("stable_baselines3")

from atlas_env.cli import main  # noqa: E402
from training.train import TrainConfig  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_train_save_load_and_evaluate(tmp_path):
    path = _tiny_config(tmp_path, total_timesteps=64)
    run = tmp_path / "run"
    assert main(["train", "--config", str(path), "--out", str(run), "--quiet"]) == 0
    assert (run / "model.zip").is_file() and (run / "vecnormalize.pkl").is_file()
    assert any((run / "checkpoints").iterdir())
    curve = json.loads((run / "training_curve.json").read_text())
    assert curve["rollout/ep_rew_mean"] and (run / "training_curve.png").is_file()
    out = tmp_path / "eval.json"
    assert main(["evaluate", "--policy", str(run), "--episodes", "1", "--episode-s", "0.4", "--quiet",
                 "--json", str(out)]) == 0
    summary = json.loads(out.read_text())
    assert set(summary) == {"baseline", "policy"}
    assert summary["policy"]["episodes"] == 1


def test_missing_policy_and_bad_config_give_clear_errors(tmp_path, capsys):
    assert main(["evaluate", "--policy", str(tmp_path / "nope"), "--episodes", "1", "--quiet"]) == 2
    assert "no policy" in capsys.readouterr().err
    with pytest.raises(FileNotFoundError):
        TrainConfig.load(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\nseed: 0\n")
    with pytest.raises(ValueError, match="lacks"):
        TrainConfig.load(bad)


def _tiny_config(tmp_path, total_timesteps: int = 32):
    """The real config, shrunk: one env, 0.4 s episodes, 32-step rollouts."""
    config = yaml.safe_load((ROOT / "training" / "configs" / "ppo_residual.yaml").read_text())
    config.update(total_timesteps=total_timesteps, n_envs=1, checkpoint_every_steps=32)
    config["env"]["episode_s"] = 0.4
    config["ppo"].update(n_steps=32, batch_size=32, n_epochs=1)
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(config))
    return path


@pytest.mark.slow
def test_resume_continues_the_step_count_and_the_curve(tmp_path):
    from stable_baselines3 import PPO

    config = _tiny_config(tmp_path)
    first, second, third = tmp_path / "first", tmp_path / "second", tmp_path / "third"
    assert main(["train", "--config", str(config), "--out", str(first), "--quiet"]) == 0
    assert main(["train", "--config", str(config), "--out", str(second), "--resume", str(first), "--quiet"]) == 0
    assert PPO.load(first / "model.zip").num_timesteps == 32
    assert PPO.load(second / "model.zip").num_timesteps == 64
    steps = [s for s, _ in json.loads((second / "training_curve.json").read_text())["rollout/ep_rew_mean"]]
    assert steps == [32, 64]  # the first run's point, then the resumed one
    checkpoint = next((second / "checkpoints").glob("model_*_steps.zip"))
    assert main(["train", "--config", str(config), "--out", str(third), "--resume", str(checkpoint), "--quiet"]) == 0
    assert PPO.load(third / "model.zip").num_timesteps > 64
    # A checkpoint is evaluated with its own observation statistics, not raw observations.
    from training.evaluate import ResidualPolicy

    assert ResidualPolicy(checkpoint).obs_rms is not None


def test_a_resumed_curve_is_cut_at_the_models_step():
    from training.train import curve_up_to

    curve = {"rollout/ep_rew_mean": [[10, 1.0], [20, 2.0], [30, 3.0]], "rollout/ep_len_mean": [[10, 5.0], [30, 6.0]]}
    assert curve_up_to(curve, 20) == {"rollout/ep_rew_mean": [[10, 1.0], [20, 2.0]], "rollout/ep_len_mean": [[10, 5.0]]}
    assert curve_up_to(None, 20) is None


def test_resume_from_nothing_is_a_clear_error(tmp_path, capsys):
    assert main(["train", "--config", str(_tiny_config(tmp_path)), "--resume", str(tmp_path / "nope"), "--quiet"]) == 2
    assert "no policy" in capsys.readouterr().err
