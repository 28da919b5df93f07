"""The vectorized training and evaluation envs, built from the config's env id and kwargs."""

from __future__ import annotations

import signal
from typing import Callable

import gymnasium as gym
import numpy as np
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv, VecEnvWrapper


class SuccessFromFall(gym.Wrapper):
    """Adds ``info["is_success"]`` at an episode's end when the env does not report one but reports
    ``info["fell"]``: an episode that ends without a fall (at its time limit) is a success."""

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        if (terminated or truncated) and "is_success" not in info and "fell" in info:
            info = {**info, "is_success": not bool(info["fell"])}
        return obs, reward, terminated, truncated, info


class SwappableVecEnv(VecEnvWrapper):
    """The training envs behind one fixed wrapper, so a curriculum can replace them under VecNormalize
    (whose statistics stay) and under the model and callbacks that hold the outer env."""

    def reset(self):
        return self.venv.reset()

    def step_wait(self):
        return self.venv.step_wait()

    def swap(self, venv: VecEnv) -> None:
        if venv.num_envs != self.num_envs or venv.observation_space.shape != self.observation_space.shape \
                or venv.action_space.shape != self.action_space.shape:
            raise ValueError(f"the new envs ({venv.num_envs} x obs {venv.observation_space.shape}, action "
                             f"{venv.action_space.shape}) do not match the old ones ({self.num_envs} x obs "
                             f"{self.observation_space.shape}, action {self.action_space.shape})")
        old, self.venv = self.venv, venv
        old.close()


def make_env(env_id: str, env_kwargs: dict, in_subprocess: bool = False) -> gym.Env:
    import atlas_env.envs  # noqa: F401  (registers the envs, also in a fresh subprocess)

    if in_subprocess:
        # A terminal's Ctrl-C reaches the whole process group, a scheduler's SIGTERM may too: the main
        # process alone stops training, saves, and then closes the workers.
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
    return Monitor(SuccessFromFall(gym.make(env_id, **env_kwargs)))


def probe_spaces(env_id: str, env_kwargs: dict) -> tuple[gym.Space, gym.Space]:
    """The observation and action spaces of ``env_id`` with these kwargs, built here so that a wrong kwarg
    is a clear error before any worker starts."""
    import atlas_env.envs  # noqa: F401  (registers the envs)

    try:
        env = gym.make(env_id, **env_kwargs)
    except gym.error.Error as err:
        raise ValueError(f"env_id {env_id!r}: {err}") from err
    except TypeError as err:
        raise ValueError(f"env {env_id!r} rejects the env kwargs {sorted(env_kwargs)}: {err}") from err
    try:
        return env.observation_space, env.action_space
    finally:
        env.close()


def make_vec(env_id: str, env_kwargs: dict, n_envs: int, seed: int) -> VecEnv:
    """``n_envs`` envs (in subprocesses if more than one), env ``k`` first reset with ``seed + k``."""
    if n_envs > 1:
        fns: list[Callable[[], gym.Env]] = [_factory(env_id, env_kwargs, True) for _ in range(n_envs)]
        venv: VecEnv = SubprocVecEnv(fns)
    else:
        venv = DummyVecEnv([_factory(env_id, env_kwargs, False)])
    venv.seed(seed)
    return SwappableVecEnv(venv)


def _factory(env_id: str, env_kwargs: dict, in_subprocess: bool) -> Callable[[], gym.Env]:
    return lambda: make_env(env_id, env_kwargs, in_subprocess)


def live_env_kwargs(venv: VecEnv) -> dict:
    """The kwargs the first of these envs was made with (as ``gym.make`` recorded them in its spec)."""
    spec = venv.get_attr("spec", indices=[0])[0]
    return dict(spec.kwargs) if spec is not None else {}


def reset_rollout(model) -> None:
    """Start the model's next rollout from fresh episodes of its (new) envs."""
    model._last_obs = model.env.reset()
    model._last_episode_starts = np.ones((model.env.num_envs,), dtype=bool)
