"""Gymnasium registration of the Atlas envs. No ``max_episode_steps``: each env truncates itself at its
``episode_s`` (so ``episode_s`` and ``policy_rate_hz`` given to ``gym.make`` are what the user gets)."""

from __future__ import annotations

ENV_IDS = ("AtlasWalk-v1", "AtlasStand-v0", "AtlasWalk-v0")


def register_envs() -> None:
    """Register every Atlas env id (idempotent)."""
    from gymnasium.envs.registration import register, registry

    entry_points = {"AtlasWalk-v1": "atlas_env.envs.atlas_walk:AtlasWalkEnv",
                    "AtlasStand-v0": "atlas_env.envs.atlas_stand:AtlasStandEnv",
                    "AtlasWalk-v0": "atlas_env.envs.atlas_walk:AtlasWalkV0Env"}  # legacy: v0 policies' spaces
    for env_id in ENV_IDS:
        if env_id not in registry:
            register(id=env_id, entry_point=entry_points[env_id])
