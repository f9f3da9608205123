"""Procedural texture: seeded, position-hashed noise and the per-material basemap look.

Every value here is a pure function of ``(seed, global pixel position)``, so two tiles that
overlap, or the same tile rendered twice, agree to the bit. That is what lets the basemap be
generated lazily, tile by tile, in any order.

The look is built for feature matching at drone resolution (3-5 cm/px): multi-octave value
noise gives blob-like structure from a few pixels to metres (what SIFT's difference-of-Gaussian
detector responds to), per-pixel grain gives asphalt and grass their texture, and thresholded
low-frequency noise gives patches and worn paint. Flat colours or white noise would give
SIFT nothing stable to match.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from skyquery.arrays import Float32Array

_M1 = np.uint32(0x9E3779B1)
_M2 = np.uint32(0x85EBCA77)
_M3 = np.uint32(0xC2B2AE3D)


def hash2(ix: npt.ArrayLike, iy: npt.ArrayLike, salt: int) -> npt.NDArray[np.uint32]:
    """A well-mixed 32-bit hash of integer lattice coordinates and a salt (vectorised).

    ``ix`` and ``iy`` broadcast against each other; they may be negative.
    """
    # At least 1-d: NumPy warns on overflow for scalars but wraps silently for arrays,
    # and wrapping is what the hash wants.
    x = np.atleast_1d(np.asarray(ix, dtype=np.int64)).astype(np.uint32)
    y = np.atleast_1d(np.asarray(iy, dtype=np.int64)).astype(np.uint32)
    s = np.array([salt & 0xFFFFFFFF], dtype=np.uint32)
    h = x * _M1 ^ (y + s) * _M2
    h = h ^ (h >> np.uint32(15))
    h = h * _M3
    h = h ^ (h >> np.uint32(13))
    h = h * _M1
    h = h ^ (h >> np.uint32(16))
    return np.asarray(h, dtype=np.uint32)


def hash_unit(ix: npt.ArrayLike, iy: npt.ArrayLike, salt: int) -> Float32Array:
    """:func:`hash2` scaled to floats in ``[0, 1)``."""
    return (hash2(ix, iy, salt) >> np.uint32(8)).astype(np.float32) * np.float32(1.0 / (1 << 24))


def _smooth(t: Float32Array) -> Float32Array:
    return t * t * (3.0 - 2.0 * t)


def value_noise(
    col0: int, row0: int, width: int, height: int, cell_px: int, salt: int
) -> Float32Array:
    """Smooth value noise in ``[0, 1)`` on a pixel window of the global raster.

    The lattice has one random value every ``cell_px`` pixels in global pixel
    coordinates, so windows that overlap agree exactly. Interpolation is
    separable (first along rows of the small lattice, then down the columns),
    so the cost is one multiply-add pass per pixel.

    Parameters
    ----------
    col0, row0 : int
        Global pixel index of the window's top-left pixel.
    width, height : int
        Window size in pixels.
    cell_px : int
        Lattice spacing in pixels (the noise's feature size).
    salt : int
        Seed of this noise layer.
    """
    c = np.arange(col0, col0 + width, dtype=np.int64)
    r = np.arange(row0, row0 + height, dtype=np.int64)
    ic = np.floor_divide(c, cell_px)
    ir = np.floor_divide(r, cell_px)
    fc = _smooth(((c - ic * cell_px).astype(np.float32) + 0.5) / np.float32(cell_px))
    fr = _smooth(((r - ir * cell_px).astype(np.float32) + 0.5) / np.float32(cell_px))
    lc = np.arange(ic[0], ic[-1] + 2)
    lr = np.arange(ir[0], ir[-1] + 2)
    lattice = hash_unit(lc[None, :], lr[:, None], salt)
    jc = ic - ic[0]
    jr = ir - ir[0]
    along = lattice[:, jc] * (1.0 - fc)[None, :] + lattice[:, jc + 1] * fc[None, :]
    out = along[jr, :] * (1.0 - fr)[:, None] + along[jr + 1, :] * fr[:, None]
    return np.asarray(out, dtype=np.float32)


def fbm(
    col0: int,
    row0: int,
    width: int,
    height: int,
    cells_px: tuple[int, ...],
    salt: int,
    gain: float = 0.6,
) -> Float32Array:
    """Fractal (multi-octave) value noise, centred on 0 and roughly in ``[-0.5, 0.5]``.

    ``cells_px`` lists the octaves' lattice spacings, coarsest first; each finer
    octave has ``gain`` times the amplitude of the one before.
    """
    out = np.zeros((height, width), dtype=np.float32)
    amp, total = 1.0, 0.0
    for k, cell in enumerate(cells_px):
        out += np.float32(amp) * (
            value_noise(col0, row0, width, height, cell, salt + 7919 * k) - 0.5
        )
        total += amp
        amp *= gain
    out /= np.float32(total)
    return out


def grain(col0: int, row0: int, width: int, height: int, salt: int) -> Float32Array:
    """Per-pixel hashed grain in ``[-0.5, 0.5)`` (deterministic white noise by position)."""
    c = np.arange(col0, col0 + width, dtype=np.int64)
    r = np.arange(row0, row0 + height, dtype=np.int64)
    return hash_unit(c[None, :], r[:, None], salt) - np.float32(0.5)


#: Base colours (RGB, 0-255) per material; the order is the label value.
MATERIALS: tuple[tuple[str, tuple[int, int, int]], ...] = (
    ("grass", (78, 112, 52)),
    ("sidewalk", (170, 166, 158)),
    ("road", (78, 79, 82)),
    ("lot", (96, 96, 98)),
    ("cycle", (150, 62, 52)),
    ("roof", (120, 100, 90)),
    ("tree", (46, 82, 38)),
    ("kerb", (196, 192, 184)),
    ("pad", (60, 60, 64)),
)
MATERIAL_ID: dict[str, int] = {name: i for i, (name, _) in enumerate(MATERIALS)}
_BASE = np.array([rgb for _, rgb in MATERIALS], dtype=np.float32)

# Per material: (amplitude of the coarse fbm, amplitude of the fine fbm, amplitude of the
# per-pixel grain), as fractions of brightness. Grass is the busiest, painted lanes the calmest.
_AMP = np.array(
    [
        (0.35, 0.55, 0.35),  # grass: clumps and blades
        (0.10, 0.18, 0.16),  # sidewalk: concrete
        (0.16, 0.22, 0.32),  # road: asphalt aggregate
        (0.14, 0.20, 0.30),  # lot
        (0.10, 0.14, 0.14),  # cycle lane: coloured asphalt
        (0.12, 0.16, 0.10),  # roof
        (0.45, 0.60, 0.25),  # tree canopy
        (0.05, 0.10, 0.10),  # kerb
        (0.05, 0.08, 0.10),  # landing pad
    ],
    dtype=np.float32,
)


def shade_materials(
    labels: npt.NDArray[np.uint8],
    tint: Float32Array,
    col0: int,
    row0: int,
    seed: int,
) -> npt.NDArray[np.float32]:
    """Colour a label map: base colour x (1 + noise), with per-material noise amplitudes.

    Parameters
    ----------
    labels : (H, W) uint8
        Material ids (:data:`MATERIAL_ID`).
    tint : (H, W) float32
        A per-pixel brightness factor from the vector layers (roof variation, tree
        shading); 1 where there is none.
    col0, row0 : int
        Global pixel index of the window's top-left pixel.
    seed : int
        The world's seed.

    Returns
    -------
    (H, W, 3) float32
        RGB in 0-255 (not clipped).
    """
    h, w = labels.shape
    coarse = fbm(col0, row0, w, h, (256, 96, 40), seed * 31 + 1)
    fine = fbm(col0, row0, w, h, (16, 7, 3), seed * 31 + 2, gain=0.7)
    g = grain(col0, row0, w, h, seed * 31 + 3)
    amp = _AMP[labels]
    factor = 1.0 + amp[..., 0] * coarse + amp[..., 1] * fine + amp[..., 2] * g
    # Asphalt patches and repairs: large, sharp-edged darker regions where a coarse noise
    # crosses a threshold (real roads are a quilt of resurfacing).
    patch = value_noise(col0, row0, w, h, 128, seed * 31 + 4)
    paved = (labels == MATERIAL_ID["road"]) | (labels == MATERIAL_ID["lot"])
    factor = np.where(paved & (patch > 0.78), factor * 0.82, factor)
    # Grass: a hue shift between greener and drier clumps, not only brightness.
    dry = np.clip(coarse * 2.0 + 0.5, 0.0, 1.0)
    rgb = _BASE[labels] * (factor * tint)[..., None]
    is_grass = labels == MATERIAL_ID["grass"]
    rgb[..., 0] += np.where(is_grass, 30.0 * dry, 0.0).astype(np.float32)
    rgb[..., 1] += np.where(is_grass, 12.0 * dry, 0.0).astype(np.float32)
    return rgb


def paint_wear(col0: int, row0: int, width: int, height: int, seed: int) -> Float32Array:
    """Paint opacity in ``[0, 1]`` for markings: mostly intact, worn in blotches and grain."""
    worn = fbm(col0, row0, width, height, (48, 12, 4), seed * 31 + 5)
    g = grain(col0, row0, width, height, seed * 31 + 6)
    return np.clip(0.92 - np.maximum(worn - 0.12, 0.0) * 3.0 + 0.15 * g, 0.15, 1.0)
