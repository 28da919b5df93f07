"""The simulated Atlas: MuJoCo simulation, real-robot effects, runs and the Gymnasium env.

Importing this package registers ``AtlasWalk-v0`` with Gymnasium (the registration belongs with the env,
so that the controller, which needs neither, never imports Gymnasium). ``gym.make("atlas_env.envs:AtlasWalk-v0")``
imports it on demand; ``import atlas_env`` after ``import gymnasium`` does too.
"""

from gymnasium.envs.registration import register, registry

ENV_ID = "AtlasWalk-v0"


def register_envs() -> None:
    """Register ``AtlasWalk-v0`` (once: a second call leaves the first registration alone)."""
    if ENV_ID not in registry:
        register(
            id=ENV_ID,
            entry_point="atlas_env.envs.atlas_walk:AtlasWalkEnv",
            max_episode_steps=250,  # 10 s at 25 Hz, the defaults
        )


register_envs()
