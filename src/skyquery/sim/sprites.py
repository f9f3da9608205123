"""Object sprites: cars, pedestrians and cyclists drawn once, cached, and composited per frame.

Each object's look is a pure function of the world's seed and its object id (its car model,
paint jitter, clothes), of its size, colour and heading, and, for people, of a motion phase
that follows the distance they have moved along their heading (a walker's gait cycle per
1.4 m, a cyclist's crank turn per 4.5 m). So a car parked for an hour looks the same in every
frame and every flight over the same world, and a walker's legs move with their speed.

Sprites are pre-rendered in the object's frame (:mod:`skyquery.sim.sprite_car`,
:mod:`skyquery.sim.sprite_people`) at a resolution of 1 cm x 2^k, the coarsest that is still
at least as fine as the camera's ground sample distance, and kept in a byte-bounded LRU
cache. Per frame, each visible sprite is warped into the image with one affine (or, for a
tilted camera, perspective) warp of its bounding box and composited with one multiply-add
(:class:`skyquery.sim.sprite_canvas.SpriteLayers`), so the per-frame cost follows the
objects' area in the image, and building a sprite is paid once per object.
"""

from __future__ import annotations

import functools
import math
from collections import OrderedDict
from collections.abc import Callable, Hashable

import cv2
import numpy as np

from skyquery.arrays import Float32Array, FloatArray, Image
from skyquery.errors import ParamError
from skyquery.sim.objects import CLASS_ID, ObjectStates
from skyquery.sim.sprite_canvas import SpriteLayers
from skyquery.sim.sprite_car import CAR_MODELS, car_model_index, car_sprite, paint_variation
from skyquery.sim.sprite_people import cyclist, figure_sprite, walker

#: The finest sprite resolution; a camera finer than this sees sprites upsampled.
FINEST_M_PER_PX = 0.01
_COARSEST_LEVEL = 5
#: Motion phases pre-rendered per walker or cyclist, and the distance of one cycle.
N_PHASES = 8
GAIT_CYCLE_M = 1.4
CRANK_CYCLE_M = 4.5
#: The order classes are drawn in: people over cars.
_DRAW_ORDER = ("car", "cyclist", "pedestrian")

_A_IDX_TO_CONT = np.array([[1.0, 0.0, 0.5], [0.0, 1.0, 0.5], [0.0, 0.0, 1.0]])
_B_CONT_TO_IDX = np.array([[1.0, 0.0, -0.5], [0.0, 1.0, -0.5], [0.0, 0.0, 1.0]])


def sprite_m_per_px(gsd_m: float) -> float:
    """The sprite resolution for a camera's ground sample distance (1 cm x 2^k, k <= 5)."""
    if not (math.isfinite(gsd_m) and gsd_m > 0):
        raise ParamError(f"ground sample distance must be a positive number, got {gsd_m!r}")
    k = math.floor(math.log2(gsd_m / FINEST_M_PER_PX) + 1e-9) if gsd_m > FINEST_M_PER_PX else 0
    return FINEST_M_PER_PX * 2 ** min(k, _COARSEST_LEVEL)


@functools.lru_cache(maxsize=65536)
def appearance_draws(seed: int, object_id: int) -> Float32Array:
    """Eight uniform draws that fix an object's look (model, paint, clothes, phase offset).

    Cached (a generator per call would cost more than compositing a walker); read only.
    """
    rng = np.random.default_rng([seed & 0xFFFFFFFF, object_id & 0xFFFFFFFFFFFF, 0x5F1E])
    u = rng.uniform(size=8).astype(np.float32)
    u.flags.writeable = False
    return u


def car_model_of(seed: int, object_id: int, length_m: float) -> str:
    """The body style a car is drawn as (see :data:`skyquery.sim.sprite_car.CAR_MODELS`)."""
    u = appearance_draws(seed, object_id)
    return CAR_MODELS[car_model_index(float(u[0]), length_m)].name


def motion_phase(
    seed: int, object_id: int, x_m: float, y_m: float, heading_rad: float, cycle_m: float
) -> int:
    """Which of :data:`N_PHASES` poses an object moving along its heading is in.

    The phase is the distance along the heading over one cycle, from a per-object offset,
    so it advances with the distance walked or ridden and stands still with the object.
    """
    along = x_m * math.cos(heading_rad) + y_m * math.sin(heading_rad)
    off = float(appearance_draws(seed, object_id)[7])
    return math.floor((along / cycle_m + off) * N_PHASES) % N_PHASES


class SpriteCache:
    """A least-recently-used cache of sprites, bounded by the bytes they hold."""

    def __init__(self, max_bytes: int = 256 * 2**20) -> None:
        if max_bytes < 2**20:
            raise ParamError(f"sprite cache max_bytes must be at least 1 MiB, got {max_bytes!r}")
        self.max_bytes = max_bytes
        self.nbytes = 0
        self.builds = 0
        self._d: OrderedDict[Hashable, SpriteLayers] = OrderedDict()

    def __len__(self) -> int:
        return len(self._d)

    def get(self, key: Hashable, build: Callable[[], SpriteLayers]) -> SpriteLayers:
        """The sprite for ``key``, built by ``build()`` on a miss."""
        sp = self._d.get(key)
        if sp is not None:
            self._d.move_to_end(key)
            return sp
        sp = build()
        self.builds += 1
        self._d[key] = sp
        self.nbytes += sp.nbytes
        while self.nbytes > self.max_bytes and len(self._d) > 1:
            _, old = self._d.popitem(last=False)
            self.nbytes -= old.nbytes
        return sp


class SpriteDrawer:
    """Draws :class:`~skyquery.sim.objects.ObjectStates` into frames as cached sprites.

    Parameters
    ----------
    seed : int
        The world's seed (with the object ids, it fixes every object's look).
    cache : SpriteCache
        Where sprites are kept; a fresh 256 MiB cache by default.

    Examples
    --------
    >>> import numpy as np
    >>> from skyquery.sim.objects import ObjectStates
    >>> cars = ObjectStates(np.array([7]), np.array([0]), np.array([0.0]), np.array([0.0]),
    ...     np.array([0.0]), np.array([4.5]), np.array([1.8]), np.array([1.5]),
    ...     np.array([[200, 30, 30]], np.uint8))
    >>> H = np.array([[25.0, 0, 160], [0, -25.0, 90], [0, 0, 1]])  # 4 cm/px, north up
    >>> img = np.full((180, 320, 3), 90, np.uint8)
    >>> SpriteDrawer(seed=1).draw(img, H, cars, gsd_m=0.04)
    >>> bool(img[90, 160].tolist() != [90, 90, 90])
    True
    """

    def __init__(self, seed: int, cache: SpriteCache | None = None) -> None:
        self.seed = int(seed)
        self.cache = cache or SpriteCache()

    # ----- building ---------------------------------------------------------------------
    def sprite(
        self,
        cls: int,
        object_id: int,
        x_m: float,
        y_m: float,
        heading_rad: float,
        size_m: tuple[float, float, float],
        rgb: tuple[int, int, int],
        m_per_px: float,
        shadows: bool = True,
    ) -> SpriteLayers:
        """One object's sprite (from the cache, or built and cached).

        Parameters
        ----------
        cls, object_id : int
            The object's class code (:data:`skyquery.sim.objects.CLASSES`) and its id.
        x_m, y_m, heading_rad : float
            Its pose; for people the position along the heading picks the motion phase.
        size_m : (float, float, float)
            Length, width and height.
        rgb : (int, int, int)
            Its colour: a car's paint, a person's top.
        m_per_px : float
            The canvas resolution (:func:`sprite_m_per_px`).
        shadows : bool
            Draw the cast and contact shadows.
        """
        L, W, H = size_m
        phase = -1
        if cls == CLASS_ID["pedestrian"]:
            phase = motion_phase(self.seed, object_id, x_m, y_m, heading_rad, GAIT_CYCLE_M)
        elif cls == CLASS_ID["cyclist"]:
            phase = motion_phase(self.seed, object_id, x_m, y_m, heading_rad, CRANK_CYCLE_M)
        key = (
            cls,
            object_id,
            m_per_px,
            round(heading_rad, 3),
            round(L, 3),
            round(W, 3),
            round(H, 3),
            rgb,
            phase,
            shadows,
        )
        return self.cache.get(
            key,
            lambda: self._build(cls, object_id, heading_rad, size_m, rgb, m_per_px, phase, shadows),
        )

    def _build(
        self,
        cls: int,
        object_id: int,
        heading_rad: float,
        size_m: tuple[float, float, float],
        rgb: tuple[int, int, int],
        m_per_px: float,
        phase: int,
        shadows: bool,
    ) -> SpriteLayers:
        L, W, H = size_m
        u = appearance_draws(self.seed, object_id)
        if cls == CLASS_ID["car"]:
            model = CAR_MODELS[car_model_index(float(u[0]), L)]
            paint = paint_variation(rgb, u[1:5])
            return car_sprite(model, L, W, H, paint, heading_rad, m_per_px, shadows)
        # Clothes are muted: the agents' colour, a third of the way to grey.
        shirt = tuple(float(c) * 0.67 + 128.0 * 0.33 for c in rgb)
        s3 = (shirt[0], shirt[1], shirt[2])
        if cls == CLASS_ID["cyclist"]:
            caps = cyclist(L, W, H, s3, u[2:6], phase / N_PHASES)
            return figure_sprite(caps, L / 2, W / 2, H, heading_rad, m_per_px, shadows)
        caps = walker(L, W, H, s3, u[2:6], phase / N_PHASES)
        # The striding legs reach 0.3 m + a shoe ahead of and behind the hips.
        return figure_sprite(caps, max(L / 2, 0.5), W / 2, H, heading_rad, m_per_px, shadows)

    # ----- drawing ----------------------------------------------------------------------
    def draw(
        self,
        img: Image,
        H_world_to_img: FloatArray,
        obj: ObjectStates,
        gsd_m: float,
        shadows: bool = True,
    ) -> None:
        """Composite every object into ``img`` (RGB, modified in place).

        ``H_world_to_img`` maps ground metres to continuous pixel coordinates (pixel centres
        at ``+0.5``); ``gsd_m`` picks the sprites' resolution.
        """
        if not len(obj):
            return
        r = sprite_m_per_px(gsd_m)
        order = np.concatenate(
            [np.flatnonzero(obj.cls == CLASS_ID[c]) for c in _DRAW_ORDER if c in CLASS_ID]
        )
        cols = (obj.object_id, obj.cls, obj.x_m, obj.y_m, obj.heading_rad)
        ids, cls, xs, ys, hs = (c[order].tolist() for c in cols)
        sizes = np.column_stack([obj.length_m, obj.width_m, obj.height_m])[order].tolist()
        rgbs = obj.rgb[order].tolist()
        for k in range(len(order)):
            sp = self.sprite(
                cls[k], ids[k], xs[k], ys[k], hs[k], tuple(sizes[k]), tuple(rgbs[k]), r, shadows
            )
            composite(img, sp, H_world_to_img, xs[k], ys[k], hs[k])


def canvas_to_world(sp: SpriteLayers, x_m: float, y_m: float, heading_rad: float) -> FloatArray:
    """The affine map from a sprite's continuous canvas pixels to world metres."""
    cv = sp.canvas
    c, s = math.cos(heading_rad), math.sin(heading_rad)
    r = cv.m_per_px
    # a = a0 + u r, b = b0 - v r; world = centre + R(heading) (a, b).
    return np.array(
        [
            [r * c, r * s, x_m + cv.a0_m * c - cv.b0_m * s],
            [r * s, -r * c, y_m + cv.a0_m * s + cv.b0_m * c],
            [0.0, 0.0, 1.0],
        ]
    )


def composite(
    img: Image,
    sp: SpriteLayers,
    H_world_to_img: FloatArray,
    x_m: float,
    y_m: float,
    heading_rad: float,
) -> None:
    """Warp one sprite into ``img`` at an object's pose and blend it (``below * keep + premul``)."""
    cv = sp.canvas
    G = H_world_to_img @ canvas_to_world(sp, x_m, y_m, heading_rad)
    w, h = cv.width_px, cv.height_px
    q = np.array([[0.0, 0.0, 1.0], [w, 0.0, 1.0], [w, h, 1.0], [0.0, h, 1.0]]) @ G.T
    if np.any(q[:, 2] <= 0):
        return
    q = q[:, :2] / q[:, 2:3]
    H0, W0 = img.shape[:2]
    x0, y0 = (int(v) for v in np.floor(q.min(axis=0)))
    x1, y1 = (int(v) + 1 for v in np.ceil(q.max(axis=0)))
    x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, W0), min(y1, H0)
    if x0 >= x1 or y0 >= y1:
        return
    T = np.array([[1.0, 0.0, -x0], [0.0, 1.0, -y0], [0.0, 0.0, 1.0]])
    M = _B_CONT_TO_IDX @ T @ G @ _A_IDX_TO_CONT
    size = (x1 - x0, y1 - y0)
    border = (0, 0, 0, 255)
    if abs(M[2, 0]) < 1e-12 and abs(M[2, 1]) < 1e-12:
        warped = cv2.warpAffine(
            sp.layers, M[:2] / M[2, 2], size, flags=cv2.INTER_LINEAR, borderValue=border
        )
    else:
        warped = cv2.warpPerspective(sp.layers, M, size, flags=cv2.INTER_LINEAR, borderValue=border)
    # OpenCV's saturating uint8 arithmetic: ``below * keep / 255 + premul``.
    ch = cv2.split(warped)
    out = cv2.multiply(img[y0:y1, x0:x1], cv2.merge((ch[3], ch[3], ch[3])), scale=1.0 / 255.0)
    img[y0:y1, x0:x1] = cv2.add(out, cv2.merge(ch[:3]))
