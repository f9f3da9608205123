"""Tiny simulated flight directories for `skyquery run` tests, written by hand.

A flight looks straight down at the square 0..40 m of its region for ``n_frames`` frames
at 1 fps; ``cars`` are ``(object_id, x_m, y_m)`` seen in every frame. ``layers/`` holds
4 x 4 pixel masks of 10 m pixels over the same square, as PNG + world file.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from PIL import Image

#: The layers the simulator writes, and the 4 x 4 masks here (row 0 is north).
LAYERS: dict[str, list[list[int]]] = {
    "crosswalks": [[0, 0, 0, 0], [0, 0, 0, 0], [255, 255, 0, 0], [0, 0, 0, 0]],
    "cycling-lanes": [[0, 0, 0, 255], [0, 0, 0, 255], [0, 0, 0, 255], [0, 0, 0, 255]],
}


def write_layer(folder: Path, name: str, mask: list[list[int]]) -> None:
    """``name.png`` (grey 0/255) and ``name.pgw`` placing 10 m pixels over 0..40 m."""
    folder.mkdir(parents=True, exist_ok=True)
    Image.fromarray(np.asarray(mask, dtype=np.uint8), mode="L").save(folder / f"{name}.png")
    # A, D, B, E, C, F: pixel size, rotations, negative row size, top-left pixel centre.
    (folder / f"{name}.pgw").write_text("10\n0\n0\n-10\n5\n35\n")


def make_flight_dir(
    root: Path,
    flight_id: str,
    *,
    lon: float = 8.68,
    lat: float = 50.11,
    region: str = "lot",
    t0: float = 1700000000.0,
    n_frames: int = 5,
    cars: tuple[tuple[int, float, float], ...] = ((1, 15.0, 15.0),),
    layers: bool = True,
) -> Path:
    """A flight directory with flight.json, groundtruth/ and (optionally) layers/."""
    d = root / flight_id
    gt = d / "groundtruth"
    gt.mkdir(parents=True)
    (d / "flight.json").write_text(
        json.dumps({"id": flight_id, "region": {"name": region, "lon": lon, "lat": lat}})
    )
    f = np.arange(n_frames)
    poses = ["frame_idx,t,x_m,y_m,h_m,yaw_rad,pitch_rad,roll_rad"]
    poses += [f"{k},{t0 + k},20,20,50,0,0,0" for k in f]
    (gt / "poses.csv").write_text("\n".join(poses) + "\n")
    foot = ["frame_idx,x0_m,y0_m,x1_m,y1_m,x2_m,y2_m,x3_m,y3_m"]
    foot += [f"{k},0,0,40,0,40,40,0,40" for k in f]
    (gt / "footprints.csv").write_text("\n".join(foot) + "\n")
    objs = ["frame_idx,object_id,cls,x_m,y_m,heading_rad,length_m,width_m,x0_px,y0_px,x1_px,y1_px"]
    objs += [f"{k},{o},car,{x},{y},0,4.5,2.0,0,0,1,1" for k in f for o, x, y in cars]
    (gt / "objects.csv").write_text("\n".join(objs) + "\n")
    if layers:
        for name, mask in LAYERS.items():
            write_layer(d / "layers", name, mask)
    return d
