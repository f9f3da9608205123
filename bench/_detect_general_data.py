"""The general-purpose detector's data: simulated flights as one ``.npz`` of frames and boxes.

bench/_detect_general.py runs in its own virtual environment (``.venv-tv``, torch and
torchvision, no skyquery), so the frames and the true boxes reach it through a file, written
here with the main environment. The file holds

* ``images``: uint8 (N, H, W, 3), the flights' frames as decoded (BGR), flight by flight;
* ``frame_idx``: int64 (N,), each image's frame in its flight; ``flight``: int64 (N,), the
  index of its flight in the list given;
* ``boxes``: float32 (M, 4), ``x0, y0, x1, y1`` in pixels, and ``box_image``: int64 (M,),
  the image of each box.

A box is the true ground centre projected through the true pose, plus or minus half the
class's box side (:data:`skyquery.detect.train.CLASS_DEFAULTS`: 0.6 m for pedestrians, 3.6 m
for cars) at the ground resolution there (about 0.077 m/px at 960 x 540), so it is the
same box the change-aware detector is trained on. Objects whose centre is outside the image
are left out (bench/detect.py ignores them when scoring); boxes that reach past the border
are kept whole, so their centre stays the object's.

:data:`GENERAL_TRAIN_ARGS` holds the architecture of each class (chosen on the training
world's held-out frames); :func:`run_general` runs a command of bench/_detect_general.py in
``.venv-tv`` and returns the JSON line it prints last; :func:`read_detections` reads its
``detect`` output as the columns that bench/detect.py's ``score`` takes.
"""

from __future__ import annotations

import json
import subprocess
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from skyquery.detect.data import flight_frames, from_groundtruth, true_cameras
from skyquery.detect.train import CLASS_DEFAULTS
from skyquery.flight.io import read_flight_dir
from skyquery.geo.camera import Camera

ROOT = Path(__file__).resolve().parents[1]
#: The interpreter of the torchvision environment, and the script it runs.
TV_PYTHON = ROOT / ".venv-tv" / "bin" / "python"
GENERAL = ROOT / "bench" / "_detect_general.py"
#: Extra ``train`` arguments per class: FCOS finds the 8 px pedestrians on its stride-4 level,
#: where RetinaNet's anchors of the box size overlap them too little; on 47 px cars
#: RetinaNet does better, and the scale and colour jitter helps it (it slows pedestrians).
GENERAL_TRAIN_ARGS: dict[str, tuple[str, ...]] = {
    "pedestrian": ("--arch", "fcos"),
    "car": ("--arch", "retinanet", "--jitter"),
}


def ground_px_per_m(cam: Camera, uv_px: np.ndarray) -> np.ndarray:
    """Pixels per metre on the ground at each pixel (the root of the local area scale)."""
    g = cam.pixel_to_ground
    g0, gx, gy = g(uv_px), g(uv_px + [1.0, 0.0]), g(uv_px + [0.0, 1.0])
    a, b = gx - g0, gy - g0
    m2_per_px2 = np.abs(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])
    return np.asarray(1.0 / np.sqrt(m2_per_px2))


def general_npz(
    flights: Sequence[Path], cls: str, out: Path, max_frames: int | None = None
) -> Path:
    """Write the frames of ``flights`` and their ``cls`` boxes to ``out`` (see the module doc).

    ``max_frames`` keeps that many frames of each flight, evenly spaced (None: all).
    """
    if cls not in CLASS_DEFAULTS:
        raise ValueError(f"expected a class of {sorted(CLASS_DEFAULTS)}, got {cls!r}")
    size_m = CLASS_DEFAULTS[cls][0]
    images: list[np.ndarray] = []
    frame_idx: list[int] = []
    flight_of: list[int] = []
    boxes: list[np.ndarray] = []
    box_image: list[np.ndarray] = []
    for k, flight in enumerate(flights):
        fd = read_flight_dir(flight)
        w, h = fd.flight.camera.width_px, fd.flight.camera.height_px
        ann = from_groundtruth(flight, fd.flight.camera).of_class(cls)
        cams = true_cameras(flight, fd.flight.camera)
        frames = [(fi, img) for fi, _, img, _ in flight_frames(fd, {})]
        if max_frames is not None and len(frames) > max_frames:
            pick = np.unique(np.linspace(0, len(frames) - 1, max_frames).round().astype(int))
            frames = [frames[i] for i in pick]
        for fi, img in frames:
            m = ann.frame_idx == fi
            xy = np.column_stack([ann.x_px[m], ann.y_px[m]])
            xy = xy[(xy[:, 0] >= 0) & (xy[:, 0] < w) & (xy[:, 1] >= 0) & (xy[:, 1] < h)]
            if len(xy) and fi in cams:
                half = 0.5 * size_m * ground_px_per_m(cams[fi], xy)[:, None]
                boxes.append(np.hstack([xy - half, xy + half]))
                box_image.append(np.full(len(xy), len(images), np.int64))
            images.append(img)
            frame_idx.append(fi)
            flight_of.append(k)
    out.parent.mkdir(parents=True, exist_ok=True)
    np.savez(
        out,
        images=np.stack(images).astype(np.uint8),
        frame_idx=np.asarray(frame_idx, np.int64),
        flight=np.asarray(flight_of, np.int64),
        boxes=np.concatenate(boxes).astype(np.float32) if boxes else np.zeros((0, 4), np.float32),
        box_image=np.concatenate(box_image) if box_image else np.zeros(0, np.int64),
    )
    return out


def run_general(*args: str | Path, timeout_s: float | None = None) -> dict[str, Any]:
    """Run ``bench/_detect_general.py ARGS`` in ``.venv-tv``; its last stdout line, parsed."""
    if not TV_PYTHON.is_file():
        raise FileNotFoundError(f"expected the torchvision environment at {TV_PYTHON}, got none")
    r = subprocess.run(
        [str(TV_PYTHON), str(GENERAL), *map(str, args)], capture_output=True, text=True,
        timeout=timeout_s,
    )  # fmt: skip
    if r.returncode != 0:
        raise RuntimeError(
            f"_detect_general.py {args[0]} failed ({r.returncode}): {r.stderr[-2000:]}"
        )
    out: dict[str, Any] = json.loads(r.stdout.strip().splitlines()[-1])
    return out


def read_detections(path: Path) -> dict[str, np.ndarray]:
    """A ``detect`` output as ``frame_idx``, ``xmin_px`` .. ``ymax_px``, ``score``, ``flight``."""
    with np.load(path) as z:
        cols = {
            "frame_idx": z["frame_idx"].astype(np.int64), "xmin_px": z["x0"], "ymin_px": z["y0"],
            "xmax_px": z["x1"], "ymax_px": z["y1"], "score": z["score"],
        }  # fmt: skip
        if "flight" in z.files:
            cols["flight"] = z["flight"].astype(np.int64)
    return cols
