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

    {"kind": "orthophoto", "image": "$SKYQUERY_SHARED_DATA/imagery/aukerman_orthomosaic.png",
     "image_resolution_m": 0.45, "pad_xy_m": [-21, -29]}

A path (``image`` or a ``layers`` value) that starts with ``$SKYQUERY_SHARED_DATA`` (or
``${SKYQUERY_SHARED_DATA}``) resolves in the shared data folder: the environment variable's
value, or ``../shared/data`` beside the project when it is unset (:func:`shared_data_dir`).
Other relative paths are looked up beside the world file first, then in the current
directory.
"""

from __future__ import annotations

import math
import os
import re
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
#: The environment variable that names the shared data folder.
SHARED_DATA_ENV = "SKYQUERY_SHARED_DATA"
_SHARED_PREFIX = re.compile(r"^\$(\{SKYQUERY_SHARED_DATA\}|SKYQUERY_SHARED_DATA)(?=[/\\]|$)")
#: The project root of a source checkout (src/skyquery/sim/worldfile.py -> 3 levels up).
_PROJECT_ROOT = Path(__file__).resolve().parents[3]


def shared_data_dir() -> Path:
    """``$SKYQUERY_SHARED_DATA``, or ``../shared/data`` beside the project when it is unset."""
    env = os.environ.get(SHARED_DATA_ENV)
    return Path(env) if env else _PROJECT_ROOT.parent / "shared" / "data"


def expand_shared(path: str, source: str = "world") -> str:
    """``path`` with a leading ``$SKYQUERY_SHARED_DATA`` replaced by :func:`shared_data_dir`.

    Raises
    ------
    ParamError
        The path names the shared folder but no file is there.
    """
    m = _SHARED_PREFIX.match(path)
    if m is None:
        return path
    full = shared_data_dir() / path[m.end() :].lstrip("/\\")
    if not full.exists():
        how = (
            f"${SHARED_DATA_ENV} = {os.environ[SHARED_DATA_ENV]}"
            if os.environ.get(SHARED_DATA_ENV)
            else f"${SHARED_DATA_ENV} is unset, so ../shared/data beside the project"
        )
        raise ParamError(f"{source}: expected {path} at {full} ({how}), got no such file")
    return str(full)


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
    d = dict(d)
    if isinstance(d.get("image"), str):
        d["image"] = expand_shared(d["image"], source)
    if isinstance(d.get("layers"), dict):
        d["layers"] = {
            k: expand_shared(v, source) if isinstance(v, str) else v for k, v in d["layers"].items()
        }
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
