"""Offscreen video of a run. Without a screen set ``MUJOCO_GL=egl`` (Mesa's software EGL works)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..constants import PELVIS_FRAME


def tracking_camera(model):
    """A camera that follows the pelvis from behind and to the side."""
    import mujoco

    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_TRACKING
    camera.trackbodyid = model.body(PELVIS_FRAME).id
    camera.distance, camera.azimuth, camera.elevation = 3.5, 150.0, -15.0
    return camera


class VideoRecorder:
    """Collects frames from a tracking camera and writes an MP4 (H.264 through imageio-ffmpeg)."""

    def __init__(self, path: Path | str, width: int = 640, height: int = 480, fps: int = 30):
        os.environ.setdefault("MUJOCO_GL", "egl")
        self.path, self.width, self.height, self.fps = Path(path), width, height, fps
        self.frames: list[np.ndarray] = []
        self._renderer = None

    def __call__(self, sim) -> None:
        import mujoco

        if self._renderer is None:
            self._renderer = mujoco.Renderer(sim.model, height=self.height, width=self.width)
            self._camera = tracking_camera(sim.model)
        self._renderer.update_scene(sim.data, camera=self._camera)
        self.frames.append(self._renderer.render().copy())

    def close(self) -> Path:
        import imageio.v2 as imageio

        if self._renderer is not None:
            self._renderer.close()
        if not self.frames:
            raise RuntimeError("no frames were recorded")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        imageio.mimwrite(self.path, self.frames, fps=self.fps, macro_block_size=1)
        return self.path
