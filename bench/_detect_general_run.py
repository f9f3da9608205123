"""bench/detect.py's general-purpose rows: train, run and time bench/_detect_general.py in
``.venv-tv`` (torch 2.14.1 with torchvision; ``make .venv-tv``) on the bench's flights.

The data are the change-aware model's: the same training flights with the same true
centres and box sides, at the frames' own resolution (the detector picks its own input
scale). Two things make the split and the labels the same as ours: the validation images
are the last 20 % of *each* flight (our split), placed last in the file because the script
holds out the file's last 20 %; and the cars baked into the Toledo orthophoto, which our
training leaves out of the loss as ignore zones, are painted over (``cv2.inpaint``) in its
images, since torchvision's detectors have no ignore regions.

Timing is the best of :data:`TIMING_REPEATS` runs of the script's ``time`` command, as
bench/detect.py times ours.
"""

from __future__ import annotations

import subprocess
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from _detect_general_data import general_npz, read_detections, run_general

ROOT = Path(__file__).resolve().parents[1]
TV_PYTHON = ROOT / ".venv-tv" / "bin" / "python"
SCRIPT = ROOT / "bench" / "_detect_general.py"
VAL_FRACTION = 0.2
TIMING_REPEATS = 3


def available() -> str | None:
    """None when ``.venv-tv`` imports torchvision, else why not (one line)."""
    if not TV_PYTHON.is_file():
        return f"no {TV_PYTHON} (make .venv-tv)"
    r = subprocess.run(
        [str(TV_PYTHON), "-c", "import torchvision"], capture_output=True, text=True, check=False
    )
    if r.returncode:
        return f"{TV_PYTHON} cannot import torchvision: {r.stderr.strip().splitlines()[-1:]}"
    return None


def inpaint_zones(image: np.ndarray, zones_px: np.ndarray) -> np.ndarray:
    """``image`` with each (x, y, r) zone painted over from its surroundings."""
    if len(zones_px) == 0:
        return image
    mask = np.zeros(image.shape[:2], np.uint8)
    for x, y, r in zones_px:
        if np.isfinite([x, y, r]).all():
            cv2.circle(mask, (round(x), round(y)), max(1, round(r)), 255, -1)
    if not mask.any():
        return image
    return np.asarray(cv2.inpaint(image, mask, 5, cv2.INPAINT_TELEA), np.uint8)


def val_last_order(sizes: list[int]) -> list[tuple[int, int]]:
    """(flight, image) pairs: every flight's first 80 % of images, then every flight's last
    20 % (at least one image of a flight of two or more)."""
    n_val = [max(1, round(n * VAL_FRACTION)) if n > 1 else 0 for n in sizes]
    head = [(k, i) for k, n in enumerate(sizes) for i in range(n - n_val[k])]
    tail = [(k, i) for k, n in enumerate(sizes) for i in range(n - n_val[k], n)]
    return head + tail


def training_npz(
    flights: Mapping[str, Path],
    cls: str,
    out: Path,
    max_frames: int,
    zones: Mapping[str, Mapping[int, np.ndarray]] | None = None,
) -> Path:
    """One training file for ``flights``: each flight's first 80 % of frames, then each
    flight's last 20 % (the validation images, where the script looks for them)."""
    parts: list[dict[str, np.ndarray]] = []
    with tempfile.TemporaryDirectory(prefix="gp-") as tmp:
        for name, flight in flights.items():
            f = general_npz([flight], cls, Path(tmp) / f"{name}.npz", max_frames)
            with np.load(f) as d:
                p = {k: d[k] for k in d.files}
            z = (zones or {}).get(name)
            if z:
                p["images"] = np.stack(
                    [inpaint_zones(im, z.get(int(fi), np.zeros((0, 3))))
                     for im, fi in zip(p["images"], p["frame_idx"], strict=True)]
                )  # fmt: skip
            parts.append(p)
    order = val_last_order([len(p["images"]) for p in parts])
    new_index = {ki: j for j, ki in enumerate(order)}
    boxes, box_image = [], []
    for k, p in enumerate(parts):
        boxes.append(p["boxes"])
        box_image.append(np.array([new_index[(k, int(i))] for i in p["box_image"]], np.int64))
    np.savez(
        out,
        images=np.stack([parts[k]["images"][i] for k, i in order]),
        frame_idx=np.array([parts[k]["frame_idx"][i] for k, i in order], np.int64),
        flight=np.array([k for k, _ in order], np.int64),
        boxes=np.concatenate(boxes).astype(np.float32),
        box_image=np.concatenate(box_image).reshape(-1),
    )
    return out


#: The detector and its settings, chosen by validation AP on the last fifth of two training
#: flights over world seed 7 (never the reported worlds): FCOS (ResNet-18 FPN) on 256 px
#: crops reached 0.970 (pedestrians) and 0.977 (cars) in 360 s of CPU, where 384 px crops
#: gave 0.964, the input upscaled twice 0.944, and RetinaNet 0.764 (pedestrians).
#: ``--jitter`` (our trainer's scale, colour, blur and noise) was the script's default when
#: the committed full run trained (13:56 UTC); it is off by default since 906aa8f, and
#: ``_detect_general_data.GENERAL_TRAIN_ARGS`` (RetinaNet for cars) came later still: neither
#: is in a full run yet, so this keeps what produced bench/results/detect.json.
GENERAL_ARGS = ("--arch", "fcos", "--crop-px", "256", "--jitter")


def train(data: Path, out: Path, budget_s: float, seed: int = 0) -> dict[str, Any]:
    """Train from scratch for ``budget_s`` seconds of the process's CPU time on one thread
    (ours gets the same number of wall-clock seconds, so on a busy machine the baseline gets
    the larger share)."""
    return run_general(
        "train", "--data", str(data), "--out", str(out), "--budget-s", str(budget_s),
        "--seed", str(seed), "--threads", "1", "--clock", "cpu", *GENERAL_ARGS,
    )  # fmt: skip


def detect(model: Path, flight: Path, cls: str, work: Path) -> dict[str, np.ndarray]:
    """Detections of every frame of ``flight`` as bench/detect.py's detection columns."""
    data = general_npz([flight], cls, work / f"{flight.name}_{cls}_test.npz")
    dets = work / f"{flight.name}_{cls}_dets.npz"
    run_general("detect", "--model", model, "--data", data, "--out", dets, "--threads", "2")
    with np.load(dets) as d:
        seconds = np.float64(d["seconds"])
    return {**read_detections(dets), "seconds": seconds}


def fps_1080p(model: Path, flight: Path, cls: str, work: Path, n: int = 16) -> float:
    """Frames per second at 1920 x 1080 on two threads, the best of the repeats."""
    data = work / f"{flight.name}_{cls}_test.npz"
    if not data.is_file():
        general_npz([flight], cls, data)
    runs = [
        run_general("time", "--model", model, "--data", data, "--n", str(n),
                    "--threads", "2")["fps_1080p"]
        for _ in range(TIMING_REPEATS)
    ]  # fmt: skip
    return float(max(runs))
