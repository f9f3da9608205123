"""The downward camera of a simulated vehicle: real pixels for the landing loop.

:class:`DownwardCamera` renders the nadir frame that a gimbal-stabilised camera under the
vehicle sees from the vehicle's **true** position, through the simulator's renderer
(:class:`skyquery.sim.render.Renderer`, which draws the landing pad and its ArUco marker
exactly where the camera model puts them, with blur, noise and exposure drift). The
controller then finds the pad in those pixels with
:func:`skyquery.fleet.aruco.detect_marker`, so the loop is closed through the image and not
through the simulator's knowledge of where the pad is.

The default camera, :data:`DOWNWARD_INTRINSICS`, is 640 x 480 with a 90 degree horizontal
field of view: wide enough to keep the simulator's 1 m marker whole down to about 1 m above
the pad, and fine enough (3 cm per pixel at 10 m) to find it from 15 m.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from skyquery.arrays import Image
from skyquery.errors import ParamError
from skyquery.geo.camera import Camera, Intrinsics, Pose
from skyquery.sim.render import Renderer, RenderParams
from skyquery.sim.world import World

#: A typical precision-landing camera: 640 x 480 px, 90 degrees across.
DOWNWARD_INTRINSICS = Intrinsics.from_fov(640, 480, 90.0)
#: The camera sits this far above the ground when the vehicle stands on its legs; no frame
#: is rendered from lower.
LENS_HEIGHT_ON_GROUND_M = 0.15


class DownwardCamera:
    """Renders a nadir frame from a vehicle's true pose.

    Parameters
    ----------
    world : World
        The simulated world with the landing pad.
    intrinsics : Intrinsics
        An ideal camera; :data:`DOWNWARD_INTRINSICS` by default.
    params : RenderParams
        Sensor effects (the renderer's defaults: blur, noise, exposure drift).

    Examples
    --------
    >>> from skyquery.sim.world import WorldParams
    >>> cam = DownwardCamera(World(WorldParams(seed=1)))
    >>> x, y = cam.world.pad_center_m
    >>> cam.frame(x, y, 5.0, yaw_rad=0.0).shape
    (480, 640, 3)
    """

    def __init__(
        self,
        world: World,
        intrinsics: Intrinsics | None = None,
        params: RenderParams | None = None,
    ) -> None:
        self.world = world
        self.intrinsics = intrinsics or DOWNWARD_INTRINSICS
        self._renderer = Renderer(world, self.intrinsics, params)

    def camera(self, x_m: float, y_m: float, alt_m: float, yaw_rad: float) -> Camera:
        """The camera model at a pose (nadir; the lens ``alt_m`` above the ground).

        Raises
        ------
        ParamError
            ``alt_m`` is below :data:`LENS_HEIGHT_ON_GROUND_M` or not finite.
        """
        if not (math.isfinite(alt_m) and alt_m >= LENS_HEIGHT_ON_GROUND_M):
            raise ParamError(
                f"the downward camera renders from alt_m >= {LENS_HEIGHT_ON_GROUND_M} m, "
                f"got {alt_m!r}"
            )
        return Camera(self.intrinsics, Pose(x_m, y_m, alt_m, yaw_rad))

    def frame(
        self, x_m: float, y_m: float, alt_m: float, yaw_rad: float, t_s: float = 0.0
    ) -> Image:
        """The BGR frame (H, W, 3) seen from the true pose; a new array each call."""
        pose = self.camera(x_m, y_m, alt_m, yaw_rad).pose
        rgb = self._renderer.render(pose, t_s=t_s)
        return np.asarray(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), dtype=np.uint8)
