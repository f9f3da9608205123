"""An orthoimage cut from a tiled basemap (the simulator's world), for OrthoimageSIFT."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from skyquery.arrays import FloatArray, Image


def orthoimage(
    world: Any, bounds_m: tuple[float, float, float, float], gsd_m: float
) -> tuple[Image, FloatArray]:
    """The basemap over ``bounds_m`` at the coarsest pyramid level no coarser than ``gsd_m``.

    ``world`` is anything with ``level_resolution_m``, ``tile_range``, ``window``,
    ``H_world_to_level_px`` and ``params.tile_px`` (a :class:`skyquery.sim.World`). Returns
    the image and the homography from ground metres to its pixels.
    """
    level = 0
    while level < 6 and world.level_resolution_m(level + 1) <= gsd_m:
        level += 1
    i0, j0, i1, j1 = world.tile_range(level, bounds_m)
    img = np.asarray(world.window(level, i0, j0, i1, j1), dtype=np.uint8)
    t = float(world.params.tile_px)
    T = np.array([[1.0, 0.0, -i0 * t], [0.0, 1.0, -j0 * t], [0.0, 0.0, 1.0]])
    H = T @ np.asarray(world.H_world_to_level_px(level), dtype=np.float64)
    if not math.isfinite(float(H[0, 0])):  # pragma: no cover - a world always gives one
        raise ValueError("the world's homography is not finite")
    return img, H
