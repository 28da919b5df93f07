"""Unperceived terrain: square tiles of ground raised by a few centimetres, added to the MuJoCo scene.

The footstep planner and the controller know nothing of it (every footstep is planned at z = 0), so a
swing foot lands early on a raised tile and late when stepping down from one, which is what a learned
step-timing residual can answer. The tiles are static boxes of the world body (box-box and box-plane
contacts are MuJoCo's cheap analytic ones); a square around the start is kept flat so that every
episode starts on level ground.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..robot import JOINT_NAMES, SCENE_MJCF

TILE_PREFIX = "terrain_tile_"
_TILE_HALF_THICKNESS_M = 0.05  # boxes reach below the floor plane, so no gap opens under a tile's edge


@dataclass(frozen=True)
class Terrain:
    """Tile heights on a square grid centred on the start: ``heights_m[i, j]`` is the top of the tile whose
    centre is at ``(x, y) = ((i + 0.5) * tile_m - half_extent_m, (j + 0.5) * tile_m - half_extent_m)``.
    A height of 0 is the floor itself (no tile)."""

    tile_m: float
    heights_m: np.ndarray

    def __post_init__(self) -> None:
        h = np.array(self.heights_m, dtype=float)
        if h.ndim != 2 or h.shape[0] != h.shape[1] or not np.isfinite(h).all() or (h < 0).any():
            raise ValueError("terrain heights_m must be a square grid of finite heights >= 0")
        if not (math.isfinite(self.tile_m) and self.tile_m > 0):
            raise ValueError(f"terrain tile_m must be > 0, got {self.tile_m}")
        h.setflags(write=False)
        object.__setattr__(self, "heights_m", h)

    @property
    def half_extent_m(self) -> float:
        return 0.5 * self.tile_m * self.heights_m.shape[0]

    def height_at(self, x: float, y: float) -> float:
        """Ground height (m) at a horizontal position (0 off the grid)."""
        i = math.floor((x + self.half_extent_m) / self.tile_m)
        j = math.floor((y + self.half_extent_m) / self.tile_m)
        n = self.heights_m.shape[0]
        return float(self.heights_m[i, j]) if 0 <= i < n and 0 <= j < n else 0.0

    def scene_model(self):
        """The simulation scene (the floor and Atlas) with the raised tiles as boxes, compiled."""
        import mujoco

        spec = mujoco.MjSpec.from_file(str(SCENE_MJCF))
        world = spec.worldbody
        n = self.heights_m.shape[0]
        half = 0.5 * self.tile_m
        for i in range(n):
            for j in range(n):
                top = float(self.heights_m[i, j])
                if top <= 0.0:
                    continue
                geom = world.add_geom()
                geom.name = f"{TILE_PREFIX}{i}_{j}"
                geom.type = mujoco.mjtGeom.mjGEOM_BOX
                geom.size = [half, half, _TILE_HALF_THICKNESS_M]
                geom.pos = [(i + 0.5) * self.tile_m - self.half_extent_m, (j + 0.5) * self.tile_m - self.half_extent_m,
                            top - _TILE_HALF_THICKNESS_M]
                geom.contype, geom.conaffinity = 0, 1  # as the floor: touched by the robot, not by each other
                geom.rgba = [0.45, 0.42, 0.36, 1.0]
        model = spec.compile()
        names = tuple(model.joint(k).name for k in range(1, model.njnt))
        if names != JOINT_NAMES:
            raise RuntimeError(f"unexpected joint order in the terrain scene: {names}")
        return model

    def summary(self) -> dict:
        raised = self.heights_m[self.heights_m > 0]
        return {"tile_m": self.tile_m, "tiles_raised": int(raised.size),
                "max_height_m": float(raised.max()) if raised.size else 0.0,
                "mean_raised_height_m": float(raised.mean()) if raised.size else 0.0}


def draw_terrain(rng: np.random.Generator, height_range_m: tuple[float, float], raised_fraction: float,
                 tile_m: float, half_extent_m: float, flat_half_width_m: float) -> Terrain:
    """Each tile is raised with probability ``raised_fraction`` to a height U(height_range_m); tiles that
    overlap the square of half-width ``flat_half_width_m`` around the start stay at the floor."""
    n = int(math.ceil(2.0 * half_extent_m / tile_m))
    raised = rng.random((n, n)) < raised_fraction
    heights = np.where(raised, rng.uniform(*height_range_m, (n, n)), 0.0)
    lo = (np.arange(n) * tile_m) - 0.5 * n * tile_m  # tile edges
    near = (lo < flat_half_width_m) & (lo + tile_m > -flat_half_width_m)
    heights[np.ix_(near, near)] = 0.0
    return Terrain(tile_m=tile_m, heights_m=heights)
