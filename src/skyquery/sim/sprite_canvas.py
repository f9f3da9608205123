"""The canvas a sprite is drawn on, its shading and shadows, and the layers it is cached as.

A sprite lives in its object's frame: ``a`` metres along the heading (the front is +a) and
``b`` metres to the left. Canvas column ``i`` and row ``j`` (continuous, pixel centres at
``+0.5``) sit at ``a = a0 + i * m_per_px`` and ``b = b0 - j * m_per_px``, so the canvas shows
the object with its front to the right and its left side up. The canvas reaches past the
footprint on the side the shadow falls, as far as the shadow can reach.

A finished sprite is two layers that composite with one multiply-add,
``out = below * keep + premul``: ``premul`` is the colour times its coverage, and ``keep``
is what remains of the ground below, ``(1 - alpha)`` times the shadow's darkening.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from skyquery.arrays import Float32Array
from skyquery.sim.world import SHADOW_DIR_M

#: Share of the sky's light in a flat surface's light in full sun (the rest is the sun's).
SKY_SHARE = 0.4
#: A cast shadow keeps this share of the ground's brightness (the sky light remains).
SHADOW_KEEP = 0.5
#: Penumbra and drone-camera softness of cast shadows, metres (Gaussian sigma).
_SHADOW_SOFT_M = 0.04
#: The raster cast shadows are computed on at most (finer sprites upsample it).
_SHADOW_M_PER_PX = 0.02
#: Reach (Gaussian sigma, metres) of the contact shadow under a car's body.
_CONTACT_M = 0.18


def sun_local(heading_rad: float) -> tuple[float, float]:
    """The shadow's offset per metre of height, in an object's (along, left) frame."""
    dx, dy = SHADOW_DIR_M
    c, s = math.cos(heading_rad), math.sin(heading_rad)
    return dx * c + dy * s, -dx * s + dy * c


#: Rows and columns of a canvas.
Window = tuple[slice, slice]


@dataclass(frozen=True)
class Canvas:
    """A raster in an object's frame (see the module docstring for the convention)."""

    a0_m: float
    b0_m: float
    m_per_px: float
    width_px: int
    height_px: int

    @classmethod
    def around(
        cls,
        half_l_m: float,
        half_w_m: float,
        height_m: float,
        heading_rad: float,
        m_per_px: float,
        shadows: bool,
    ) -> Canvas:
        """A canvas holding a footprint of half sizes ``half_l_m`` x ``half_w_m`` and its shadow."""
        da, db = sun_local(heading_rad) if shadows else (0.0, 0.0)
        reach = height_m if shadows else 0.0
        margin = 2.5 * _CONTACT_M if shadows else 0.0
        margin += 2 * m_per_px
        a_lo = min(-half_l_m, -half_l_m + reach * da) - margin
        a_hi = max(half_l_m, half_l_m + reach * da) + margin
        b_lo = min(-half_w_m, -half_w_m + reach * db) - margin
        b_hi = max(half_w_m, half_w_m + reach * db) + margin
        w = math.ceil((a_hi - a_lo) / m_per_px)
        h = math.ceil((b_hi - b_lo) / m_per_px)
        return cls(a_lo, b_hi, m_per_px, w, h)

    def window(self, half_l_m: float, half_w_m: float) -> Window:
        """The rows and columns that hold ``|a| <= half_l_m``, ``|b| <= half_w_m`` (+2 px)."""
        return self.window_box(-half_l_m, half_l_m, -half_w_m, half_w_m)

    def window_box(self, a_lo: float, a_hi: float, b_lo: float, b_hi: float) -> Window:
        """The rows and columns that hold a box of the object's frame, 2 px wider each side."""
        r = self.m_per_px
        c0 = max(math.floor((a_lo - self.a0_m) / r) - 2, 0)
        c1 = min(math.ceil((a_hi - self.a0_m) / r) + 2, self.width_px)
        r0 = max(math.floor((self.b0_m - b_hi) / r) - 2, 0)
        r1 = min(math.ceil((self.b0_m - b_lo) / r) + 2, self.height_px)
        return slice(r0, max(r1, r0)), slice(c0, max(c1, c0))

    def coords(self, win: Window | None = None) -> tuple[Float32Array, Float32Array]:
        """``(a, b)`` in metres at each pixel centre of the canvas or of a window of it."""
        rows, cols = win if win is not None else (slice(0, self.height_px), slice(0, self.width_px))
        r = self.m_per_px
        a = self.a0_m + (np.arange(cols.start, cols.stop) + 0.5) * r
        b = self.b0_m - (np.arange(rows.start, rows.stop) + 0.5) * r
        aa, bb = np.meshgrid(a.astype(np.float32), b.astype(np.float32))
        return aa, bb

    def to_px(self, a_m: float, b_m: float) -> tuple[float, float]:
        """Continuous canvas pixel coordinates of a point of the object's frame."""
        return (a_m - self.a0_m) / self.m_per_px, (self.b0_m - b_m) / self.m_per_px


@dataclass(frozen=True)
class SpriteLayers:
    """A pre-rendered sprite: its composite layers and where its canvas lies.

    Parameters
    ----------
    canvas : Canvas
        The raster's place in the object's frame.
    layers : (H, W, 4) uint8
        ``premul`` red, green, blue (colour times coverage) and ``keep`` (x 255).
    alpha : (H, W) uint8
        The object's own coverage (x 255), without its shadow.
    """

    canvas: Canvas
    layers: npt.NDArray[np.uint8]
    alpha: npt.NDArray[np.uint8]

    @property
    def nbytes(self) -> int:
        """Memory held by the sprite's rasters."""
        return int(self.layers.nbytes + self.alpha.nbytes)


def _blur(x: Float32Array, sigma_px: float) -> Float32Array:
    if sigma_px < 0.3:
        return x
    return np.asarray(cv2.GaussianBlur(x, (0, 0), sigma_px), dtype=np.float32)


def shade(
    m_per_px: float, z_m: Float32Array, heading_rad: float
) -> tuple[Float32Array, Float32Array, Float32Array]:
    """Light from a height field: ``(light, specular, n_z)`` per pixel.

    ``light`` is 1 on flat ground in full sun, more on faces turned to the sun and less on
    faces turned away; ``specular`` is a Blinn-Phong highlight for a camera looking
    straight down; ``n_z`` is the normal's vertical part (1 flat, 0 a vertical wall).
    """
    r = m_per_px
    z = _blur(z_m.astype(np.float32), 0.03 / r)
    dz_drow, dz_dcol = np.gradient(z, r)
    # Rows run towards -b, so dz/db = -dz/drow.
    nx, ny = -dz_dcol, dz_drow
    inv = 1.0 / np.sqrt(nx * nx + ny * ny + 1.0)
    da, db = sun_local(heading_rad)
    s = np.array([-da, -db, 1.0])
    s /= np.linalg.norm(s)
    ndots = (nx * s[0] + ny * s[1] + s[2]) * inv
    light = SKY_SHARE + (1.0 - SKY_SHARE) * np.clip(ndots, 0.0, None) / s[2]
    h = s + np.array([0.0, 0.0, 1.0])
    h /= np.linalg.norm(h)
    ndoth = np.clip((nx * h[0] + ny * h[1] + h[2]) * inv, 0.0, 1.0)
    spec = ndoth**60
    return (
        np.asarray(light, dtype=np.float32),
        np.asarray(spec, dtype=np.float32),
        np.asarray(inv, dtype=np.float32),
    )


def cast_shadow(cv: Canvas, z_m: Float32Array, heading_rad: float) -> Float32Array:
    """Where the sun is hidden by the height field, 0 (lit) to 1 (shadow), on every pixel.

    From each pixel, a ray towards the sun rises one metre per ``|SHADOW_DIR_M|`` metres
    across; the pixel is in shadow where the field is above the ray somewhere along it. The
    field is shifted by each step of the ray (at most 1.5 px apart) and compared, so the
    same pass gives the shadow on the ground and the object's shadow on itself.
    """
    r = cv.m_per_px
    z = z_m.astype(np.float32)
    f = math.floor(_SHADOW_M_PER_PX / r)
    if f >= 2 and min(z.shape) >= 4 * f:
        # Soft shadows need no finer raster than this; march on a coarser one.
        small = np.asarray(
            cv2.resize(z, (z.shape[1] // f, z.shape[0] // f), interpolation=cv2.INTER_AREA),
            dtype=np.float32,
        )
        coarse = Canvas(
            cv.a0_m, cv.b0_m, r * z.shape[1] / small.shape[1], small.shape[1], small.shape[0]
        )
        s = cast_shadow(coarse, small, heading_rad)
        return np.asarray(
            cv2.resize(s, (z.shape[1], z.shape[0]), interpolation=cv2.INTER_LINEAR),
            dtype=np.float32,
        )
    da, db = sun_local(heading_rad)
    step_px = math.hypot(da, db) / r  # pixels of shift per metre of rise
    top = float(z.max())
    if top <= 0 or step_px <= 0:
        return np.zeros_like(z)
    n = min(max(math.ceil(top * step_px / 1.5), 1), 48)
    dt = top / n
    size = (cv.width_px, cv.height_px)
    out = np.zeros_like(z)
    for k in range(1, n + 1):
        t = k * dt
        # Sample the field at p - t * d: columns shift by -t*da/r, rows by +t*db/r.
        M = np.array([[1.0, 0.0, -t * da / r], [0.0, 1.0, t * db / r]])
        zs = cv2.warpAffine(
            z, M, size, flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderValue=0.0
        )
        np.maximum(out, np.clip((zs - z - t) / 0.03, 0.0, 1.0), out=out)
    return _blur(out, _SHADOW_SOFT_M / r)


def finish(
    cv: Canvas,
    colour: Float32Array,
    alpha: Float32Array,
    shadow: Float32Array,
    shadows: bool,
    contact: float = 0.0,
) -> SpriteLayers:
    """Pack a drawn sprite into its composite layers.

    Parameters
    ----------
    colour : (H, W, 3) float32
        The object's colour, 0-255.
    alpha : (H, W) float32
        Its coverage, 0-1.
    shadow : (H, W) float32
        The cast shadow on the ground, 0-1 (used where the object does not cover).
    shadows : bool
        False leaves the ground untouched outside the object.
    contact : float
        Strength of the soft contact shadow around the object's outline (cars: a body
        close to the ground; 0 for people).
    """
    keep = 1.0 - alpha
    if shadows:
        ground = 1.0 - (1.0 - SHADOW_KEEP) * shadow
        if contact > 0:
            ground *= 1.0 - contact * _blur(alpha, _CONTACT_M / cv.m_per_px)
        keep = keep * ground
    premul = np.clip(colour, 0.0, 255.0) * alpha[..., None]
    layers = np.empty((cv.height_px, cv.width_px, 4), dtype=np.uint8)
    layers[..., :3] = np.clip(premul + 0.5, 0, 255)
    layers[..., 3] = np.clip(keep * 255.0 + 0.5, 0, 255)
    a8 = np.clip(alpha * 255.0 + 0.5, 0, 255).astype(np.uint8)
    # Crop to what the sprite changes, so that each frame warps and blends less.
    used = (layers[..., 3] < 255) | (a8 > 0)
    rows, cols = np.flatnonzero(used.any(axis=1)), np.flatnonzero(used.any(axis=0))
    if not len(rows):
        rows = cols = np.zeros(1, dtype=np.intp)
    j0, j1, i0, i1 = int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1
    r = cv.m_per_px
    crop = Canvas(cv.a0_m + i0 * r, cv.b0_m - j0 * r, r, i1 - i0, j1 - j0)
    return SpriteLayers(
        crop,
        np.ascontiguousarray(layers[j0:j1, i0:i1]),
        np.ascontiguousarray(a8[j0:j1, i0:i1]),
    )
