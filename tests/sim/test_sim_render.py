"""Tests for the renderer: geometry against the camera model, sprites and the H.264 writer."""

from __future__ import annotations

import math
from pathlib import Path

import av
import numpy as np
import pytest

from skyquery.errors import ParamError
from skyquery.geo.camera import Intrinsics, Pose
from skyquery.sim.objects import ObjectStates
from skyquery.sim.render import (
    Renderer,
    RenderParams,
    VideoWriter,
    object_boxes_px,
    paper_camera,
)
from skyquery.sim.world import World, WorldParams

CLEAN = RenderParams(effects=False, shadows=False)


@pytest.fixture(scope="module")
def world() -> World:
    """The procedural city of seed 3."""
    return World(WorldParams(seed=3))


def test_painted_crosswalk_bar_appears_where_the_camera_model_puts_it(world: World) -> None:
    """A crosswalk bar's centre renders white at the projected pixel, its gaps dark."""
    pl = world.plan
    bar = next(g for g, c in pl.markings if c == "white" and abs(g.area - 0.5 * 3.0) < 1e-6)
    x0, y0, x1, y1 = bar.bounds
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    across_x = (x1 - x0) < (y1 - y0)  # the bar is narrow along x: gaps lie at +-0.5 m in x
    r = Renderer(world, paper_camera(0.25), CLEAN)
    pose = Pose(cx + 1.2, cy - 0.8, 6.0, 0.4)
    img = r.render(pose).astype(float).mean(axis=2)
    cam = r.camera(pose)
    d = np.array([0.5, 0.0]) if across_x else np.array([0.0, 0.5])
    pts = np.array([[cx, cy], [cx, cy] + d, [cx, cy] - d])
    uv = cam.ground_to_pixel(pts)
    vals = [img[int(v), int(u)] for u, v in uv]
    assert vals[0] > 170
    assert vals[1] < 130 and vals[2] < 130


def test_car_box_matches_the_hand_computed_size() -> None:
    """A 4.5 m car heading east, seen north-up from 60 m, is 117.5 px long in a 1080p frame."""
    cam = Renderer.__new__(Renderer)
    intr = paper_camera()
    from skyquery.geo.camera import Camera

    c = Camera(intr, Pose(0.0, 0.0, 60.0, math.pi / 2))
    car = ObjectStates(
        np.array([1]),
        np.array([0]),
        np.array([0.0]),
        np.array([0.0]),
        np.array([0.0]),
        np.array([4.5]),
        np.array([1.8]),
        np.array([1.5]),
        np.array([[200, 0, 0]], np.uint8),
    )
    box = object_boxes_px(c, car)[0]
    gsd = 2 * 60 * math.tan(math.radians(31.5)) / 1920
    assert box[2] - box[0] == pytest.approx(4.5 / gsd, abs=1e-6)
    assert box[3] - box[1] == pytest.approx(1.8 / gsd, abs=1e-6)
    assert (box[0] + box[2]) / 2 == pytest.approx(960.0)
    del cam


def test_car_sprite_is_drawn_inside_its_box(world: World) -> None:
    """A red car changes pixels inside its predicted box and none far outside it."""
    r = Renderer(world, paper_camera(0.25), CLEAN)
    pose = Pose(0.0, 0.0, 20.0, 1.0)
    bg = r.render(pose).copy()
    car = ObjectStates(
        np.array([1]),
        np.array([0]),
        np.array([2.0]),
        np.array([1.0]),
        np.array([0.3]),
        np.array([4.5]),
        np.array([1.8]),
        np.array([1.5]),
        np.array([[220, 20, 20]], np.uint8),
    )
    img = r.render(pose, car)
    x0, y0, x1, y1 = object_boxes_px(r.camera(pose), car)[0]
    changed = np.any(img != bg, axis=2)
    vv, uu = np.nonzero(changed)
    assert changed.sum() > 0.5 * (x1 - x0) * (y1 - y0) * 0.5
    # Anti-aliased edges reach at most about 2 px past the exact box.
    assert uu.min() >= x0 - 3 and uu.max() <= x1 + 2 and vv.min() >= y0 - 3 and vv.max() <= y1 + 2
    # The sprite is centred on the car's projected centre (pixel centres are index + 0.5).
    cu, cv = r.camera(pose).ground_to_pixel([[2.0, 1.0]])[0]
    assert float(uu.mean() + 0.5) == pytest.approx(cu, abs=0.6)
    assert float(vv.mean() + 0.5) == pytest.approx(cv, abs=0.6)


def test_renderer_refuses_a_distorted_camera(world: World) -> None:
    """A camera with lens distortion is refused (the renderer draws a pinhole image)."""
    intr = Intrinsics(320, 180, paper_camera(1 / 6).K, np.array([0.1, 0, 0, 0, 0]))
    with pytest.raises(ParamError, match="distortion"):
        Renderer(world, intr)


def test_video_writer_output_decodes_with_pyav(tmp_path: Path) -> None:
    """Ten written frames decode back as ten 64 x 48 H.264 yuv420p frames."""
    p = tmp_path / "v.mp4"
    with VideoWriter(p, 64, 48, 30.0) as vw:
        for i in range(10):
            vw.write(np.full((48, 64, 3), 20 * i, np.uint8))
    with av.open(str(p)) as c:
        s = c.streams.video[0]
        assert (s.codec_context.name, s.codec_context.pix_fmt) == ("h264", "yuv420p")
        frames = [f.to_ndarray(format="rgb24") for f in c.decode(video=0)]
    assert len(frames) == 10
    assert abs(float(frames[5].mean()) - 100.0) < 3.0


def _interrupted_writer(path: Path, at_event: int, abort: bool) -> dict[str, object]:
    """Write frames, raise KeyboardInterrupt at the ``at_event``-th traced Python event.

    The events counted are the calls, lines and returns inside :meth:`VideoWriter.write`
    (and the threading and queue code it runs), in the frame after the queue has filled:
    a Ctrl-C can land at any of them. Runs in its own thread (``sys.settrace`` traces only
    that one), so that a hang shows as a thread still alive rather than a stuck test.
    """
    import sys
    import threading
    from types import FrameType

    box: dict[str, object] = {}

    def body() -> None:
        vw = VideoWriter(path, 64, 48, 30.0)
        img = np.zeros((48, 64, 3), np.uint8)
        seen = 0

        def trace(frame: FrameType, event: str, _arg: object) -> object:
            nonlocal seen
            name = frame.f_code.co_filename
            if name.endswith(("threading.py", "queue.py", "render.py")):
                seen += 1
                if seen == at_event:
                    sys.settrace(None)
                    box["at"] = f"{frame.f_code.co_name}:{frame.f_lineno} {event}"
                    raise KeyboardInterrupt
            return trace

        try:
            for k in range(12):
                if k == 8:
                    sys.settrace(trace)
                vw.write(img)
            sys.settrace(None)
            box["raised"] = None
        except BaseException as e:  # the test looks at which one
            box["raised"] = type(e).__name__
        finally:
            sys.settrace(None)
            if abort:
                vw.abort()
            else:
                vw.close()
        box["encoder_alive"] = vw._thread is not None and vw._thread.is_alive()

    t = threading.Thread(target=body, daemon=True)
    t.start()
    t.join(10)
    box["hung"] = t.is_alive()
    return box


@pytest.mark.parametrize("abort", [False, True], ids=["close", "abort"])
def test_video_writer_survives_ctrl_c_anywhere_in_write(tmp_path: Path, abort: bool) -> None:
    """A KeyboardInterrupt at any point of ``write`` propagates as itself, and ``close``
    (or ``abort``) then returns with the encoder thread stopped.

    With a ``queue.Queue`` hand-off an interrupt inside its ``threading.Condition`` code
    left the lock held (``close`` then waited for ever: ``simulate`` hung after Ctrl-C)
    or released twice (``RuntimeError: release unlocked lock``).
    """
    for n in range(1, 500):
        box = _interrupted_writer(tmp_path / f"v{n}.mp4", n, abort)
        assert not box["hung"], box
        assert not box["encoder_alive"], box
        if box["raised"] is None:  # past the last event of write: every point was tried
            break
        assert box["raised"] == "KeyboardInterrupt", box
    else:  # pragma: no cover
        pytest.fail("write never ran to the end")
    assert n > 1
