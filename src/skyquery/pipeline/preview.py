"""PNG previews of a simulated flight: the world map with the flight path, and a frame with boxes.

These are the pictures a person looks at to trust the simulator: the map shows where the drone
flew (true track and noisy GPS) over the city's vector layers, the frame shows every
ground-truth object boxed where the simulator says it is.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # headless: write files, never open windows

import matplotlib.pyplot as plt
import numpy as np
import numpy.typing as npt
from matplotlib.collections import PatchCollection
from matplotlib.patches import Polygon as MplPolygon
from matplotlib.patches import Rectangle
from shapely.geometry import MultiPolygon, Polygon
from shapely.geometry.base import BaseGeometry

from skyquery.arrays import FloatArray
from skyquery.sim.layout import CityPlan

#: Map colours per layer, drawn in this order.
LAYER_STYLE: dict[str, dict[str, str | float]] = {
    "grass": {"fc": "#b9d99b", "ec": "none"},
    "parks": {"fc": "#9fcc7f", "ec": "none"},
    "carriageway": {"fc": "#6e6e6e", "ec": "none"},
    "sidewalks": {"fc": "#d3d0c8", "ec": "none"},
    "lots": {"fc": "#8d8d99", "ec": "#444455", "lw": 0.4},
    "cycle_lanes": {"fc": "#c8553d", "ec": "none"},
    "crosswalks": {"fc": "#ffffff", "ec": "#222222", "lw": 0.3},
    "spots": {"fc": "none", "ec": "#f4e409", "lw": 0.3},
    "buildings": {"fc": "#b07b5a", "ec": "#5a3a28", "lw": 0.4},
}

#: The layers named in the map's legend, with their labels.
LEGEND_LAYERS: dict[str, str] = {
    "carriageway": "road",
    "cycle_lanes": "cycle lane",
    "crosswalks": "crosswalk",
    "lots": "parking lot",
    "spots": "parking stall",
    "buildings": "building",
}

#: Track and footprint colours: none of them is a layer's colour (the GPS track was once
#: the cycle lanes' orange-red and vanished into them).
TRUE_TRACK_COLOUR = "#0d47a1"
GPS_TRACK_COLOUR = "#e040fb"
FOOTPRINT_COLOUR = "#00b8d4"

CLASS_COLOURS = {"car": "#00e5ff", "pedestrian": "#ff2dd4"}
#: The box colour of a class that has none of its own.
OTHER_COLOUR = "#ffff00"


def box_colour(cls: str) -> str:
    """The colour of a ``cls`` box in :func:`frame_boxes_png` (and of its legend entry)."""
    return CLASS_COLOURS.get(cls, OTHER_COLOUR)


def _polygons(geom: BaseGeometry | list[Polygon]) -> list[Polygon]:
    if isinstance(geom, list):
        return [p for g in geom for p in _polygons(g)]
    if isinstance(geom, Polygon):
        return [] if geom.is_empty else [geom]
    if isinstance(geom, MultiPolygon):
        return list(geom.geoms)
    return [p for g in getattr(geom, "geoms", []) for p in _polygons(g)]


def world_map_png(
    plan: CityPlan,
    out_png: str | Path,
    *,
    true_xy_m: FloatArray | None = None,
    gps_xy_m: FloatArray | None = None,
    footprints_m: list[Polygon] | None = None,
    title: str = "",
) -> Path:
    """Draw the city's layers, the true track, the GPS track and some footprints."""
    fig, ax = plt.subplots(figsize=(9, 9), dpi=110)
    for layer, style in LAYER_STYLE.items():
        # One collection per layer: thousands of patches drawn in one call.
        patches = [
            MplPolygon(np.asarray(poly.exterior.coords), closed=True)
            for poly in _polygons(getattr(plan, layer))
        ]
        ax.add_collection(
            PatchCollection(
                patches,
                facecolor=str(style["fc"]),
                edgecolor=str(style["ec"]),
                linewidth=float(style.get("lw", 0.0)),
            )
        )
    if plan.tree_xy_m:
        t = np.asarray(plan.tree_xy_m)
        ax.scatter(t[:, 0], t[:, 1], s=6, c="#2e7d32", linewidths=0, label="trees")
    for layer, label in LEGEND_LAYERS.items():
        style = LAYER_STYLE[layer]
        ax.add_patch(Rectangle((0, 0), 0, 0, fc=str(style["fc"]), ec=str(style["ec"]), label=label))
    for k, fp in enumerate(footprints_m or []):
        ax.add_patch(
            MplPolygon(
                np.asarray(fp.exterior.coords),
                closed=True,
                fill=False,
                ec=FOOTPRINT_COLOUR,
                lw=1.0,
                label="camera footprint" if k == 0 else None,
            )
        )
    if true_xy_m is not None:
        ax.plot(true_xy_m[:, 0], true_xy_m[:, 1], "-", c=TRUE_TRACK_COLOUR, lw=1.6,
                label="true track")  # fmt: skip
    if gps_xy_m is not None:
        ax.plot(gps_xy_m[:, 0], gps_xy_m[:, 1], "-", c=GPS_TRACK_COLOUR, lw=1.0,
                label="GPS track")  # fmt: skip
    pad = plan.pad_center_m
    ax.plot([pad[0]], [pad[1]], marker="s", ms=7, c="k", ls="none", label="landing pad")
    xmin, ymin, xmax, ymax = plan.bounds_m
    ax.set_xlim(xmin, xmax)
    ax.set_ylim(ymin, ymax)
    ax.set_aspect("equal")
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.set_title(title or "Simulated city and flight")
    ax.legend(loc="upper right", fontsize=8, framealpha=0.9, ncols=2)
    out = Path(out_png)
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
    return out


def frame_boxes_png(
    image_bgr: npt.NDArray[np.uint8],
    boxes_px: FloatArray,
    classes: list[str],
    out_png: str | Path,
    *,
    title: str = "",
) -> Path:
    """Draw one video frame with its ground-truth boxes ``(x0, y0, x1, y1)`` in pixels."""
    h, w = image_bgr.shape[:2]
    fig, ax = plt.subplots(figsize=(w / 100, h / 100 + 0.4), dpi=100)
    ax.imshow(image_bgr[:, :, ::-1], extent=(0, w, h, 0), interpolation="nearest")
    for (x0, y0, x1, y1), cls in zip(boxes_px, classes, strict=True):
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, ec=box_colour(cls), lw=1.2))
    counts = {c: classes.count(c) for c in sorted(set(classes))}
    ax.set_title(title + "  " + ", ".join(f"{n} {c}" for c, n in counts.items()), fontsize=9)
    # The legend names every box colour, the classes in view and those that are not.
    names = [*CLASS_COLOURS, *(c for c in counts if c not in CLASS_COLOURS)]
    handles = [
        Rectangle(
            (0, 0), 0, 0, fill=False, ec=box_colour(c), lw=1.5, label=f"{c} ({counts.get(c, 0)})"
        )
        for c in names
    ]
    ax.legend(handles=handles, loc="upper right", fontsize=8, framealpha=0.8)
    ax.set_axis_off()
    out = Path(out_png)
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
    return out
