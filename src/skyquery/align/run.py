"""Aligning a whole flight directory: the aligner of a method, the frame loop, the frames table.

:func:`align_flight` is what ``skyquery align FLIGHT_DIR`` runs. It reads the flight's
video (or frames folder), pushes every frame (or a sample of them) with its telemetry fix
through the method's aligner and returns the poses and their :class:`FramesTable`. What
the methods need from outside ``align`` comes in from the caller: the fast methods' global
groups (kept per region in the store), their reference orthophoto's features (cached per
region in the store, :mod:`skyquery.store.references`) and, for ortho-sift, the
simulator's world of the flight (its orthoimage is the world's basemap).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from skyquery.align.baselines import DirectGeoRef, OrthoimageSIFT
from skyquery.align.fast import FastAligner
from skyquery.align.frames_table import FramesTable
from skyquery.align.gcp_adjust import GcpAdjustment, GcpAdjustParams, KeyFrames, adjust_to_gcps
from skyquery.align.gcp_file import GcpList
from skyquery.align.global_ import GlobalGroups
from skyquery.align.ortho import orthoimage
from skyquery.align.params import AlignParams
from skyquery.align.reference import ReferenceFeatures, ReferenceMatcher, ReferenceParams
from skyquery.align.reference_gcp import GcpResidual, VideoGcps, gcp_residuals
from skyquery.align.types import Aligner, FramePose, fixes_for_frames
from skyquery.errors import ParamError
from skyquery.flight.io import FlightDir
from skyquery.flight.model import Flight
from skyquery.flight.video import open_frames

#: The methods of :func:`align_flight`.
METHODS = ("fast", "fast-no-flow", "direct", "ortho-sift")

#: Margin (metres) of ortho-sift's orthoimage around the telemetry track.
_ORTHO_MARGIN_M = 60.0


@dataclass(frozen=True, eq=False)
class FlightAlignment:
    """The result of :func:`align_flight`.

    ``frames`` are the aligner's poses in frame order and ``table`` their frames table;
    ``groups`` are the fast methods' global groups after the flight (None for the others),
    for the caller to keep. ``reference`` counts, with a reference, the key frames
    matched to it (``matched``) of those tried (``tried``), and the seconds spent
    matching (``match_s``). ``gcps`` are, with ground control points, each point's
    residual under the final poses (control and check points), and ``gcp_adjustment``
    what the key-frame adjustment to them saw (:mod:`skyquery.align.gcp_adjust`).
    """

    frames: list[FramePose]
    table: FramesTable
    groups: GlobalGroups | None
    reference: dict[str, float] | None = None
    gcps: list[GcpResidual] | None = None
    gcp_adjustment: GcpAdjustment | None = None


def align_params(method: str, scale: float) -> AlignParams:
    """The :class:`AlignParams` of a method at a processing scale."""
    if method not in METHODS:
        raise ParamError(f"--method must be one of {', '.join(METHODS)}, got {method!r}")
    return AlignParams(scale=scale, use_flow=method != "fast-no-flow")


def align_flight(
    fd: FlightDir,
    method: str,
    params: AlignParams,
    *,
    global_groups: Callable[[], GlobalGroups | None] | None = None,
    world_of_seed: Callable[[int], Any] | None = None,
    reference: Callable[[], ReferenceFeatures | None] | None = None,
    reference_params: ReferenceParams | None = None,
    gcps: GcpList | None = None,
    gcp_params: GcpAdjustParams | None = None,
    sample_fps: float | None = None,
    on_start: Callable[[int], None] | None = None,
    on_frame: Callable[[FramePose], None] | None = None,
) -> FlightAlignment:
    """Align every frame of a flight directory (or ``sample_fps`` frames per second).

    Parameters
    ----------
    fd : FlightDir
        The flight (:func:`skyquery.flight.read_flight_dir`), with a video or frames folder.
    method : {"fast", "fast-no-flow", "direct", "ortho-sift"}
        The aligner.
    params : AlignParams
        Its settings (:func:`align_params`).
    global_groups : callable, optional
        Returns the region's global groups from earlier flights (None for none); called
        by the fast methods only. Without it they start from an empty map.
    world_of_seed : callable, optional
        The simulator's world of a seed (``skyquery.sim.World``); ortho-sift needs it.
    reference : callable, optional
        Returns the features of a reference orthophoto (None for none); the fast methods
        anchor to it (:mod:`skyquery.align.reference`). Other methods refuse one.
    reference_params : ReferenceParams, optional
        How the reference is matched.
    gcps : GcpList, optional
        Ground control points (rows on frames of the flight: ``video.mp4:FRAME`` or
        ``frames/NNNNNN.jpg``). The fast methods align the flight as without them,
        keeping key frames, then adjust every pose to them in a key-frame bundle
        adjustment (:mod:`skyquery.align.gcp_adjust`); ``on_frame`` sees the poses
        before that adjustment.
    gcp_params : GcpAdjustParams, optional
        Settings of that adjustment.
    sample_fps : float, optional
        Align only this many frames per second.
    on_start, on_frame : callable, optional
        Progress: called with the number of frames to come, then with each frame's pose.
    """
    flight = fd.flight
    media = fd.video_path or fd.frames_dir
    if media is None:
        raise ParamError(f"flight {fd.root} has no video or frames/ to align")
    tel = fd.telemetry.shifted(flight.telemetry_offset_s)
    matcher = None
    if (reference is not None or gcps is not None) and not method.startswith("fast"):
        raise ParamError(f"a reference or GCPs anchor the fast methods only, got --method {method}")
    video_gcps = None
    if gcps is not None:
        gcps = gcps.in_region(flight.region)
        video_gcps = VideoGcps.from_gcp_list(gcps)
    if reference is not None:
        feats = reference()
        matcher = ReferenceMatcher(feats, reference_params) if feats is not None else None
    aligner = _make(method, fd, params, global_groups, world_of_seed, matcher)
    gp = gcp_params or GcpAdjustParams()
    keys = KeyFrames(gp.key_every_s, params.scale) if video_gcps is not None else None
    frames: list[FramePose] = []
    with open_frames(media, fps=flight.fps or None) as src:
        info = src.info
        step = 1 if sample_fps is None else max(info.fps / sample_fps, 1.0)
        if on_start is not None:
            on_start(int(info.frame_count / step))
        # Luma only: every aligner works on gray, and decoding to it skips a colour conversion.
        for fr in src.iter_frames(sample_fps=sample_fps, gray=True):
            t = flight.start_t + fr.t_s
            fix = fixes_for_frames(tel, flight.region, [t])[0]
            pose = aligner.push(fr.frame_idx, t, fr.image, fix)
            frames.append(pose)
            if keys is not None:
                keys.offer(pose, fr.image)
            if on_frame is not None:
                on_frame(pose)
    aligner.close()
    groups = aligner.groups if isinstance(aligner, FastAligner) else None
    stats = None
    if matcher is not None and isinstance(aligner, FastAligner):
        stats = {
            "matched": float(matcher.n_matched),
            "tried": float(matcher.n_tried),
            "match_s": float(aligner.timings.get("reference", 0.0)),
        }
    adjustment = None
    if keys is not None and video_gcps is not None:
        adjustment = adjust_to_gcps(frames, keys, flight.camera, video_gcps, flight.region, gp)
        frames = adjustment.frames
    table = FramesTable.from_frames(frames, flight.camera)
    resid = gcp_residuals(frames, flight.camera, gcps) if gcps is not None else None
    return FlightAlignment(frames, table, groups, stats, resid, adjustment)


def _make(
    method: str,
    fd: FlightDir,
    params: AlignParams,
    global_groups: Callable[[], GlobalGroups | None] | None,
    world_of_seed: Callable[[int], Any] | None,
    matcher: ReferenceMatcher | None = None,
) -> Aligner:
    flight = fd.flight
    if method == "direct":
        return DirectGeoRef(flight.camera, params)
    if method == "ortho-sift":
        return _ortho(flight, fd, params, world_of_seed)
    groups = global_groups() if global_groups is not None else None
    return FastAligner(flight.camera, params, groups, matcher)


def _ortho(
    flight: Flight,
    fd: FlightDir,
    params: AlignParams,
    world_of_seed: Callable[[int], Any] | None,
) -> OrthoimageSIFT:
    sim = dict(flight.extra).get("simulator")
    if not isinstance(sim, dict) or "world_seed" not in sim:
        raise ParamError(
            f"ortho-sift needs a simulated flight (flight.json extra.simulator.world_seed), "
            f"found none in {fd.root}"
        )
    if world_of_seed is None:
        raise ParamError("ortho-sift needs the simulator's world of the flight, got none")
    world = world_of_seed(int(sim["world_seed"]))
    r = world.region
    if (
        abs(r.anchor_lon - flight.region.anchor_lon) > 1e-9
        or abs(r.anchor_lat - flight.region.anchor_lat) > 1e-9
    ):
        raise ParamError(
            f"ortho-sift: the flight's region anchor differs from world seed "
            f"{sim['world_seed']}'s default anchor in {fd.root}"
        )
    x, y = flight.region.to_local(fd.telemetry.lon, fd.telemetry.lat)
    m = _ORTHO_MARGIN_M
    bounds = (
        float(np.min(x)) - m,
        float(np.min(y)) - m,
        float(np.max(x)) + m,
        float(np.max(y)) + m,
    )
    gsd = 60.0 / flight.camera.fx / params.scale
    img, H = orthoimage(world, bounds, gsd)
    return OrthoimageSIFT(flight.camera, img, H, params)
