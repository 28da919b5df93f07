"""Evaluate a residual policy against the controller-only baseline on the same seeded episodes."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class EpisodeResult:
    seed: int
    episode_return: float
    fell: bool
    steps_taken: int
    icp_error_mean_m: float
    seconds: float


def policy_files(path: str | Path) -> tuple[Path, Path | None]:
    """The model and its observation statistics (None if it has none) of a run or policies/ folder
    (model.zip, vecnormalize.pkl) or of a checkpoint (model_<n>_steps.zip beside
    model_vecnormalize_<n>_steps.pkl, as SB3's CheckpointCallback names them)."""
    path = Path(path)
    model = path / "model.zip" if path.is_dir() else path
    if not model.is_file():
        raise FileNotFoundError(f"no policy at {str(model)!r} (expected a model.zip or a checkpoint zip from training)")
    if model.name == "model.zip":
        stats = model.parent / "vecnormalize.pkl"
    else:
        stats = model.parent / model.name.replace("model_", "model_vecnormalize_", 1).replace(".zip", ".pkl")
    return model, stats if stats.is_file() else None


class ResidualPolicy:
    """A trained PPO policy with its observation normalization, from a run or policies/ folder or a checkpoint."""

    def __init__(self, folder: str | Path):
        from stable_baselines3 import PPO

        model_path, stats = policy_files(folder)
        self.model = PPO.load(model_path, device="cpu")
        self.obs_rms = None
        if stats is not None:
            import pickle

            with open(stats, "rb") as f:
                self.obs_rms = pickle.load(f).obs_rms
                self._clip = 10.0

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        if self.obs_rms is not None:
            obs = np.clip((obs - self.obs_rms.mean) / np.sqrt(self.obs_rms.var + 1e-8), -self._clip, self._clip)
        action, _ = self.model.predict(obs, deterministic=True)
        return action


def run_episode(env_kwargs: dict, seed: int, policy=None) -> EpisodeResult:
    """One episode; ``policy=None`` is the controller-only baseline (residual off)."""
    from atlas_env.envs.atlas_walk import ACTION_SIZE, AtlasWalkEnv

    env = AtlasWalkEnv(**{**env_kwargs, "residual": policy is not None})
    obs, _ = env.reset(seed=seed)
    total, icp, done, info = 0.0, [], False, {}
    while not done:
        action = policy(obs) if policy is not None else np.zeros(ACTION_SIZE)
        obs, reward, terminated, truncated, info = env.step(action)
        total += reward
        icp.append(info["reward_terms"]["icp_error"] / env.reward_scales.icp_error)
        done = terminated or truncated
    return EpisodeResult(seed, total, bool(info["fell"]), int(info["steps_taken"]), float(np.mean(icp)),
                         env.sim.time)


def evaluate(policy_folder: str | Path | None, env_kwargs: dict, episodes: int, seed: int,
             progress=None) -> dict:
    policy = ResidualPolicy(policy_folder) if policy_folder is not None else None
    results = {"baseline": [], "policy": []}
    for k in range(episodes):
        results["baseline"].append(run_episode(env_kwargs, seed + k))
        if policy is not None:
            results["policy"].append(run_episode(env_kwargs, seed + k, policy))
        if progress is not None:
            progress(k + 1, episodes)
    summary = {}
    for name, rows in results.items():
        if rows:
            summary[name] = {"episodes": len(rows), "mean_return": float(np.mean([r.episode_return for r in rows])),
                             "falls": int(sum(r.fell for r in rows)),
                             "mean_steps": float(np.mean([r.steps_taken for r in rows])),
                             "mean_icp_error_m": float(np.mean([r.icp_error_mean_m for r in rows])),
                             "episodes_detail": [vars(r) for r in rows]}
    return summary


def write_summary(summary: dict, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(summary, indent=2) + "\n")
    return path
