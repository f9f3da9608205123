"""SIFT keypoints of a frame at the processing scale, and the frame's preprocessing."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from skyquery.arrays import FloatArray, Image
from skyquery.errors import VideoError


@dataclass(frozen=True)
class Keypoints:
    """Keypoints of one frame: positions (N, 2) in processing-scale pixels (continuous
    convention, so pixel centres are at ``+0.5``) and SIFT descriptors (N, 128) float32."""

    xy_px: FloatArray
    desc: npt.NDArray[np.float32]

    def __len__(self) -> int:
        return len(self.xy_px)

    def inside(self, width_px: int, height_px: int, margin_px: float) -> Keypoints:
        """The keypoints at least ``margin_px`` from the image border.

        Keypoints on the border itself respond to the image's edge, not to the ground,
        and slide along it as the camera moves; they must never become landmarks.
        """
        x, y = self.xy_px[:, 0], self.xy_px[:, 1]
        m = (x >= margin_px) & (x <= width_px - margin_px)
        m &= (y >= margin_px) & (y <= height_px - margin_px)
        return Keypoints(self.xy_px[m], self.desc[m])


def prepare(image: Image, scale: float) -> Image:
    """A grayscale copy of an RGB/BGR or gray frame, resized by ``scale``."""
    img = np.asarray(image)
    if img.dtype != np.uint8 or img.ndim not in (2, 3) or img.size == 0:
        raise VideoError(
            f"expected a uint8 image of shape (H, W) or (H, W, 3), got {img.dtype} {img.shape}"
        )
    gray = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY) if img.ndim == 3 else img
    if scale != 1.0:
        w = max(round(gray.shape[1] * scale), 8)
        h = max(round(gray.shape[0] * scale), 8)
        if _halvings(gray.shape[0], gray.shape[1], h, w):
            # INTER_LINEAR to exactly half the size averages 2 x 2 blocks: INTER_AREA's
            # result (to 1 DN of rounding) at a third of its cost in OpenCV.
            while gray.shape[:2] != (h, w):
                half = (gray.shape[1] // 2, gray.shape[0] // 2)
                gray = cv2.resize(gray, half, interpolation=cv2.INTER_LINEAR)
        else:
            gray = cv2.resize(gray, (w, h), interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(gray)


def _halvings(h0: int, w0: int, h: int, w: int) -> bool:
    """Whether exact halvings of an ``h0 x w0`` image reach ``h x w`` (at least one)."""
    if h0 <= h:
        return False
    while h0 > h and h0 % 2 == 0 and w0 % 2 == 0:
        h0, w0 = h0 // 2, w0 // 2
    return (h0, w0) == (h, w)


def gray_std(gray: Image) -> float:
    """Standard deviation of the gray levels (OpenCV: a tenth of NumPy's time)."""
    _, sd = cv2.meanStdDev(gray)
    return float(sd[0, 0])


def sharpness(gray: Image) -> float:
    """Variance of the Laplacian: near 0 for blurred or textureless frames."""
    return float(cv2.Laplacian(gray, cv2.CV_32F).var())


class SiftExtractor:
    """OpenCV SIFT keeping at most ``n_features`` keypoints per frame."""

    def __init__(self, n_features: int) -> None:
        self._sift = cv2.SIFT_create(nfeatures=int(n_features))  # type: ignore[attr-defined]

    def __call__(self, gray: Image) -> Keypoints:
        """Detect and describe."""
        kp, desc = self._sift.detectAndCompute(gray, None)
        if not kp or desc is None:
            return Keypoints(np.zeros((0, 2)), np.zeros((0, 128), dtype=np.float32))
        # OpenCV keypoints sit on integer pixel centres; the continuous convention adds 0.5.
        pts = cv2.KeyPoint_convert(kp)  # type: ignore[attr-defined]
        xy = np.asarray(pts, dtype=np.float64) + 0.5
        return Keypoints(xy, np.asarray(desc, dtype=np.float32))
