"""The paper's fast alignment: SIFT key frames, LK flow between them, stable and global groups.

Per frame (:meth:`FastAligner.push`):

1. The telemetry prior (:mod:`skyquery.align.prior`) and a grayscale copy at the
   processing scale.
2. LK optical flow, started from the last frame's image motion, carries the stable
   groups' last keypoints into the frame. With key frames far apart (high frame rates)
   only a well-spread subset of ``track_max_groups`` is carried frame by frame; the others
   wait at their key-frame position and are carried to the next key frame in one LK step
   (:mod:`skyquery.align.stable`).
3. On a key frame, SIFT keypoints join groups (descriptor within ``T_f`` of the group mean,
   LK prediction within ``T_d_px``) or start new ones, and unlinked groups are linked to the
   global groups near their predicted ground position. The key-frame interval adapts: a new
   key frame is taken when too many tracks are lost, before the next frame would take the
   view past ``key_max_shift_frac`` of its height since the last key frame (new ground
   entering), or after ``key_max_interval`` frames. Without flow (``use_flow=False``)
   every frame is a key frame.
4. Each group seen in the frame gets an observation under the frame's GPS/compass pose (the
   paper's equations (1)-(2), accumulated as normal equations).
5. The frame pose is a RANSAC fit of the frame's pixels to the world positions of their
   global groups; with too few of those (ground seen for the first time), to the current
   least-squares positions of the frame's stable groups; failing both, the telemetry pose.
6. Groups that LK loses or that go unmatched are closed and merged into the global groups.

Linking to global groups (step 3) is two passes: a loose one (candidates within
``link_radius_m`` of the predicted ground point, nearest descriptor below ``T_f``, Lowe's
ratio test and mutual nearest neighbour), a RANSAC pose from those links, then a tight one
(``link_refine_radius_m``) from the refined pose. Links that the refined pose rejects
are dropped, so a wrong link does not vote for a landmark.

Per-flight biases (:mod:`skyquery.align.bias`): the compass bias is estimated from the
image displacement between key frames against the GPS displacement and added to every
heading once enough ground has been covered; the GPS offset to the map, measured on the
frames aligned to global groups, moves the poses of frames that cannot be aligned to the
map into the map's frame.

Why this beats GPS: a group's position averages the GPS/compass poses of all the frames
that saw it, and a global group averages its stable groups over every pass and flight.
White GPS and compass noise average out within a pass; the slowly varying GPS bias (the
simulator's Gauss-Markov walk, 120 s) averages out only across passes that are minutes
apart, so the accuracy grows with how often a place has been flown over.

Anchoring (:mod:`skyquery.align.reference`): given a reference orthophoto, every key frame
is also matched to the reference's features inside the GPS prior's window. An accepted
match is the key frame's pose; the stable groups seen in it are observed under that pose
with ``weight`` observations' weight (so the frames up to the next key frame are placed
from it by the image motion), the offset of the telemetry to the reference is measured
(:class:`~skyquery.align.bias.AnchorOffset`) and, for ``max_age_s`` after it, moves the
observation pose of the frames in between, their fall-back poses and the link
predictions into the reference's frame; groups closed meanwhile enter the global groups
with ``votes`` votes. Frames whose key frame found no acceptable match, once the
anchor has aged out, carry the reference's reason and are aligned as without one. With
no reference nothing of this runs, and the results are those of the method without it.
"""

from __future__ import annotations

import math
import time
from collections import defaultdict
from dataclasses import replace

import numpy as np

from skyquery.align.baselines import fallback_pose
from skyquery.align.bias import AnchorOffset, CompassBias, GpsOffset
from skyquery.align.global_ import GlobalGroups
from skyquery.align.keypoints import SiftExtractor, gray_std, prepare, sharpness
from skyquery.align.params import AlignParams
from skyquery.align.pose import fit_nadir_pose, ground_points
from skyquery.align.prior import Prior, PriorTracker
from skyquery.align.reference import ReferenceMatch, ReferenceMatcher, ReferenceParams
from skyquery.align.reference_gcp import GcpOffset, VideoGcps, gcp_pose
from skyquery.align.stable import ClosedGroups, StableGroups
from skyquery.align.types import REASON_OK, FramePose, Image, TelemetryFix, pose_homography
from skyquery.geo.camera import Intrinsics, Pose

#: Gray-level standard deviation below which a frame without keypoints is "textureless".
TEXTURELESS_STD = 6.0
#: Keypoints closer than this to the image border (processing pixels) are dropped.
BORDER_PX = 6.0
#: GCPs anchor the frames after them once the compass error is known this well (radians).
GCP_ANCHOR_YAW_SD_RAD = math.radians(0.3)


class FastAligner:
    """The paper's method (see the module docstring).

    Parameters
    ----------
    intrinsics : Intrinsics
        The full-resolution camera.
    params : AlignParams
        Thresholds and the key-frame policy.
    groups : GlobalGroups, optional
        The region's global groups from earlier flights (updated in place).
    reference : ReferenceMatcher, optional
        A reference orthophoto's features: key frames are matched to it and the
        alignment anchored to it (see the module docstring).
    gcps : VideoGcps, optional
        Ground control points by frame: a frame that shows some is moved onto them and
        anchors the alignment as a reference match does.
    reference_params : ReferenceParams, optional
        The anchoring's weight and ages when there are GCPs but no reference (a
        reference brings its own).
    """

    def __init__(
        self,
        intrinsics: Intrinsics,
        params: AlignParams | None = None,
        groups: GlobalGroups | None = None,
        reference: ReferenceMatcher | None = None,
        gcps: VideoGcps | None = None,
        reference_params: ReferenceParams | None = None,
    ) -> None:
        self.intrinsics = intrinsics
        self.params = params or AlignParams()
        self.name = "fast" if self.params.use_flow else "fast-no-flow"
        self.groups = groups if groups is not None else GlobalGroups()
        self.stable = StableGroups(self.params)
        self._proc = intrinsics.scaled(self.params.scale)
        self._sift = SiftExtractor(self.params.sift_features)
        self._prior = PriorTracker(self.params)
        self._prev: Image | None = None
        self._prev_t: float | None = None
        self._since_key = 0
        self._max_tracked = 2**62
        self._n_at_key = 0
        self._shift_px = 0.0
        self._last_pose: Pose | None = None
        self.compass = CompassBias(self.params.bias_min_baseline_m)
        self.gps_offset = GpsOffset(self.params.gps_tau_s)
        self.reference = reference
        self.gcps = gcps
        #: Frames moved onto their control points.
        self.n_gcp_frames = 0
        self._gcp_offset = GcpOffset()
        self._compass_correction = 0.0  # added to this frame's compass heading
        rp = reference.params if reference is not None else reference_params or ReferenceParams()
        self._ref_weight = rp.weight
        self._ref_votes = rp.votes
        self.anchor = AnchorOffset(rp.max_age_s, rp.smooth_s)
        # This frame's reference match (key frames only), and the last key frame's problem.
        self._ref_match: ReferenceMatch | None = None
        self._ref_reason = "reference: no key frame matched yet"
        self._ref_t = -math.inf  # when the last match was accepted
        # GPS/compass pose (raw compass) at the last key frame: the odometry anchor.
        self._anchor: tuple[float, float, float, float] | None = None
        self._t = -math.inf
        self._last_prune_t = math.inf  # set by the first frame
        #: Seconds spent per stage (a profile), and frame / key-frame counts.
        self.timings: dict[str, float] = defaultdict(float)
        self.n_frames = 0
        self.n_key_frames = 0

    # ----- the stream ------------------------------------------------------------------
    def push(self, frame_idx: int, t: float, image: Image | None, fix: TelemetryFix) -> FramePose:
        """Align the next frame."""
        p = self.params
        tm = self.timings
        c0 = time.perf_counter()
        raw = fix
        self._t = t
        self._ref_match = None
        if not math.isfinite(self._last_prune_t):
            self._last_prune_t = t
        self._compass_correction = 0.0
        if p.estimate_bias and self.compass.ready and math.isfinite(fix.yaw_rad):
            self._compass_correction = self.compass.value_rad
            fix = replace(fix, yaw_rad=fix.yaw_rad + self.compass.value_rad)
        prior = self._prior.update(fix)
        self.n_frames += 1
        if image is None:
            self._restart()
            return fallback_pose(
                self.intrinsics, frame_idx, t, self._in_map(prior, t), self.name, ("no image",)
            )
        gray = prepare(image, p.scale)
        c1 = time.perf_counter()
        tm["prepare"] += c1 - c0
        if gray_std(gray) < TEXTURELESS_STD:
            # LK "tracks" anything on a blank frame; nothing seen here can be trusted.
            self._restart()
            self._prev_t = t
            return fallback_pose(
                self.intrinsics,
                frame_idx,
                t,
                self._in_map(prior, t),
                self.name,
                ("textureless frame",),
            )
        extra: list[str] = []
        if self._prev_t is not None and t - self._prev_t > p.max_drop_s:
            extra.append(f"dropped frames ({t - self._prev_t:.1f} s); tracking restarted")
            self._restart()
        if self._prev is not None and self._prev.shape != gray.shape:
            self._restart()
        if self._prev is not None:
            self.stable.track(self._prev, gray)
            self._shift_px += self.stable.last_shift_px
        c2 = time.perf_counter()
        tm["flow"] += c2 - c1
        self._since_key += 1
        key = (
            not p.use_flow
            or self._prev is None
            or self._since_key >= p.key_max_interval
            or (
                self._since_key >= p.key_min_interval
                and (
                    self.stable.n_tracked < p.key_min_tracked_frac * self._n_at_key
                    # Before the next frame's shift would take the view past the limit.
                    or self._shift_px + self.stable.last_shift_px
                    > p.key_max_shift_frac * gray.shape[0]
                )
            )
        )
        if key:
            problem = self._key_frame(gray, prior, raw, t)
            if problem:
                extra.append(problem)
        c3 = time.perf_counter()
        tm["keyframe"] += c3 - c2
        self._prev, self._prev_t = gray, t
        if key and t - self._last_prune_t >= p.prune_every_s:
            # Thin during the flight too: memory and link cost follow the area, not time.
            self._prune()
        out = self._pose(frame_idx, t, prior, tuple(extra))
        if self.gcps is not None:
            out = self._on_gcps(out, prior)
        tm["pose"] += time.perf_counter() - c3
        return out

    def close(self) -> None:
        """End of the stream: close every stable group into the global groups, thin them."""
        self._restart()
        self._prune()

    def _prune(self) -> None:
        """Thin the global groups, keeping the ones the active stable groups hold."""
        c = time.perf_counter()
        gid = self.stable.global_id
        held = gid[gid >= 0]
        remap = self.groups.prune_map(self.params.prune_cell_m, self.params.prune_per_cell, held)
        if len(held):
            self.stable.global_id = np.where(gid >= 0, remap[np.maximum(gid, 0)], -1)
        self._last_prune_t = self._t
        self.timings["prune"] += time.perf_counter() - c

    # ----- steps -----------------------------------------------------------------------
    def _restart(self) -> None:
        self._anchor = None
        self._merge(self.stable.close_all())
        self._prev = None
        self._since_key = 0
        self._shift_px = 0.0

    def _merge(self, closed: ClosedGroups) -> None:
        c = time.perf_counter()
        anchored = self.anchor.fresh(self._t)
        # Anchored groups are already in the map's (the reference's) frame.
        use_off = self.params.merge_with_offset and not anchored
        off = self._fresh_offset(self._t) if use_off else np.zeros(2)
        self.groups.merge(
            closed,
            self.params.T_d_m,
            self.params.T_f,
            self._t,
            (float(off[0]), float(off[1])),
            votes=self._ref_votes if anchored else 1,
        )
        self.timings["merge"] += time.perf_counter() - c

    def _key_frame(self, gray: Image, prior: Prior, raw: TelemetryFix, t: float) -> str:
        p = self.params
        self.n_key_frames += 1
        # Parking pays only when key frames are far apart: at a few frames per key frame
        # (low frame rates) carrying the parked groups costs what tracking them would.
        # Without flow every frame is a key frame and LK carries every group.
        long_interval = p.use_flow and self._since_key >= p.track_cap_min_interval
        self._max_tracked = p.track_max_groups if long_interval else 2**62
        self._since_key = 0
        self._shift_px = 0.0
        c = time.perf_counter()
        self._merge(self.stable.carry(gray))
        self.timings["carry"] += time.perf_counter() - c
        c = time.perf_counter()
        kps = self._sift(gray).inside(gray.shape[1], gray.shape[0], BORDER_PX)
        self.timings["sift"] += time.perf_counter() - c
        if len(kps) < p.min_keypoints:
            self.stable.misses += 1
            self._merge(self.stable.close_stale())
            self.stable.new_key(gray, self._max_tracked)
            self._n_at_key = self.stable.n_tracked
            self.stable.seen[:] = False  # LK positions on such a frame are not trusted
            self._anchor = None
            if sharpness(gray) < p.min_sharpness:
                return "blurred frame"
            return f"few keypoints ({len(kps)})"
        _, _, unmatched = self.stable.match(kps)
        self._merge(self.stable.close_stale())
        c = time.perf_counter()
        self._odometry(prior, raw)
        self.timings["bias"] += time.perf_counter() - c
        self.stable.add(kps, unmatched)
        if self.reference is not None and prior.pose is not None:
            c = time.perf_counter()
            window = self._in_map(prior, t).pose or prior.pose
            m = self.reference.match(kps, self._proc, window, prior.pose)
            self._ref_match, self._ref_reason = m, m.reason
            self.timings["reference"] += time.perf_counter() - c
        c = time.perf_counter()
        self._link(prior, self._in_map(prior, t))
        self.timings["link"] += time.perf_counter() - c
        # After linking, so that the groups linked to global groups are tracked first.
        self.stable.new_key(gray, self._max_tracked)
        self._n_at_key = self.stable.n_tracked
        return ""

    def _odometry(self, prior: Prior, raw: TelemetryFix) -> None:
        """Compare the image displacement since the last key frame with the GPS one."""
        p = self.params
        here = None
        if prior.usable and prior.pose is not None and math.isfinite(raw.yaw_rad):
            here = (raw.x_m, raw.y_m, prior.pose.h_m, raw.yaw_rad)
        a = self._anchor
        if p.estimate_bias and a is not None and here is not None:
            idx = np.flatnonzero(self.stable.seen & np.isfinite(self.stable.anchor_xy[:, 0]))
            if len(idx) >= p.min_inliers:
                an = self._proc.pixel_to_normalized(self.stable.anchor_xy[idx].astype(np.float64))
                world = ground_points(an[:, 0], an[:, 1], Pose(0.0, 0.0, a[2], a[3]))
                xn, yn = self._normalized(idx)
                r = fit_nadir_pose(xn, yn, world, 0.3, p.min_inliers)
                if r is not None:
                    self.compass.add((r[0].x_m, r[0].y_m), (here[0] - a[0], here[1] - a[1]))
        self._anchor = here
        self.stable.set_anchor()

    def _link(self, prior: Prior, in_map: Prior) -> None:
        """Link the frame's unlinked groups to global groups: loose pass, pose, tight pass.

        The first guess is the telemetry moved into the map (``in_map``); fits are checked
        against the raw telemetry, so a wrong consensus cannot drag the GPS offset along.
        """
        p = self.params
        if len(self.groups) == 0:
            return
        fit = self._fit_global()
        pose = fit[0] if fit is not None and self._plausible(fit[0], prior) else in_map.pose
        if pose is None:
            return
        self._link_pass(pose, p.link_radius_m, p.link_ratio)
        fit = self._fit_global(drop_outliers=True)
        if fit is None or not self._plausible(fit[0], prior):
            return
        self._link_pass(fit[0], p.link_refine_radius_m, 1.0)

    def _link_pass(self, pose: Pose, radius_m: float, ratio: float) -> None:
        seen = np.flatnonzero(self.stable.seen & (self.stable.global_id < 0))
        if len(seen) == 0:
            return
        xn, yn = self._normalized(seen)
        pred = ground_points(xn, yn, pose)
        taken = self.stable.global_id[self.stable.global_id >= 0]
        p = self.params
        gid = self.groups.link(
            pred,
            self.stable.mean_desc(seen),
            radius_m,
            p.T_f,
            ratio,
            self._t - p.relink_after_s,
            self._t,
        )
        # One stable group per global group: a global group already held stays with its holder.
        gid[np.isin(gid, taken)] = -1
        self.stable.global_id[seen] = gid

    def _fresh_offset(self, t: float) -> np.ndarray:
        """The GPS offset to the map when it was measured recently, else 0."""
        if self.gps_offset.age_s(t) > self.params.gps_offset_max_age_s:
            return np.zeros(2)
        return self.gps_offset.at(t)

    def _in_map(self, prior: Prior, t: float) -> Prior:
        """The prior moved by the GPS offset to the map (the frame the aligned poses are in).

        While anchored (a reference match within ``max_age_s``) it is moved by the
        anchor offset instead: the reference's frame is the map's.
        """
        if prior.pose is not None and self.anchor.fresh(t):
            dx, dy, dyaw = self.anchor.value()
            pp = prior.pose
            moved = Pose(pp.x_m + dx, pp.y_m + dy, pp.h_m, pp.yaw_rad + dyaw)
            return Prior(moved, prior.problems, prior.usable)
        if prior.pose is None or not self.params.use_gps_offset:
            return prior
        dx, dy = self._fresh_offset(t)
        pp = prior.pose
        return Prior(
            Pose(pp.x_m + dx, pp.y_m + dy, pp.h_m, pp.yaw_rad), prior.problems, prior.usable
        )

    def _normalized(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        xy = self._proc.pixel_to_normalized(self.stable.xy[idx].astype(np.float64))
        return xy[:, 0], xy[:, 1]

    def _fit_global(self, drop_outliers: bool = False) -> tuple[Pose, int, float] | None:
        p = self.params
        seen = np.flatnonzero(self.stable.seen & (self.stable.global_id >= 0))
        if len(seen) < p.min_global:
            return None
        xn, yn = self._normalized(seen)
        world = self.groups.xyz_m[self.stable.global_id[seen], :2]
        r = fit_nadir_pose(xn, yn, world, p.ransac_thresh_m, p.min_global)
        if r is None:
            return None
        if drop_outliers:
            res = np.hypot(*(ground_points(xn, yn, r[0]) - world).T)
            self.stable.global_id[seen[res > 3.0 * p.ransac_thresh_m]] = -1
        return r[0], int(r[1].sum()), r[2]

    def _fit_stable(self) -> tuple[Pose, int, float] | None:
        p = self.params
        seen = np.flatnonzero(self.stable.seen & (self.stable.n_obs >= p.min_group_obs))
        if len(seen) < p.min_inliers:
            return None
        xn, yn = self._normalized(seen)
        world = self.stable.positions(seen)[:, :2]
        r = fit_nadir_pose(xn, yn, world, p.ransac_thresh_m, p.min_inliers)
        if r is None:
            return None
        return r[0], int(r[1].sum()), r[2]

    def _plausible(self, pose: Pose, prior: Prior) -> bool:
        """A fit far from clean telemetry is a wrong consensus, not a better pose."""
        pp = prior.pose
        if pp is None:
            return True
        lim = self.params.max_prior_dev_m
        if "GPS jump" in prior.problems or "no GPS position" in prior.problems:
            lim *= 3.0
        if math.hypot(pose.x_m - pp.x_m, pose.y_m - pp.y_m) > lim:
            return False
        if abs(pose.h_m - pp.h_m) > max(0.2 * pp.h_m, 5.0):
            return False
        if "missing heading" in prior.problems:
            return True
        d = math.remainder(pose.yaw_rad - pp.yaw_rad, 2 * math.pi)
        return abs(d) < math.radians(self.params.max_prior_dev_deg)

    def _observe_anchored(
        self, idx: np.ndarray, xn: np.ndarray, yn: np.ndarray, pose: Pose, weight: float = 0.0
    ) -> None:
        """Observe groups under an absolute pose with ``weight`` (default: the anchor's)."""
        w = weight or self._ref_weight
        self.stable.observe(idx, xn, yn, (pose.x_m, pose.y_m, pose.h_m, pose.yaw_rad), w)

    def _on_gcps(self, out: FramePose, prior: Prior) -> FramePose:
        """Measure the telemetry's offset on a frame's control points; move the frame onto them.

        The offset (:class:`~skyquery.align.reference_gcp.GcpOffset`, against the raw
        telemetry, so no pose error feeds back into it) anchors the frames after it.
        """
        g = self.gcps.get(out.frame_idx) if self.gcps is not None else None
        if g is None or out.pose is None or prior.pose is None:
            return out
        pp = prior.pose
        # Against the raw compass: its error is constant over the flight (the estimate's
        # model), while the bias correction applied to the prior changes as it is learnt.
        corr = self._compass_correction
        raw = Pose(pp.x_m, pp.y_m, pp.h_m, pp.yaw_rad - corr)
        est = self._gcp_offset.add(out.t, raw, self.intrinsics, g)
        if est is None:
            return replace(out, reason=f"{out.reason}; GCPs disagree with the telemetry")
        if self._gcp_offset.yaw_sd_rad <= GCP_ANCHOR_YAW_SD_RAD:
            # Until the compass error is known the offset holds only near the point.
            self.anchor.update(out.t, (est[0], est[1]), est[2] - corr, smooth=False)
        base = Pose(out.pose.x_m, out.pose.y_m, out.pose.h_m, raw.yaw_rad + est[2])
        fix = gcp_pose(base, self.intrinsics, g)
        if fix.pose is None:
            return replace(out, reason=f"{out.reason}; {fix.reason}", quality=0.8 * out.quality)
        pose = fix.pose
        self.n_gcp_frames += 1
        self._last_pose = pose
        problems = [r for r in out.reason.split("; ") if r.startswith(("telemetry", "GPS"))]
        reason = "; ".join([f"aligned to {fix.n_used} ground control point(s)", *problems])
        q = min(1.0, 0.6 + 0.1 * fix.n_used)
        return FramePose(
            out.frame_idx,
            out.t,
            pose,
            pose_homography(self.intrinsics, pose),
            q,
            reason,
            self.name,
            out.n_inliers + fix.n_used,
        )

    def _pose(self, frame_idx: int, t: float, prior: Prior, extra: tuple[str, ...]) -> FramePose:
        p = self.params
        seen = np.flatnonzero(self.stable.seen)
        ref = self._ref_match if self._ref_match is not None and self._ref_match.ok else None
        if ref is not None and ref.pose is not None and prior.pose is not None:
            pp = prior.pose
            d_yaw = ref.pose.yaw_rad - pp.yaw_rad
            self.anchor.update(t, (ref.pose.x_m - pp.x_m, ref.pose.y_m - pp.y_m), d_yaw)
            self._ref_t = t
        anchored = self.anchor.fresh(t)
        in_map = self._in_map(prior, t)
        if ref is not None and ref.pose is not None and len(seen):
            # The reference pose does not depend on the telemetry being clean.
            xn, yn = self._normalized(seen)
            self._observe_anchored(seen, xn, yn, ref.pose)
        elif prior.usable and prior.pose is not None and len(seen):
            xn, yn = self._normalized(seen)
            # In the reference's frame while anchored, else the GPS's (as without one).
            pp = in_map.pose if anchored and in_map.pose is not None else prior.pose
            self.stable.observe(seen, xn, yn, (pp.x_m, pp.y_m, pp.h_m, pp.yaw_rad))
        if self.reference is not None and not anchored:
            extra = (*extra, self._ref_reason)
        weight, source = 1.0, ""
        if ref is not None and ref.pose is not None:
            fit: tuple[Pose, int, float] | None = (ref.pose, ref.n_inliers, ref.rms_m)
        elif anchored:
            # The stable groups are in the anchor's frame; a map from earlier flights may
            # still be in their GPS's, so it comes second.
            fit = self._fit_stable() or self._fit_global()
        else:
            fit = self._fit_global()
        if fit is not None and not self._plausible(fit[0], prior):
            fit = None
        if fit is not None and prior.usable and prior.pose is not None:
            self.gps_offset.update(t, (fit[0].x_m - prior.pose.x_m, fit[0].y_m - prior.pose.y_m))
        if fit is None:
            fit = self._fit_stable()
            weight, source = 0.6, "aligned to this pass's stable groups (ground not seen before)"
            if anchored:
                # Placed in the reference's frame: as good as the map.
                weight, source = 1.0, ""
            elif fit is not None and p.use_gps_offset:
                # Stable groups are placed with this moment's GPS: move them into the map.
                dx, dy = self._fresh_offset(t)
                f0 = fit[0]
                fit = (Pose(f0.x_m + dx, f0.y_m + dy, f0.h_m, f0.yaw_rad), fit[1], fit[2])
        if fit is not None and not self._plausible(fit[0], prior):
            fit = None
        if fit is None:
            return fallback_pose(
                self.intrinsics, frame_idx, t, in_map, self.name, (*extra, "too few matched groups")
            )
        pose, n_inl, rms = fit
        problems = (*extra, *prior.problems)
        q = weight * min(1.0, n_inl / 40.0) * math.exp(-rms / (2.0 * p.ransac_thresh_m))
        if problems:
            q *= 0.8
        parts = [s for s in (source, *problems) if s]
        reason = "; ".join(parts) if parts else REASON_OK
        self._last_pose = pose
        return FramePose(
            frame_idx, t, pose, pose_homography(self.intrinsics, pose), q, reason, self.name, n_inl
        )
