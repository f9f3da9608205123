"""World files: a small JSON or TOML description of a procedural or an orthophoto world.

A procedural world (``kind = "procedural"``, the default) takes the keys of
:class:`~skyquery.sim.world.WorldParams`::

    kind = "procedural"
    seed = 7
    size_m = [600, 600]

An orthophoto world (``kind = "orthophoto"``) takes ``seed``, ``resolution_m``, ``tile_px``,
``cache_tiles``, ``name``, ``anchor_lon``/``anchor_lat`` and ``size_m`` (the default is the
photo's extent, padded to the 500 m minimum with grass), plus the keys of
:class:`~skyquery.sim.ortho.OrthoParams` (``image``, ``image_resolution_m``, ``detail``,
``nodata_white``, ``layers``, ``layers_crs``, ``lot_kind``, ``pad_xy_m``)::

    {"kind": "orthophoto", "image": "../shared/data/imagery/aukerman_orthomosaic.png",
     "image_resolution_m": 0.45, "pad_xy_m": [-21, -29]}

Relative paths in a world file are looked up beside the world file first, then in the
current directory (so a path relative to the project root works when the command runs
there, as the shipped examples assume).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from skyquery.errors import ParamError
from skyquery.sim.ortho import OrthoParams, OrthoSource, load_orthophoto, plan_from_layers
from skyquery.sim.table_file import read_table_file
from skyquery.sim.world import World, WorldParams

#: Keys an orthophoto world file may use besides the OrthoParams fields.
_ORTHO_WORLD_KEYS = (
    "seed",
    "resolution_m",
    "tile_px",
    "cache_tiles",
    "name",
    "anchor_lon",
    "anchor_lat",
    "size_m",
)
_MIN_SIZE_M = 500.0


def read_world_file(path: str | Path) -> dict[str, Any]:
    """The table of a ``.json`` or ``.toml`` world (or route) file."""
    return read_table_file(path, "world")


def load_world(path: str | Path) -> World:
    """Build the world a JSON or TOML world file describes.

    Examples
    --------
    >>> w = load_world("examples/worlds/city_small.json")  # doctest: +SKIP
    >>> w.params.seed                                         # doctest: +SKIP
    7
    """
    p = Path(path)
    return world_from_dict(read_world_file(p), str(p), (p.parent, Path.cwd()))


def world_from_dict(
    d: dict[str, Any], source: str = "world", base_dirs: tuple[Path, ...] = (Path.cwd(),)
) -> World:
    """Build a world from a parsed world file (see the module docstring for the keys)."""
    kind = d.get("kind", "procedural")
    if kind == "procedural":
        return World(WorldParams.from_dict(d, source=source))
    if kind != "orthophoto":
        raise ParamError(f"{source}: expected kind 'procedural' or 'orthophoto', got {kind!r}")
    ortho_keys = set(OrthoParams.__dataclass_fields__)
    known = ortho_keys | set(_ORTHO_WORLD_KEYS) | {"kind"}
    unknown = sorted(set(d) - known)
    if unknown:
        raise ParamError(
            f"{source}: expected orthophoto world keys among {sorted(known - {'kind'})}, "
            f"got unknown {unknown}"
        )
    try:
        op = OrthoParams(**{k: v for k, v in d.items() if k in ortho_keys})
    except TypeError as e:
        raise ParamError(f"{source}: {e}") from e
    defaults = WorldParams()
    given_anchor = "anchor_lon" in d or "anchor_lat" in d
    anchor = (
        float(d.get("anchor_lon", defaults.anchor_lon)),
        float(d.get("anchor_lat", defaults.anchor_lat)),
    )
    is_png = Path(op.image).suffix.lower() not in (".tif", ".tiff", ".gtiff")
    photo, anchor = load_orthophoto(op, anchor if (given_anchor or is_png) else None, base_dirs)
    # The photo is centred on the anchor (a GeoTIFF about its own centre); the world is
    # centred too, at least 500 m and at least the photo's extent.
    x0, y0, x1, y1 = photo.bounds_m
    need_w = 2 * max(abs(x0), abs(x1))
    need_h = 2 * max(abs(y0), abs(y1))
    size = d.get("size_m")
    if size is None:
        w = max(_MIN_SIZE_M, math.ceil(need_w))
        h = max(_MIN_SIZE_M, math.ceil(need_h))
    else:
        w, h = (float(size), float(size)) if isinstance(size, int | float) else tuple(size)
    kw = {k: d[k] for k in ("seed", "resolution_m", "tile_px", "cache_tiles", "name") if k in d}
    try:
        wp = WorldParams(
            size_m=(float(w), float(h)),
            anchor_lon=anchor[0],
            anchor_lat=anchor[1],
            **kw,
        )
    except TypeError as e:
        raise ParamError(f"{source}: {e}") from e
    plan = plan_from_layers(
        op,
        World(wp).region,
        (-wp.size_m[0] / 2, -wp.size_m[1] / 2, wp.size_m[0] / 2, wp.size_m[1] / 2),
        base_dirs,
    )
    return World(wp, OrthoSource(photo, plan, float(op.detail)))
