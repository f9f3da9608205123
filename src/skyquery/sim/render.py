"""The nadir camera renderer: basemap warp, object sprites with shadows, sensor effects, H.264.

Per frame, the renderer

1. picks the basemap pyramid level whose resolution is just finer than the camera's
   ground sample distance, and keeps a stitched mosaic of the tiles under the footprint
   (plus a one-tile margin, so that it is rebuilt only every few seconds of flight);
2. warps the mosaic into the image with one ``cv2.warpPerspective`` through the flat-ground
   homography ``H_world_to_img`` of :class:`skyquery.geo.camera.Camera`;
3. composites each visible object's cached sprite (:mod:`skyquery.sim.sprites`: shaded car
   models with glass, walkers and cyclists in their motion phase) with its soft shadow, cast
   in :data:`skyquery.sim.world.SHADOW_DIR_M`;
4. applies sensor effects: a slowly drifting exposure gain, a slight Gaussian blur (lens and
   demosaicing softness) and additive noise from a precomputed bank (drawing 6 M Gaussian
   samples per frame would cost more than everything else together).

:class:`VideoWriter` encodes frames as H.264 (libx264, yuv420p, so any player opens it).
"""

from __future__ import annotations

import math
import queue
import threading
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType

import av
import cv2
import numpy as np

from skyquery.arrays import FloatArray, Image
from skyquery.errors import ParamError
from skyquery.geo.camera import DEFAULT_FOV_X_DEG, Camera, Intrinsics, Pose
from skyquery.sim.objects import ObjectStates
from skyquery.sim.sprites import SpriteDrawer
from skyquery.sim.world import World

#: The paper's camera: 1080p video (its field of view is :data:`DEFAULT_FOV_X_DEG`).
PAPER_WIDTH_PX, PAPER_HEIGHT_PX = 1920, 1080


def paper_camera(scale: float = 1.0) -> Intrinsics:
    """The paper's 1920 x 1080, 63 degree camera, optionally scaled (e.g. 1/6 for tests)."""
    cam = Intrinsics.from_fov(PAPER_WIDTH_PX, PAPER_HEIGHT_PX, DEFAULT_FOV_X_DEG)
    return cam if scale == 1.0 else cam.scaled(scale)


@dataclass(frozen=True)
class RenderParams:
    """Sensor effects of the simulated camera.

    Parameters
    ----------
    seed : int
        Seeds the noise bank and the exposure drift's phase.
    noise_sigma_dn : float
        Standard deviation of additive noise in 8-bit digital numbers (2-3 DN is typical
        of a small-sensor camera in daylight after the in-camera denoiser).
    blur_sigma_px : float
        Gaussian blur; 0.5-0.8 px models lens and demosaicing softness at 1080p.
    gain_drift : float
        Amplitude of the exposure drift as a fraction (auto-exposure hunting and passing
        clouds, a few per cent).
    gain_period_s : float
        Period of that drift.
    effects : bool
        False renders the clean geometric image (for tests of geometry).
    shadows : bool
        Draw object shadows.
    """

    seed: int = 0
    noise_sigma_dn: float = 2.5
    blur_sigma_px: float = 0.6
    gain_drift: float = 0.05
    gain_period_s: float = 75.0
    effects: bool = True
    shadows: bool = True

    def __post_init__(self) -> None:
        if not (0.0 <= self.noise_sigma_dn <= 30.0):
            raise ParamError(f"noise_sigma_dn must be in [0, 30], got {self.noise_sigma_dn!r}")
        if not (0.0 <= self.blur_sigma_px <= 5.0):
            raise ParamError(f"blur_sigma_px must be in [0, 5], got {self.blur_sigma_px!r}")
        if not (0.0 <= self.gain_drift < 0.5):
            raise ParamError(f"gain_drift must be in [0, 0.5), got {self.gain_drift!r}")
        if not self.gain_period_s > 0:
            raise ParamError(f"gain_period_s must be > 0, got {self.gain_period_s!r}")


_A_IDX_TO_CONT = np.array([[1.0, 0.0, 0.5], [0.0, 1.0, 0.5], [0.0, 0.0, 1.0]])
_B_CONT_TO_IDX = np.array([[1.0, 0.0, -0.5], [0.0, 1.0, -0.5], [0.0, 0.0, 1.0]])
_NOISE_BANK = 3
_NOISE_PAD = 48


class Renderer:
    """Renders nadir frames of a :class:`~skyquery.sim.world.World`.

    Parameters
    ----------
    world : World
        The world to look at.
    intrinsics : Intrinsics
        An ideal (distortion-free) camera; :func:`paper_camera` by default.
    params : RenderParams
        Sensor effects.

    Examples
    --------
    >>> from skyquery.sim.world import WorldParams
    >>> r = Renderer(World(WorldParams(seed=1)), paper_camera(1 / 6))
    >>> r.render(Pose(0.0, 0.0, 60.0, 0.0)).shape
    (180, 320, 3)
    """

    def __init__(
        self,
        world: World,
        intrinsics: Intrinsics | None = None,
        params: RenderParams | None = None,
    ) -> None:
        self.world = world
        self.intrinsics = intrinsics or paper_camera()
        self.params = params or RenderParams()
        if self.intrinsics.has_distortion:
            raise ParamError(
                "the renderer draws an ideal pinhole image, got a camera with distortion "
                f"{self.intrinsics.dist.tolist()}"
            )
        self._mosaic: Image | None = None
        self._marker: Image | None = None
        self._mosaic_key: tuple[int, int, int, int, int] = (-1, 0, 0, -1, -1)
        w, h = self.intrinsics.width_px, self.intrinsics.height_px
        self._out = np.empty((h, w, 3), dtype=np.uint8)
        self._noise: list[tuple[Image, Image]] = []
        if self.params.effects and self.params.noise_sigma_dn > 0:
            rng = np.random.default_rng([self.params.seed, 17])
            for _ in range(_NOISE_BANK):
                n = rng.normal(0.0, self.params.noise_sigma_dn, (h + _NOISE_PAD, w + _NOISE_PAD, 3))
                n = np.rint(n)
                self._noise.append(
                    (
                        np.clip(n, 0, 255).astype(np.uint8),
                        np.clip(-n, 0, 255).astype(np.uint8),
                    )
                )
        self._phase = float(np.random.default_rng([self.params.seed, 18]).uniform(0, 2 * np.pi))
        # Objects look the same in every flight over this world: their sprites follow the
        # world's seed and their ids, not the camera's noise seed.
        self._sprites = SpriteDrawer(world.params.seed)

    # ----- geometry -------------------------------------------------------------------
    def camera(self, pose: Pose) -> Camera:
        """The camera at a pose."""
        return Camera(self.intrinsics, pose)

    def level_for(self, camera: Camera) -> int:
        """The coarsest pyramid level that is still at least as fine as the image's GSD."""
        gsd = camera.ground_sample_distance_m()
        ratio = gsd / self.world.params.resolution_m
        return int(min(max(math.floor(math.log2(ratio)) if ratio >= 1.0 else 0, 0), 6))

    def _mosaic_for(self, camera: Camera, level: int) -> tuple[Image, int, int]:
        fp = camera.footprint(samples_per_side=2)
        i0, j0, i1, j1 = self.world.tile_range(level, fp.bounds)
        k = self._mosaic_key
        if not (k[0] == level and k[1] <= i0 and k[2] <= j0 and i1 <= k[3] and j1 <= k[4]):
            i0, j0, i1, j1 = i0 - 1, j0 - 1, i1 + 1, j1 + 1
            self._mosaic = self.world.window(level, i0, j0, i1, j1)
            self._mosaic_key = (level, i0, j0, i1, j1)
        if self._mosaic is None:  # pragma: no cover - set just above
            raise RuntimeError("mosaic was not built")
        return self._mosaic, self._mosaic_key[1], self._mosaic_key[2]

    # ----- rendering ------------------------------------------------------------------
    def render(
        self,
        pose: Pose,
        objects: ObjectStates | None = None,
        t_s: float = 0.0,
        frame_idx: int = 0,
    ) -> Image:
        """Render one RGB frame (H, W, 3) uint8 at a pose.

        The returned array is a buffer that the next call overwrites; copy it to keep it.
        """
        cam = self.camera(pose)
        level = self.level_for(cam)
        mosaic, i0, j0 = self._mosaic_for(cam, level)
        t = self.world.params.tile_px
        T_mosaic = np.array([[1.0, 0.0, -i0 * t], [0.0, 1.0, -j0 * t], [0.0, 0.0, 1.0]])
        H_w2m = T_mosaic @ self.world.H_world_to_level_px(level)
        M = _B_CONT_TO_IDX @ H_w2m @ cam.H_img_to_world() @ _A_IDX_TO_CONT
        w, h = self.intrinsics.width_px, self.intrinsics.height_px
        cv2.warpPerspective(
            mosaic,
            M,
            (w, h),
            dst=self._out,
            flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
            borderMode=cv2.BORDER_REPLICATE,
        )
        img = self._out
        self._draw_marker(img, cam)
        if objects is not None and len(objects):
            self._draw_objects(img, cam, objects)
        if self.params.effects:
            self._sensor(img, t_s, frame_idx)
        return img

    def _draw_marker(self, img: Image, cam: Camera) -> None:
        """Redraw the landing pad's ArUco marker at image resolution where it is in view.

        The basemap holds the marker too, but at 5 cm/px a 1 m marker has 3.3 px cells with
        edges on the basemap grid; from a few metres up that would be a blurred, misplaced
        marker. Here it is warped from a sharp 64 px-per-cell image, exactly where the
        camera model puts it (bilinear, so edges are anti-aliased).
        """
        w = self.world
        px, py = w.pad_center_m
        half = w.aruco_side_m / 2 * w.aruco_quiet_scale
        quad = np.array([[px - half, py + half], [px + half, py + half], [px + half, py - half],
                         [px - half, py - half]])  # fmt: skip
        H = cam.H_world_to_img()
        q = _project(H, quad)
        W0, H0 = img.shape[1], img.shape[0]
        x0, y0 = np.floor(q.min(axis=0)).astype(int) - 1
        x1, y1 = np.ceil(q.max(axis=0)).astype(int) + 1
        x0, y0, x1, y1 = max(int(x0), 0), max(int(y0), 0), min(int(x1), W0), min(int(y1), H0)
        if x0 >= x1 or y0 >= y1:
            return
        src = self._marker_image()
        n = src.shape[0]
        # Marker-image continuous pixels -> world -> image, then to the ROI's index frame.
        A = np.array([[2 * half / n, 0.0, px - half], [0.0, -2 * half / n, py + half], [0, 0, 1]])
        T = np.array([[1.0, 0.0, -x0], [0.0, 1.0, -y0], [0.0, 0.0, 1.0]])
        M = _B_CONT_TO_IDX @ T @ H @ A @ _A_IDX_TO_CONT
        size = (x1 - x0, y1 - y0)
        patch = cv2.warpPerspective(src, M, size, flags=cv2.INTER_LINEAR)
        alpha = cv2.warpPerspective(np.full_like(src, 255), M, size, flags=cv2.INTER_LINEAR).astype(
            np.float32
        )[..., None] * np.float32(1.0 / 255.0)
        roi = img[y0:y1, x0:x1]
        blend = roi.astype(np.float32) * (1.0 - alpha) + patch[..., None].astype(np.float32) * alpha
        roi[:] = np.clip(blend + 0.5, 0, 255).astype(np.uint8)

    def _marker_image(self) -> Image:
        if self._marker is None:
            w = self.world
            bits = w._aruco_bits  # (cells, cells), 0 or 255
            cells = bits.shape[0]
            px_cell = 64
            quiet = round(cells * px_cell * (w.aruco_quiet_scale - 1.0) / 2)
            big = np.repeat(np.repeat(bits, px_cell, axis=0), px_cell, axis=1)
            # The basemap's marker values: black 20, white 245.
            big = (20 + big.astype(np.float32) * (225.0 / 255.0)).astype(np.uint8)
            self._marker = np.asarray(
                cv2.copyMakeBorder(big, quiet, quiet, quiet, quiet, cv2.BORDER_CONSTANT, value=236),
                dtype=np.uint8,
            )
        return self._marker

    def _draw_objects(self, img: Image, cam: Camera, obj: ObjectStates) -> None:
        H = cam.H_world_to_img()
        # Cull to the objects near the image first (a shadow reaches a few metres out).
        near = _project(H, np.column_stack([obj.x_m, obj.y_m]))
        W0, H0 = img.shape[1], img.shape[0]
        pad = 8.0 / max(cam.ground_sample_distance_m(), 1e-6)
        keep = (near[:, 0] > -pad) & (near[:, 0] < W0 + pad)
        keep &= (near[:, 1] > -pad) & (near[:, 1] < H0 + pad)
        if not keep.any():
            return
        self._sprites.draw(
            img, H, obj.select(keep), cam.ground_sample_distance_m(), self.params.shadows
        )

    def _sensor(self, img: Image, t_s: float, frame_idx: int) -> None:
        p = self.params
        gain = 1.0 + p.gain_drift * math.sin(2 * math.pi * t_s / p.gain_period_s + self._phase)
        if gain != 1.0:
            cv2.convertScaleAbs(img, dst=img, alpha=gain, beta=0.0)
        if p.blur_sigma_px > 0:
            cv2.GaussianBlur(img, (3, 3), p.blur_sigma_px, dst=img)
        if self._noise:
            rng = np.random.default_rng([p.seed, 19, frame_idx])
            b = int(rng.integers(len(self._noise)))
            dy, dx = (int(v) for v in rng.integers(0, _NOISE_PAD, size=2))
            h, w = img.shape[:2]
            pos, neg = self._noise[b]
            cv2.add(img, pos[dy : dy + h, dx : dx + w], dst=img)
            cv2.subtract(img, neg[dy : dy + h, dx : dx + w], dst=img)


def _project(H: FloatArray, xy: FloatArray) -> FloatArray:
    p = np.column_stack([xy, np.ones(len(xy))]) @ H.T
    return np.asarray(p[:, :2] / p[:, 2:3], dtype=np.float64)


def object_boxes_px(cam: Camera, obj: ObjectStates) -> FloatArray:
    """Axis-aligned pixel boxes ``(N, 4)`` as ``x0, y0, x1, y1`` of the objects' footprints."""
    if not len(obj):
        return np.zeros((0, 4), dtype=np.float64)
    corners = obj.corners_m().reshape(-1, 2)
    px = _project(cam.H_world_to_img(), corners).reshape(len(obj), 4, 2)
    return np.concatenate([px.min(axis=1), px.max(axis=1)], axis=1)


#: Frames that may wait for the encoder thread of a threaded :class:`VideoWriter`.
QUEUED_FRAMES = 4


class VideoWriter:
    """Encode RGB frames to H.264 (libx264, yuv420p) with PyAV.

    Parameters
    ----------
    path : path
        The ``.mp4`` to write.
    width, height : int
        Frame size (even numbers, as yuv420p needs).
    fps : float
        Frame rate.
    crf : int
        x264 quality (lower is better; 23 is x264's default).
    preset : str
        x264 speed preset; ``veryfast`` keeps encoding near real time on two cores.
    threaded : bool
        Encode in a background thread (PyAV releases the GIL while x264 works), so that
        rendering the next frame overlaps encoding this one; bench/sim.py measures the
        gain. Frames are copied into the encoder's own buffer by :meth:`write`, so the
        renderer may reuse its array at once.

    Notes
    -----
    A Ctrl-C lands in the calling thread at any bytecode, so the hand-off to the encoder
    thread uses only :class:`queue.SimpleQueue` (C: a ``put`` or ``get`` happens whole or
    not at all) and never :class:`queue.Queue`, whose ``put`` waits in Python code
    (``threading.Condition``): a ``KeyboardInterrupt`` there could leave the queue's lock
    held or released twice, and :meth:`close` then waited for ever on the interrupted
    path (``simulate`` hung after Ctrl-C under load). At most :data:`QUEUED_FRAMES` frames
    wait for the encoder: :meth:`write` takes a free slot from a second queue first.
    """

    def __init__(
        self,
        path: str | Path,
        width: int,
        height: int,
        fps: float,
        crf: int = 23,
        preset: str = "veryfast",
        threaded: bool = True,
    ) -> None:
        if width % 2 or height % 2:
            raise ParamError(f"H.264 yuv420p needs an even frame size, got {width}x{height}")
        from fractions import Fraction

        self._c = av.open(str(path), "w")
        rate = Fraction(fps).limit_denominator(1001)
        self._s = self._c.add_stream("libx264", rate=rate)
        self._s.width, self._s.height = width, height
        self._s.pix_fmt = "yuv420p"
        self._s.options = {"crf": str(crf), "preset": preset}
        self._frames: queue.SimpleQueue[av.VideoFrame | None] | None = None
        self._slots: queue.SimpleQueue[None] | None = None
        self._thread: threading.Thread | None = None
        self._error: BaseException | None = None
        self._aborted = False
        self._closed = False
        if threaded:
            self._frames = queue.SimpleQueue()
            self._slots = queue.SimpleQueue()
            for _ in range(QUEUED_FRAMES):
                self._slots.put(None)
            self._thread = threading.Thread(target=self._work, name="sim-h264", daemon=True)
            self._thread.start()

    def _encode(self, frame: av.VideoFrame | None) -> None:
        for pkt in self._s.encode(frame):
            self._c.mux(pkt)

    def _work(self) -> None:
        if self._frames is None or self._slots is None:  # pragma: no cover - threaded only
            return
        while True:
            frame = self._frames.get()
            if frame is None:
                return
            try:
                if self._error is None and not self._aborted:
                    self._encode(frame)
            except BaseException as e:  # re-raised in the caller's thread
                self._error = e
            finally:
                self._slots.put(None)

    def write(self, rgb: Image) -> None:
        """Encode one frame (queued for the encoder thread when ``threaded``)."""
        if self._error is not None:
            raise self._error
        frame = av.VideoFrame.from_ndarray(rgb, format="rgb24")
        if self._frames is not None and self._slots is not None:
            # An interrupt between the two calls only loses a slot; the writer is
            # then being aborted anyway.
            self._slots.get()
            self._frames.put(frame)
        else:
            self._encode(frame)

    def close(self) -> None:
        """Wait for queued frames, flush the encoder and close the file."""
        self._finish(flush=True)

    def abort(self) -> None:
        """Stop after an error or Ctrl-C: drop the queued frames, skip the flush, close.

        The file is left incomplete (its caller removes it). Nothing here waits on more
        than the frame being encoded, and an error of the encoder is not raised.
        """
        self._aborted = True
        self._finish(flush=False)

    def _finish(self, flush: bool) -> None:
        if self._closed:
            return
        self._closed = True
        if self._frames is not None and self._thread is not None:
            self._frames.put(None)  # unbounded: never blocks
            self._thread.join()
        try:
            if flush and self._error is None:
                self._encode(None)
        finally:
            self._c.close()
        if flush and self._error is not None:
            raise self._error

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()
