"""``AlignParams``: thresholds and policies of the frame aligners (validated eagerly)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from skyquery.errors import ParamError


@dataclass(frozen=True)
class AlignParams:
    """Settings of the fast aligner and the baselines.

    Parameters
    ----------
    T_f : float
        The paper's descriptor threshold: a keypoint joins a group when the L2 distance of
        its SIFT descriptor to the group's mean descriptor is below it (OpenCV SIFT
        descriptors have norm about 512; matches are typically below 200).
    T_d_px : float
        The paper's T_d for stable groups: the LK-predicted position of a group's last
        keypoint must land within this many pixels (at the processing scale) of the keypoint.
    T_d_m : float
        The paper's T_d for global groups: stable groups whose 3-D positions are closer
        than this (metres) merge.
    link_radius_m : float
        How far (metres) from a new keypoint's predicted ground position a global group
        may be when the keypoint is matched to it (covers the GPS error of the prediction).
    sift_features : int
        Keypoints kept per key frame (OpenCV's ``nfeatures``).
    scale : float
        Processing scale: frames are resized by it before SIFT and LK.
    key_min_interval, key_max_interval : int
        Bounds of the adaptive key-frame interval, in frames.
    key_min_tracked_frac : float
        A new key frame is taken when fewer than this share of the last key frame's
        tracked groups survive LK.
    key_max_shift_frac : float
        ... or before the image would move (at the last frame's rate) by more than this
        share of its height since the last key frame (new ground enters the view).
    use_flow : bool
        False runs SIFT on every frame (the paper's "without OF optimisation").
    track_max_groups : int
        Stable groups that LK carries frame by frame between key frames (a well-spread
        subset, global-linked first); the rest wait at their key-frame position and are
        carried to the next key frame in one LK step (:mod:`skyquery.align.stable`).
    track_cap_min_interval : int
        ``track_max_groups`` applies when the last key interval was at least this many
        frames; with key frames closer together (low frame rates) every group is tracked.
    ransac_thresh_m : float
        RANSAC inlier threshold of the frame-pose fit, in ground metres.
    min_inliers : int
        Fewest RANSAC inliers for an image-based pose.
    min_global : int
        Fewest matches to global groups before the frame is aligned against them rather
        than against the current pass's stable groups.
    min_group_obs : int
        Fewest observations of a stable group before it is placed in the world.
    max_misses : int
        Key frames a stable group may go unmatched before it is closed.
    height_prior_weight : float
        Weight (in observation units) of a prior pulling a group's height to the ground
        plane, so that a group seen without parallax still has a position.
    min_keypoints : int
        Fewer SIFT keypoints than this marks a frame textureless.
    min_sharpness : float
        Variance of the Laplacian (processing scale) below which a frame counts as blurred.
    max_gap_s : float
        Telemetry samples further apart than this around a frame mark a telemetry gap.
    max_speed_mps : float
        A GPS fix implying a faster move than this since the last good fix is a GPS jump.
    max_drop_s : float
        Frames further apart than this mean frames were dropped: tracking restarts.
    max_prior_dev_m, max_prior_dev_deg : float
        An image-based pose further than this from clean telemetry (position, heading) is
        rejected as a wrong consensus (GPS is good to a few metres, compasses to degrees).
    ortho_ratio : float
        Lowe ratio test of OrthoimageSIFT matching.
    ortho_ransac_px : float
        RANSAC threshold of OrthoimageSIFT's homography, in orthoimage pixels.
    link_ratio : float
        Lowe ratio of the first, loose linking pass to global groups: the best descriptor
        among the position-gated candidates must beat the second best by this ratio.
    link_refine_radius_m : float
        Position gate of the second linking pass, made from the refined frame pose.
    relink_after_s : float
        A global group updated less than this many seconds ago is not linked to (the
        place is still held by an active stable group; see ``GlobalGroups.link``).
    prune_cell_m, prune_per_cell : float, int
        Every ``prune_every_s`` of stream time and at the end of a flight the global
        groups are thinned to at most ``prune_per_cell`` per ``prune_cell_m`` square
        (most often seen first), so they follow the area, not the time flown.
    prune_every_s : float
        Stream seconds between two thinnings during a flight.
    estimate_bias : bool
        Estimate the compass bias (image flow against the GPS course) and the GPS offset
        to the global groups per flight, and correct the telemetry with them.
    use_gps_offset : bool
        Move the poses of frames that cannot be aligned to the map (new ground, fallbacks)
        by the GPS offset last measured against the map. Off by default: a wrong
        consensus measured once is carried for ``gps_tau_s`` (measured 2026-12-12 with the
        old ``bench/align.py``).
    merge_with_offset : bool
        When a closed stable group was not linked to a global group, look for its global
        group at its position moved by the GPS offset last measured against the map (the
        averaged position stays the GPS one; see ``GlobalGroups.merge``).
    gps_offset_max_age_s : float
        The GPS offset to the map is used (``use_gps_offset``, ``merge_with_offset``)
        only this many seconds after it was last measured.
    bias_min_baseline_m : float
        Summed GPS displacement (metres) before the compass-bias estimate is applied.
    gps_tau_s : float
        Correlation time of the GPS bias: the GPS offset measured against the global
        groups is trusted for frames that cannot be aligned, decaying over this time.
    """

    T_f: float = 250.0
    T_d_px: float = 3.0
    T_d_m: float = 1.5
    link_radius_m: float = 8.0
    sift_features: int = 500
    scale: float = 0.25
    key_min_interval: int = 1
    key_max_interval: int = 30
    key_min_tracked_frac: float = 0.6
    key_max_shift_frac: float = 0.25
    use_flow: bool = True
    track_max_groups: int = 80
    track_cap_min_interval: int = 6
    ransac_thresh_m: float = 1.0
    min_inliers: int = 8
    min_global: int = 10
    min_group_obs: int = 3
    max_misses: int = 2
    height_prior_weight: float = 1.0
    min_keypoints: int = 20
    min_sharpness: float = 4.0
    max_gap_s: float = 1.0
    max_speed_mps: float = 30.0
    max_drop_s: float = 0.5
    max_prior_dev_m: float = 8.0
    max_prior_dev_deg: float = 10.0
    ortho_ratio: float = 0.8
    ortho_ransac_px: float = 4.0
    link_ratio: float = 0.9
    link_refine_radius_m: float = 2.0
    relink_after_s: float = 20.0
    prune_cell_m: float = 2.0
    prune_per_cell: int = 3
    prune_every_s: float = 30.0
    estimate_bias: bool = True
    use_gps_offset: bool = False
    merge_with_offset: bool = True
    gps_offset_max_age_s: float = 10.0
    bias_min_baseline_m: float = 150.0
    gps_tau_s: float = 120.0

    def __post_init__(self) -> None:
        positive = (
            "T_f",
            "T_d_px",
            "T_d_m",
            "link_radius_m",
            "scale",
            "ransac_thresh_m",
            "max_gap_s",
            "max_speed_mps",
            "max_drop_s",
            "max_prior_dev_m",
            "max_prior_dev_deg",
            "ortho_ransac_px",
            "link_refine_radius_m",
            "relink_after_s",
            "prune_cell_m",
            "prune_every_s",
            "bias_min_baseline_m",
            "gps_tau_s",
            "gps_offset_max_age_s",
        )
        for name in positive:
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v > 0):
                raise ParamError(f"AlignParams.{name} must be a finite number > 0, got {v!r}")
        if self.scale > 2.0:
            raise ParamError(f"AlignParams.scale must be in (0, 2], got {self.scale!r}")
        ints = (
            "sift_features",
            "key_min_interval",
            "key_max_interval",
            "min_inliers",
            "min_global",
            "min_group_obs",
            "min_keypoints",
            "prune_per_cell",
            "track_max_groups",
            "track_cap_min_interval",
        )
        for name in ints:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ParamError(f"AlignParams.{name} must be an integer >= 1, got {v!r}")
        if self.min_inliers < 3:
            raise ParamError(f"AlignParams.min_inliers must be >= 3, got {self.min_inliers!r}")
        if self.key_max_interval < self.key_min_interval:
            raise ParamError(
                "AlignParams.key_max_interval must be >= key_min_interval, got "
                f"{self.key_max_interval} < {self.key_min_interval}"
            )
        if isinstance(self.max_misses, bool) or not isinstance(self.max_misses, int):
            raise ParamError(f"AlignParams.max_misses must be an integer, got {self.max_misses!r}")
        if self.max_misses < 0:
            raise ParamError(f"AlignParams.max_misses must be >= 0, got {self.max_misses!r}")
        for name in ("key_min_tracked_frac", "key_max_shift_frac", "ortho_ratio", "link_ratio"):
            v = float(getattr(self, name))
            if not (0.0 < v <= 1.0):
                raise ParamError(f"AlignParams.{name} must be in (0, 1], got {v!r}")
        for name in ("height_prior_weight", "min_sharpness"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v >= 0):
                raise ParamError(f"AlignParams.{name} must be a finite number >= 0, got {v!r}")
