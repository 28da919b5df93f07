"""Headless rendering out of the box: MuJoCo reads ``MUJOCO_GL`` once, when it is imported."""

from __future__ import annotations

import os
import sys
from collections.abc import Container, MutableMapping


def choose_headless_gl(environ: MutableMapping[str, str] = os.environ, platform: str = sys.platform,
                       imported: Container[str] = sys.modules) -> str | None:
    """On Linux with no display and no ``MUJOCO_GL`` set, choose EGL (GPU or Mesa's software EGL), since
    MuJoCo's default (GLFW) needs a display. Returns the backend chosen, or None if nothing was changed
    (a display, ``MUJOCO_GL`` set by the user, another platform, or MuJoCo imported already)."""
    if (platform.startswith("linux") and "MUJOCO_GL" not in environ and "mujoco" not in imported
            and not environ.get("DISPLAY") and not environ.get("WAYLAND_DISPLAY")):
        environ["MUJOCO_GL"] = "egl"
        environ.setdefault("PYOPENGL_PLATFORM", "egl")
        return "egl"
    return None
