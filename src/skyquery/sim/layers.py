"""The world's vector layers as georeferenced masks beside each flight: ``layers/<name>.png``.

Each layer is an 8-bit greyscale PNG (255 inside, 0 outside) plus a world file ``<name>.pgw``
in region metres, which :func:`skyquery.geo.raster.read_png` reads without further arguments
and the DSL's ``Import('<name>.png')`` finds beside a flight. The layers are:

=================  ==============================================================
``roads``          the carriageway, kerb to kerb (lanes, cycle and parking lanes)
``crosswalks``     the crosswalk areas (the full 3 m band across the carriageway)
``cycling-lanes``  the 1.8 m cycle lanes
``parking-stalls`` every parking stall, kerbside and in lots
=================  ==============================================================

A cell is inside when its centre is (``rasterize_mask``'s rule). The default cell is 0.5 m,
so a 1.8 m cycle lane is three or four cells across; a world larger than
``MAX_SIDE_PX * cell_m`` gets coarser cells, so that no layer exceeds
``MAX_SIDE_PX`` pixels a side (PNG compresses such masks to a few kB per km²). An
orthophoto world writes only the layers its world file gives (it has no roads).
"""

from __future__ import annotations

import math
import os
import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np
from PIL import Image
from shapely.geometry.base import BaseGeometry

from skyquery.geo.grid import Grid
from skyquery.geo.raster import rasterize_mask
from skyquery.sim.layout import CityPlan
from skyquery.sim.world import World

#: Default cell of the masks (metres).
LAYER_CELL_M = 0.5
#: Largest side of a layer in pixels; bigger worlds get coarser cells.
MAX_SIDE_PX = 8192

#: Layer name -> the plan's geometry for it (one table; docs and tests read it).
LAYERS: dict[str, Callable[[CityPlan], list[BaseGeometry]]] = {
    "roads": lambda p: [] if p.carriageway.is_empty else [p.carriageway],
    "crosswalks": lambda p: list(p.crosswalks),
    "cycling-lanes": lambda p: list(p.cycle_lanes),
    "parking-stalls": lambda p: list(p.spots),
}


def layer_grid(world: World, cell_m: float = LAYER_CELL_M) -> Grid:
    """The grid the layers are drawn on: the world's bounds at ``cell_m`` (or coarser)."""
    x0, y0, x1, y1 = world.bounds_m
    side_m = max(x1 - x0, y1 - y0)
    cell = max(float(cell_m), side_m / MAX_SIDE_PX)
    n_cols = math.ceil((x1 - x0) / cell - 1e-9)
    n_rows = math.ceil((y1 - y0) / cell - 1e-9)
    return Grid((x0, y0), cell, (n_rows, n_cols))


def write_layers(world: World, folder: str | Path, cell_m: float = LAYER_CELL_M) -> list[str]:
    """Write ``<name>.png`` and ``<name>.pgw`` for each layer the world has, into ``folder``.

    Returns
    -------
    list of str
        The file names written (PNG and world file of each layer), in :data:`LAYERS` order.

    Examples
    --------
    >>> write_layers(World(WorldParams(seed=1)), "flight/layers")  # doctest: +SKIP
    ['roads.png', 'roads.pgw', 'crosswalks.png', ...]
    """
    d = Path(folder)
    d.mkdir(parents=True, exist_ok=True)
    grid = layer_grid(world, cell_m)
    procedural = world.ortho is None
    names: list[str] = []
    for name, geoms_of in LAYERS.items():
        geoms = geoms_of(world.plan)
        if not geoms and not procedural:
            continue
        mask = grid.to_north_up(rasterize_mask(geoms, grid))
        img = Image.fromarray(np.where(mask, 255, 0).astype(np.uint8))
        img.save(d / f"{name}.png", optimize=True)
        _write_world_file(d / f"{name}.pgw", grid)
        names += [f"{name}.png", f"{name}.pgw"]
    return names


def link_layers(src: str | Path, dst: str | Path, names: list[str]) -> None:
    """Hard-link (or, across file systems, copy) the files ``names`` from ``src`` to ``dst``."""
    s, d = Path(src), Path(dst)
    d.mkdir(parents=True, exist_ok=True)
    for n in names:
        try:
            os.link(s / n, d / n)
        except OSError:
            shutil.copyfile(s / n, d / n)


def _write_world_file(path: Path, grid: Grid) -> None:
    # A world file gives the centre of the upper-left pixel: north-west corner + half a cell.
    x0, _, _, y1 = grid.bounds_m
    c = grid.cell_m
    lines = [c, 0.0, 0.0, -c, x0 + c / 2, y1 - c / 2]
    path.write_text("".join(f"{v:.6f}\n" for v in lines), encoding="utf-8")
