"""Real imagery with a printed marker in it, seen from a known pose: the detector's test rig.

The two real pad frames in ``telemetry/aruco_landing/media/`` have another detector's
overlay painted over the marker, so they cannot test detection. This rig composes frames
that can, from real parts:

* the **ground** is a real aerial image laid flat at its own ground sample distance (the
  Toledo nadir photos, 8.5 cm/px at 2400 px wide; the Aukerman orthomosaic, 0.45 m/px;
  the two real pad frames, dusk light, 1.3 and 1.7 cm/px);
* the **pad** is one of the real marker images of ``telemetry/aruco_landing/markers/``
  (ARUCO_MIP_36h12 ids 12 and 36, as vision_landing prints them), printed ``side_m`` wide on
  white paper, at a random place and rotation;
* the **camera** is the real DJI Mini SE calibration (1280 x 720, with its lens
  distortion), at ``alt_m`` above the ground, a random heading, tilted up to
  ``max_tilt_deg`` (perspective), with the pad somewhere in the frame;
* the **sensor** adds a Gaussian blur, a short motion blur, low light (a gain down to a
  quarter and a gamma), noise and JPEG compression.

Each sample keeps the truth: the pad's offset from the point under the camera, east and
north, which :func:`skyquery.fleet.aruco.detect_marker` must recover.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np

from skyquery.fleet.aruco import MarkerSpec
from skyquery.geo.camera import Camera, Intrinsics, Pose

_A_IDX_TO_CONT = np.array([[1.0, 0.0, 0.5], [0.0, 1.0, 0.5], [0.0, 0.0, 1.0]])
_B_CONT_TO_IDX = np.array([[1.0, 0.0, -0.5], [0.0, 1.0, -0.5], [0.0, 0.0, 1.0]])

#: The real ground images and their metres per pixel: the Toledo photos and the Aukerman
#: orthomosaic as the data README gives them; the two real pad frames (23 m at 720p and
#: 32 m at 1080p, saved at about 2312 px wide) from the DJI Mini SE's calibrated focal
#: length (1010 px at 1280 wide): altitude / focal length in that image's pixels.
GROUNDS = (
    ("imagery/toledo_photos/DJI_0083.JPG", 0.085),
    ("imagery/toledo_photos/DJI_0104.JPG", 0.085),
    ("imagery/aukerman_orthomosaic.png", 0.45),
    ("telemetry/aruco_landing/media/23m-720p.png", 23.0 / (1010.0 * 2312 / 1280)),
    ("telemetry/aruco_landing/media/32m-1080p.png", 32.0 / (1010.0 * 2314 / 1280)),
)
#: The printed markers: file, dictionary, id.
MARKERS = (
    ("telemetry/aruco_landing/markers/aruco_mip_36h12_00012.png", 12),
    ("telemetry/aruco_landing/markers/aruco_mip_36h12_00036.png", 36),
)
CALIBRATION = "telemetry/aruco_landing/calibration/dji-mini-se-1280x720.yml"


@dataclass(frozen=True)
class RigParams:
    """What the rig varies; each sample draws uniformly within these ranges."""

    side_m: float = 0.5
    max_tilt_deg: float = 8.0
    blur_sigma_px: tuple[float, float] = (0.3, 1.2)
    motion_px: tuple[int, int] = (1, 4)
    gain: tuple[float, float] = (0.25, 1.0)
    noise_sigma_dn: tuple[float, float] = (2.0, 6.0)
    jpeg_quality: tuple[int, int] = (70, 92)


@dataclass(frozen=True)
class RigSample:
    """One composed frame and its truth."""

    image_bgr: np.ndarray
    camera: Camera
    alt_m: float
    spec: MarkerSpec
    true_east_m: float
    true_north_m: float


class Rig:
    """Composes real-imagery frames of a printed marker (see the module docstring)."""

    def __init__(self, shared_data: Path, params: RigParams | None = None) -> None:
        self.params = params or RigParams()
        self.intrinsics = Intrinsics.from_opencv_yaml(shared_data / CALIBRATION)
        self._ideal = Intrinsics(
            self.intrinsics.width_px, self.intrinsics.height_px, self.intrinsics.K
        )
        self._grounds = [_load_ground(shared_data / f, g) for f, g in GROUNDS]
        self._markers = [
            (
                _printed(shared_data / f),
                MarkerSpec(cv2.aruco.DICT_ARUCO_MIP_36H12, i, self.params.side_m),
            )
            for f, i in MARKERS
        ]
        self._map = _distortion_map(self.intrinsics)

    def sample(self, alt_m: float, rng: np.random.Generator) -> RigSample:
        """One frame from ``alt_m`` with a random ground, marker, pose and sensor."""
        p = self.params
        ground, gsd_m = self._grounds[int(rng.integers(len(self._grounds)))]
        printed, spec = self._markers[int(rng.integers(len(self._markers)))]
        W, H = self.intrinsics.width_px, self.intrinsics.height_px
        tilt = math.radians(p.max_tilt_deg)
        pose = Pose(
            0.0,
            0.0,
            alt_m,
            rng.uniform(-math.pi, math.pi),
            rng.uniform(-tilt, tilt),
            rng.uniform(-tilt, tilt),
        )
        cam = Camera(self._ideal, pose)
        # The pad anywhere in the middle 70 % of the frame, and whole.
        u, v = rng.uniform(0.15, 0.85) * W, rng.uniform(0.15, 0.85) * H
        pad = cam.pixel_to_ground([[u, v]])[0]
        # Where the ground image lies: a random part of it under the camera.
        gh, gw = ground.shape[:2]
        half_w, half_h = gw * gsd_m / 2, gh * gsd_m / 2
        fp = cam.footprint(samples_per_side=2).bounds
        span = max(fp[2] - fp[0], fp[3] - fp[1]) / 2
        ox = rng.uniform(-max(half_w - span, 0.0), max(half_w - span, 0.0))
        oy = rng.uniform(-max(half_h - span, 0.0), max(half_h - span, 0.0))
        A_ground = np.array(
            [[gsd_m, 0.0, ox - half_w], [0.0, -gsd_m, oy + half_h], [0.0, 0.0, 1.0]]
        )
        H_w2i = cam.H_world_to_img()
        img = cv2.warpPerspective(
            ground,
            _B_CONT_TO_IDX @ H_w2i @ A_ground @ _A_IDX_TO_CONT,
            (W, H),
            flags=cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_REFLECT,
        )
        # The printed sheet: marker plus its white margin, rotated about the pad's centre.
        # Pre-shrink the sheet to about twice its size in the frame, so that the warp
        # samples it without aliasing.
        sheet_px = p.side_m * (1.0 + 2 * _MARGIN) * self.intrinsics.fx / alt_m
        n = int(min(max(round(2 * sheet_px), 24), printed.shape[0]))
        printed = cv2.resize(printed, (n, n), interpolation=cv2.INTER_AREA)
        inner = n / (1.0 + 2 * _MARGIN)
        m_per_px = p.side_m / inner
        a = rng.uniform(-math.pi, math.pi)
        ca, sa = math.cos(a), math.sin(a)
        R = np.array([[ca, -sa, pad[0]], [sa, ca, pad[1]], [0.0, 0.0, 1.0]])
        A_sheet = R @ np.array(
            [
                [m_per_px, 0.0, -n * m_per_px / 2],
                [0.0, -m_per_px, n * m_per_px / 2],
                [0.0, 0.0, 1.0],
            ]
        )
        M = _B_CONT_TO_IDX @ H_w2i @ A_sheet @ _A_IDX_TO_CONT
        sheet = cv2.warpPerspective(printed, M, (W, H), flags=cv2.INTER_LINEAR)
        alpha = cv2.warpPerspective(
            np.full(printed.shape[:2], 255, np.uint8), M, (W, H), flags=cv2.INTER_LINEAR
        )
        af = alpha.astype(np.float32)[..., None] / 255.0
        shade = rng.uniform(0.8, 1.0)  # the sheet in the light the ground is in
        comp = img.astype(np.float32) * (1 - af) + sheet.astype(np.float32)[..., None] * shade * af
        comp = cv2.remap(
            comp, self._map[0], self._map[1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT
        )
        out = _sensor(comp, rng, p)
        real = Camera(self.intrinsics, pose)
        return RigSample(out, real, alt_m, spec, float(pad[0]), float(pad[1]))


#: The white margin of a printed marker, as a fraction of the marker's side.
_MARGIN = 0.15


def _printed(path: Path) -> np.ndarray:
    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise FileNotFoundError(path)
    small = cv2.resize(img, (400, 400), interpolation=cv2.INTER_AREA)
    m = round(400 * _MARGIN)
    # Printed paper is not pure white nor the toner pure black.
    sheet = cv2.copyMakeBorder(small, m, m, m, m, cv2.BORDER_CONSTANT, value=255)
    return np.asarray(25 + sheet.astype(np.float32) * (215.0 / 255.0), dtype=np.uint8)


def _load_ground(path: Path, gsd_m: float) -> tuple[np.ndarray, float]:
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise FileNotFoundError(path)
    s = min(1.0, 2400.0 / max(img.shape[:2]))
    if s < 1.0:
        img = cv2.resize(img, None, fx=s, fy=s, interpolation=cv2.INTER_AREA)
    return img, gsd_m / s


@lru_cache(maxsize=2)
def _distortion_map(intr: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """For each observed (distorted) pixel, where it lies in the ideal pinhole image."""
    W, H = intr.width_px, intr.height_px
    uu, vv = np.meshgrid(np.arange(W) + 0.5, np.arange(H) + 0.5)
    n = intr.pixel_to_normalized(np.column_stack([uu.ravel(), vv.ravel()]))
    u = intr.fx * n[:, 0] + intr.K[0, 1] * n[:, 1] + intr.cx - 0.5
    v = intr.fy * n[:, 1] + intr.cy - 0.5
    return u.reshape(H, W).astype(np.float32), v.reshape(H, W).astype(np.float32)


def _sensor(img: np.ndarray, rng: np.random.Generator, p: RigParams) -> np.ndarray:
    out = cv2.GaussianBlur(img, (0, 0), rng.uniform(*p.blur_sigma_px))
    k = int(rng.integers(p.motion_px[0], p.motion_px[1] + 1))
    if k > 1:
        kernel = np.zeros((k, k), np.float32)
        kernel[k // 2, :] = 1.0 / k
        rot = cv2.getRotationMatrix2D((k / 2 - 0.5, k / 2 - 0.5), rng.uniform(0, 180), 1.0)
        kernel = cv2.warpAffine(kernel, rot, (k, k))
        out = cv2.filter2D(out, -1, kernel / max(float(kernel.sum()), 1e-6))
    gain = rng.uniform(*p.gain)
    out = 255.0 * (np.clip(out, 0, 255) / 255.0 * gain) ** rng.uniform(1.0, 1.3)
    out = out + np.float32(rng.uniform(*p.noise_sigma_dn)) * rng.standard_normal(
        out.shape, dtype=np.float32
    )
    u8 = np.clip(out + 0.5, 0, 255).astype(np.uint8)
    q = int(rng.integers(p.jpeg_quality[0], p.jpeg_quality[1] + 1))
    _, buf = cv2.imencode(".jpg", u8, [cv2.IMWRITE_JPEG_QUALITY, q])
    return np.asarray(cv2.imdecode(buf, cv2.IMREAD_COLOR), dtype=np.uint8)
