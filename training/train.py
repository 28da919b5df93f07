"""Train the residual policy with Stable-Baselines3 PPO from a YAML configuration.

Saves, in the output folder (default ``runs/<name>``): ``model.zip`` (SB3), ``vecnormalize.pkl`` (the
observation statistics, if normalized), ``config.yaml`` (what was run), ``checkpoints/`` every
``checkpoint_every_steps``, ``training_curve.json`` and ``.png`` (mean episode return and length against
steps, rewritten at every checkpoint), and TensorBoard logs in ``tb/``. ``resume`` continues a run or a
published policy (its ``model.zip`` and ``vecnormalize.pkl``, and its curve if it has one). Copy a
finished run into ``policies/`` with its evaluation to publish it.
"""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass
from pathlib import Path

import yaml
from stable_baselines3.common.callbacks import BaseCallback  # training needs the 'train' extra

from .evaluate import DEFAULT_ENV_ID, policy_files

CURVE_KEYS = ("rollout/ep_rew_mean", "rollout/ep_len_mean")

REQUIRED_KEYS = {"name", "seed", "total_timesteps", "n_envs", "env", "ppo"}


@dataclass(frozen=True)
class TrainConfig:
    name: str
    seed: int
    total_timesteps: int
    n_envs: int
    env: dict
    ppo: dict
    checkpoint_every_steps: int = 20000
    normalize_observations: bool = True
    evaluation: dict | None = None
    env_id: str = DEFAULT_ENV_ID

    @staticmethod
    def load(path: str | Path) -> "TrainConfig":
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"training config {str(path)!r} does not exist")
        data = yaml.safe_load(path.read_text()) or {}
        missing = REQUIRED_KEYS - set(data)
        if missing:
            raise ValueError(f"training config {path.name} lacks {sorted(missing)}")
        unknown = set(data) - set(TrainConfig.__dataclass_fields__)
        if unknown:
            raise ValueError(f"training config {path.name} has unknown keys {sorted(unknown)}")
        config = TrainConfig(**data)
        if config.total_timesteps < 1 or config.n_envs < 1:
            raise ValueError("total_timesteps and n_envs must be >= 1")
        return config


def make_vec_env(config: TrainConfig, seed: int):
    import gymnasium as gym
    from stable_baselines3.common.env_util import make_vec_env as sb3_make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    import atlas_env  # noqa: F401  (registers the env)

    vec_cls = SubprocVecEnv if config.n_envs > 1 else DummyVecEnv
    return sb3_make_vec_env(lambda: gym.make(config.env_id, **config.env), n_envs=config.n_envs, seed=seed,
                            vec_env_cls=vec_cls)


def train(config_path: str | Path, out_dir: str | Path | None = None, total_timesteps: int | None = None,
          progress: bool = True, resume: str | Path | None = None) -> Path:
    """Train (or, with ``resume``, continue training for ``total_timesteps`` more steps) and save the run."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback
    from stable_baselines3.common.vec_env import VecNormalize

    config = TrainConfig.load(config_path)
    start = _resume_files(resume) if resume is not None else None
    out = Path(out_dir or Path("runs") / config.name)
    out.mkdir(parents=True, exist_ok=True)
    if Path(config_path).resolve() != (out / "config.yaml").resolve():
        shutil.copy(config_path, out / "config.yaml")
    env = make_vec_env(config, config.seed)
    if start is not None and start["vecnormalize"] is not None:
        env = VecNormalize.load(str(start["vecnormalize"]), env)
        env.training = True
    elif config.normalize_observations:
        env = VecNormalize(env, norm_obs=True, norm_reward=False)
    if start is not None:
        model = PPO.load(start["model"], env=env, device="cpu", tensorboard_log=str(out / "tb"))
    else:
        model = PPO("MlpPolicy", env, seed=config.seed, verbose=0, tensorboard_log=str(out / "tb"), **config.ppo)
    # A published policy may be a checkpoint of a run that went on: its curve is cut at the model's step.
    curve = TrainingCurve(out, curve_up_to(start["curve"], model.num_timesteps) if start is not None else None)
    checkpoints = CheckpointCallback(save_freq=max(config.checkpoint_every_steps // config.n_envs, 1),
                                     save_path=str(out / "checkpoints"), name_prefix="model",
                                     save_vecnormalize=isinstance(env, VecNormalize))
    steps = total_timesteps or config.total_timesteps
    model.learn(total_timesteps=steps, callback=CallbackList([checkpoints, curve]), progress_bar=progress,
                reset_num_timesteps=start is None)
    model.save(out / "model.zip")
    if isinstance(env, VecNormalize):
        env.save(str(out / "vecnormalize.pkl"))
    curve.save()
    env.close()
    return out


def _resume_files(resume: str | Path) -> dict:
    """The model, observation statistics and curve to continue from (see :func:`policy_files`); a
    checkpoint's curve is its run's."""
    model, stats = policy_files(resume)
    run = model.parent if model.name == "model.zip" else model.parent.parent  # <run>/checkpoints/<zip>
    curve_file = run / "training_curve.json"
    curve = json.loads(curve_file.read_text()) if curve_file.is_file() else None
    return {"model": model, "vecnormalize": stats, "curve": curve}


def curve_up_to(curve: dict | None, step: int) -> dict | None:
    """The points of a training curve at or before ``step``."""
    if curve is None:
        return None
    return {k: [p for p in curve.get(k, []) if p[0] <= step] for k in CURVE_KEYS}


class TrainingCurve(BaseCallback):
    """Mean episode return and length over SB3's last 100 episodes after each rollout, written to the run
    folder as training_curve.json and .png (rewritten after every rollout, so a stopped run keeps its curve)."""

    def __init__(self, out: Path, history: dict | None = None):
        super().__init__()
        self.out = out
        self.curve = {k: list((history or {}).get(k, [])) for k in CURVE_KEYS}

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        episodes = self.model.ep_info_buffer
        if not episodes:
            return
        step = int(self.num_timesteps)
        self.curve["rollout/ep_rew_mean"].append([step, float(sum(e["r"] for e in episodes) / len(episodes))])
        self.curve["rollout/ep_len_mean"].append([step, float(sum(e["l"] for e in episodes) / len(episodes))])
        self.save()

    def save(self) -> None:
        from atlas_env.plotting import plot_training_curve

        (self.out / "training_curve.json").write_text(json.dumps(self.curve))
        plot_training_curve(self.curve, self.out / "training_curve.png")
