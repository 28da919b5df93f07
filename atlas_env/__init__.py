"""atlas_env: Atlas in MuJoCo under a momentum-based whole-body QP and capture-point walking controller."""

from .envs.registration import register_envs

__version__ = "0.1.0"

register_envs()
