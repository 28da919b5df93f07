"""atlas_env: Atlas in MuJoCo under a momentum-based whole-body QP and capture-point walking controller."""

import sys

__version__ = "0.1.0"

# With Gymnasium imported (``import gymnasium as gym; import atlas_env``), register the Atlas envs. Without
# it, nothing: ``import atlas_env.controller`` must not pull in Gymnasium or MuJoCo. ``import atlas_env.envs``
# (or an id such as "atlas_env.envs:AtlasWalk-v1") registers in any order.
if "gymnasium" in sys.modules:
    from . import envs as _envs  # noqa: F401  (registers on import)
