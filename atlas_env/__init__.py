"""atlas_env: Atlas in MuJoCo under a momentum-based whole-body QP and capture-point walking controller."""

from gymnasium.envs.registration import register

__version__ = "0.1.0"

register(
    id="AtlasWalk-v0",
    entry_point="atlas_env.envs.atlas_walk:AtlasWalkEnv",
    max_episode_steps=250,  # 10 s at 25 Hz, the defaults
)
