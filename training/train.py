"""Train the residual policy with Stable-Baselines3 PPO from a YAML configuration.

Saves, in the output folder (default ``runs/<name>``): ``model.zip`` (SB3), ``vecnormalize.pkl`` (the
observation statistics, if normalized), ``config.yaml`` (what was run), ``checkpoints/`` every
``checkpoint_every_steps``, and TensorBoard logs in ``tb/``. Copy a finished run into ``policies/`` with
its evaluation to publish it.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path

import yaml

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
    return sb3_make_vec_env(lambda: gym.make("AtlasWalk-v0", **config.env), n_envs=config.n_envs, seed=seed,
                            vec_env_cls=vec_cls)


def train(config_path: str | Path, out_dir: str | Path | None = None, total_timesteps: int | None = None,
          progress: bool = True) -> Path:
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import CheckpointCallback
    from stable_baselines3.common.vec_env import VecNormalize

    config = TrainConfig.load(config_path)
    out = Path(out_dir or Path("runs") / config.name)
    out.mkdir(parents=True, exist_ok=True)
    shutil.copy(config_path, out / "config.yaml")
    env = make_vec_env(config, config.seed)
    if config.normalize_observations:
        env = VecNormalize(env, norm_obs=True, norm_reward=False)
    model = PPO("MlpPolicy", env, seed=config.seed, verbose=0, tensorboard_log=str(out / "tb"), **config.ppo)
    checkpoints = CheckpointCallback(save_freq=max(config.checkpoint_every_steps // config.n_envs, 1),
                                     save_path=str(out / "checkpoints"), name_prefix="model",
                                     save_vecnormalize=config.normalize_observations)
    steps = total_timesteps or config.total_timesteps
    model.learn(total_timesteps=steps, callback=checkpoints, progress_bar=progress)
    model.save(out / "model.zip")
    if config.normalize_observations:
        env.save(str(out / "vecnormalize.pkl"))
    env.close()
    return out
