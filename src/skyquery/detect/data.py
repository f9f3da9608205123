"""Training data: annotations (three formats) and a flight's frames with their poses.

Annotations are object centres per frame, in the frame's full-resolution pixels:

* the simulator's ground truth, ``groundtruth/objects.csv`` (read through
  :mod:`skyquery.flight.groundtruth`; the centre is the true ground point projected through
  the true pose, so a box clipped at the image border does not pull it inwards);
* COCO JSON: ``images`` (``id``, ``file_name``), ``annotations`` (``image_id``,
  ``category_id``, ``bbox`` = x, y, w, h) and ``categories`` (``id``, ``name``); an image's
  frame index is its ``frame_idx`` key when present, else the digits of its file name
  (``000123.jpg`` is frame 123);
* a CSV of centres with the header ``frame_idx,x_px,y_px,cls``.

:func:`flight_frames` yields a flight's frames with ``H_img_to_world`` from a frames table
(the alignment's estimate) or from the simulator's true poses.
"""

from __future__ import annotations

import csv
import json
import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from skyquery.align.frames_table import FramesTable
from skyquery.arrays import FloatArray, Image, IntArray, ObjectArray
from skyquery.errors import FlightFormatError, SkyQueryError
from skyquery.flight.groundtruth import groundtruth_dir, read_objects, read_poses
from skyquery.flight.io import FlightDir
from skyquery.flight.video import open_frames
from skyquery.geo.camera import Camera, Intrinsics, Pose

#: The header of a CSV of object centres.
CENTRES_HEADER = ("frame_idx", "x_px", "y_px", "cls")


class AnnotationError(SkyQueryError, ValueError):
    """An annotation file is missing or malformed."""


@dataclass(frozen=True)
class Annotations:
    """Object centres per frame (full-resolution pixels), with their class.

    ``xyxy_px`` is each object's box in the image when the source has one (NaN else).
    """

    frame_idx: IntArray
    x_px: FloatArray
    y_px: FloatArray
    cls: ObjectArray
    xyxy_px: FloatArray

    def __len__(self) -> int:
        return len(self.frame_idx)

    def of_class(self, cls: str) -> Annotations:
        """Only the objects of one class."""
        m = self.cls == cls
        return Annotations(
            self.frame_idx[m], self.x_px[m], self.y_px[m], self.cls[m], self.xyxy_px[m]
        )

    def by_frame(self) -> dict[int, FloatArray]:
        """(N, 2) centres of each annotated frame."""
        order = np.argsort(self.frame_idx, kind="stable")
        fi = self.frame_idx[order]
        xy = np.column_stack([self.x_px, self.y_px])[order]
        cuts = np.flatnonzero(np.diff(fi)) + 1
        return {
            int(f[0]): p
            for f, p in zip(np.split(fi, cuts), np.split(xy, cuts), strict=True)
            if len(f)
        }


def true_cameras(flight_dir: str | Path, intr: Intrinsics) -> dict[int, Camera]:
    """The simulator's true camera of each frame (``groundtruth/poses.csv``)."""
    p = read_poses(groundtruth_dir(flight_dir))
    return {
        int(p.frame_idx[k]): Camera(
            intr,
            Pose(
                float(p.x_m[k]),
                float(p.y_m[k]),
                float(p.h_m[k]),
                float(p.yaw_rad[k]),
                float(p.pitch_rad[k]),
                float(p.roll_rad[k]),
            ),
        )
        for k in range(len(p))
    }


def from_groundtruth(flight_dir: str | Path, intr: Intrinsics) -> Annotations:
    """The true objects of a simulated flight as centres in its frames."""
    objs = read_objects(groundtruth_dir(flight_dir))
    cams = true_cameras(flight_dir, intr)
    xy = np.full((len(objs), 2), np.nan)
    for f in np.unique(objs.frame_idx):
        m = objs.frame_idx == f
        cam = cams.get(int(f))
        if cam is not None:
            xy[m] = cam.ground_to_pixel(np.column_stack([objs.x_m[m], objs.y_m[m]]))
    return Annotations(objs.frame_idx, xy[:, 0], xy[:, 1], objs.cls, objs.box_px)


def from_coco(path: str | Path) -> Annotations:
    """Centres of the boxes of a COCO JSON file (see the module docstring)."""
    p = Path(path)
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
        images = {int(im["id"]): im for im in doc["images"]}
        names = {int(c["id"]): str(c["name"]) for c in doc["categories"]}
        anns = doc["annotations"]
        rows = [
            (_frame_of(images[int(a["image_id"])]), *map(float, a["bbox"][:4]),
             names[int(a["category_id"])])
            for a in anns
        ]  # fmt: skip
    except FileNotFoundError:
        raise AnnotationError(f"expected a COCO JSON file at {p}, got a missing path") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise AnnotationError(f"expected COCO JSON in {p}, got unreadable content ({e})") from None
    except (KeyError, TypeError, ValueError, IndexError) as e:
        raise AnnotationError(
            f"expected COCO images, categories and annotations with bbox in {p}, got an "
            f"entry without {e}"
        ) from None
    if not rows:
        return _empty()
    fi = np.array([r[0] for r in rows], dtype=np.int64)
    b = np.array([r[1:5] for r in rows], dtype=np.float64)
    xyxy = np.column_stack([b[:, 0], b[:, 1], b[:, 0] + b[:, 2], b[:, 1] + b[:, 3]])
    cls = np.array([r[5] for r in rows], dtype=object)
    return Annotations(fi, (xyxy[:, 0] + xyxy[:, 2]) / 2, (xyxy[:, 1] + xyxy[:, 3]) / 2, cls, xyxy)


def _frame_of(image: dict[str, Any]) -> int:
    if "frame_idx" in image:
        return int(image["frame_idx"])
    digits = re.findall(r"\d+", Path(str(image["file_name"])).stem)
    if not digits:
        raise ValueError(f"a frame number in file_name {image['file_name']!r}")
    return int(digits[-1])


def from_centres_csv(path: str | Path) -> Annotations:
    """A CSV of centres, header :data:`CENTRES_HEADER`."""
    p = Path(path)
    if not p.is_file():
        raise AnnotationError(f"expected a CSV of centres at {p}, got a missing path")
    with open(p, newline="", encoding="utf-8") as f:
        r = csv.reader(f)
        header = tuple(next(r, ()))
        if header != CENTRES_HEADER:
            raise AnnotationError(
                f"expected the header {','.join(CENTRES_HEADER)} in {p}, got {','.join(header)}"
            )
        rows = []
        for line, row in enumerate(r, start=2):
            try:
                rows.append((int(row[0]), float(row[1]), float(row[2]), str(row[3])))
            except (ValueError, IndexError):
                raise AnnotationError(
                    f"expected frame_idx,x_px,y_px,cls at {p}:{line}, got {','.join(row)!r}"
                ) from None
    if not rows:
        return _empty()
    return Annotations(
        np.array([r[0] for r in rows], dtype=np.int64),
        np.array([r[1] for r in rows]), np.array([r[2] for r in rows]),
        np.array([r[3] for r in rows], dtype=object), np.full((len(rows), 4), np.nan),
    )  # fmt: skip


def read_annotations(path: str | Path) -> Annotations:
    """COCO JSON (``.json``) or a CSV of centres (``.csv``), by the file's suffix."""
    suffix = Path(path).suffix.lower()
    if suffix == ".json":
        return from_coco(path)
    if suffix == ".csv":
        return from_centres_csv(path)
    raise AnnotationError(f"expected annotations as .json (COCO) or .csv (centres), got {path}")


def _empty() -> Annotations:
    z = np.zeros(0)
    return Annotations(np.zeros(0, np.int64), z, z, np.zeros(0, object), np.zeros((0, 4)))


def homographies(fd: FlightDir, frames: FramesTable | None) -> dict[int, FloatArray]:
    """``H_img_to_world`` per frame: the frames table's, or the true poses' when it is None."""
    if frames is None:
        if fd.groundtruth_dir is None:
            raise FlightFormatError(
                f"expected aligned frames or groundtruth/ for flight {fd.root}, found neither"
            )
        return {f: c.H_img_to_world() for f, c in true_cameras(fd.root, fd.flight.camera).items()}
    if frames.H_img_to_world is None:
        raise FlightFormatError(f"expected H_img_to_world in the frames of {fd.root}, found none")
    return {int(f): H for f, H in zip(frames.frame_idx, frames.H_img_to_world, strict=True)}


def flight_frames(
    fd: FlightDir, H_of: dict[int, FloatArray], sample_fps: float | None = None
) -> Iterator[tuple[int, float, Image, FloatArray]]:
    """``(frame_idx, t, image, H_img_to_world)`` of a flight's frames, decoded one by one.

    Frames with no entry in ``H_of`` come with a NaN homography (the stacker skips them).
    """
    nan = np.full((3, 3), np.nan)
    with open_frames(fd.media_path, fps=fd.flight.fps or None) as src:
        for fr in src.iter_frames(sample_fps=sample_fps):
            t = fd.flight.start_t + fr.t_s
            yield fr.frame_idx, t, fr.image, H_of.get(fr.frame_idx, nan)
