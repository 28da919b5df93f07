"""Evaluate a residual policy against the controller-only baseline on the same seeded episodes."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

DEFAULT_ENV_ID = "AtlasWalk-v0"  # what training and evaluation run unless a config or --env names another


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


@dataclass(frozen=True)
class EpisodeJob:
    """One evaluation episode, everything it depends on: it is a pure function of these, so that any worker
    (a local process, a Ray task on another node) gives the same result and a lost one can be re-run."""

    env_id: str
    env_kwargs: dict
    seed: int
    policy: str | None = None  # a policy folder or checkpoint; None: the controller-only baseline


def run_episode(job: EpisodeJob) -> EpisodeResult:
    """One episode, with the env (and the policy) built here, in the worker that runs it."""
    import gymnasium as gym

    import atlas_env  # noqa: F401  (registers the envs; a fresh worker process has not imported it)

    policy = ResidualPolicy(job.policy) if job.policy is not None else None
    # Unwrapped: the env truncates itself at its episode_s; the registered step limit is for the defaults.
    env = gym.make(job.env_id, **{**job.env_kwargs, "residual": policy is not None}).unwrapped
    try:
        obs, _ = env.reset(seed=job.seed)
        zero = np.zeros(env.action_space.shape)
        total, icp, done, info = 0.0, [], False, {}
        while not done:
            action = policy(obs) if policy is not None else zero
            obs, reward, terminated, truncated, info = env.step(action)
            total += reward
            icp.append(info["reward_terms"]["icp_error"] / env.reward_scales.icp_error)
            done = terminated or truncated
        return EpisodeResult(job.seed, total, bool(info["fell"]), int(info["steps_taken"]), float(np.mean(icp)),
                             env.sim.time)
    finally:
        env.close()


def evaluate(policy_folder: str | Path | None, env_kwargs: dict, episodes: int, seed: int,
             progress=None, env_id: str = DEFAULT_ENV_ID, backend=None, baseline: bool = True) -> dict:
    """The baseline (unless ``baseline=False``) and the policy, if given, on the seeds ``seed ... seed +
    episodes - 1``, run on ``backend`` (default: a local process pool over the machine's cores);
    ``progress(done)`` after each episode. Results do not depend on the backend."""
    from .backends import LocalBackend, machine_cores

    if not (isinstance(episodes, int) and episodes >= 1):
        raise ValueError(f"episodes must be an integer >= 1, got {episodes!r}")
    policy = None
    if policy_folder is not None:
        policy_files(policy_folder)  # a missing policy is an error here, not in every worker
        policy = str(Path(policy_folder).resolve())
    if not baseline and policy is None:
        raise ValueError("nothing to evaluate: no policy and baseline=False")
    jobs = {"baseline": [EpisodeJob(env_id, dict(env_kwargs), seed + k) for k in range(episodes)]} if baseline else {}
    if policy is not None:
        jobs["policy"] = [EpisodeJob(env_id, dict(env_kwargs), seed + k, policy) for k in range(episodes)]
    flat = [job for rows in jobs.values() for job in rows]
    backend = backend if backend is not None else LocalBackend(machine_cores())
    results = iter(backend.map(run_episode, flat, progress))
    return {name: summarize([next(results) for _ in rows], env_id, env_kwargs) for name, rows in jobs.items()}


def summarize(rows: list[EpisodeResult], env_id: str, env_kwargs: dict) -> dict:
    """Success (an episode without a fall) with its Wilson 95 % interval, the return with its t interval,
    and every episode."""
    from .statistics import mean_interval, wilson_interval

    successes = sum(not r.fell for r in rows)
    returns = [r.episode_return for r in rows]
    return {"env_id": env_id, "env_kwargs": env_kwargs, "episodes": len(rows),
            "success_rate": successes / len(rows), "success_ci95": list(wilson_interval(successes, len(rows))),
            "falls": len(rows) - successes,
            "mean_return": float(np.mean(returns)), "mean_return_ci95": _listed(mean_interval(returns)),
            "mean_steps": float(np.mean([r.steps_taken for r in rows])),
            "mean_icp_error_m": float(np.mean([r.icp_error_mean_m for r in rows])),
            "episodes_detail": [vars(r) for r in rows]}


def _listed(interval: tuple[float, float] | None) -> list[float] | None:
    return None if interval is None else list(interval)


def evaluation_env(config: str | Path | None = None, env_id: str | None = None, env_kwargs_json: str | None = None,
                   episode_s: float | None = None, nominal: bool = False) -> tuple[str, dict]:
    """The env id and kwargs a command line asks for: a training config's ``env_id`` and ``env``, then an
    explicit id, a JSON object of kwargs, ``episode_s`` and ``nominal`` (no randomized effects) over them."""
    kwargs: dict = {}
    if config is not None:
        from .train import TrainConfig

        loaded = TrainConfig.load(config)
        kwargs, env_id = dict(loaded.env), env_id or loaded.env_id
    if env_kwargs_json is not None:
        try:
            extra = json.loads(env_kwargs_json)
        except json.JSONDecodeError as err:
            raise ValueError(f"--env-kwargs is not JSON ({err}): {env_kwargs_json!r}") from None
        if not isinstance(extra, dict):
            raise ValueError(f"--env-kwargs must be a JSON object, got {env_kwargs_json!r}")
        kwargs.update(extra)
    if episode_s is not None:
        kwargs["episode_s"] = episode_s
    if nominal:
        kwargs["randomize"] = False
    return env_id or DEFAULT_ENV_ID, kwargs


def write_summary(summary: dict, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(summary, indent=2, default=str) + "\n")
    return path
