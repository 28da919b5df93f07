"""Headless rendering out of the box: MuJoCo reads ``MUJOCO_GL`` once, when it is imported."""

from __future__ import annotations

import os
import sys


def choose_headless_gl() -> str | None:
    """On Linux with no display and no ``MUJOCO_GL`` set, choose EGL (GPU or Mesa's software EGL), since
    MuJoCo's default (GLFW) needs a display. Returns the backend chosen, or None if nothing was changed
    (a display, ``MUJOCO_GL`` set by the user, another platform, or MuJoCo imported already)."""
    if (sys.platform.startswith("linux") and "MUJOCO_GL" not in os.environ and "mujoco" not in sys.modules
            and not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY")):
        os.environ["MUJOCO_GL"] = "egl"
        os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
        return "egl"
    return None
