"""Aligning a set of overlapping nadir photos with EXIF GPS and no heading.

The steps (:func:`align_photos`):

1. **Photos and camera.** :func:`load_photos` reads the EXIF GPS of every JPEG
   (:func:`skyquery.flight.telemetry.read_photos`), puts the positions in a region frame
   anchored at their mean, decodes each photo at the processing scale and builds the
   camera from the EXIF focal length and the sensor width of the camera model
   (:data:`SENSOR_WIDTH_MM`): ``fx = width_px * focal_mm / sensor_width_mm``. For the DJI
   FC350 (Inspire 1: 3.61 mm lens, 1/2.3" sensor 6.17 x 4.55 mm) at 2400 px that is
   ``2400 * 3.61 / 6.17 = 1404.2 px``, so 8.5 cm/px from 120 m.
2. **Pair matches.** SIFT keypoints per photo; every pair of photos whose GPS positions
   are close enough to overlap is matched (Lowe ratio test, then a RANSAC homography);
   the inliers are kept, with the pair's relative rotation from a similarity fit to them.
3. **Headings.** The direction of flight between consecutive photos gives each photo's
   heading up to the 180 degrees of a lawn-mower line (:func:`track_headings`). The image
   matches resolve it: a pair's matches say where photo ``j``'s centre lies in photo
   ``i``'s image, and the GPS says where it lies in the world, so the two directions give
   photo ``i``'s full heading (:func:`estimate_headings`).
4. **Joint refinement.** The inlier matches are chained into landmarks on the ground
   plane. A small bundle adjustment (:func:`skyquery.align.photo_ba.bundle_adjust`, a
   robust Levenberg-Marquardt with the landmarks eliminated) solves every photo's
   ``(x, y, h, yaw)`` and every landmark's ``(x, y)`` from the keypoints' rays (the
   paper's equations (1)-(2) with the ground at ``h = 0``), with the GPS positions and
   EXIF heights as priors. Two radial distortion terms shared by all photos are solved
   with them: the FC350's wide lens bends its corners by many pixels, which no pose can
   absorb. Ground control points (``gcp=``, :mod:`skyquery.align.gcp_file`) join it: each
   marked pixel is one more observation, tied to its surveyed point and weighted by the
   stated marking noise; :mod:`skyquery.align.gcp_report` reports their residuals and the
   check points' errors (docs/align_gcp.md).

The flat ground leaves only ``h / fx`` observable, so the solved heights against the EXIF
heights check the focal length: :attr:`PhotoAlignment.fx_scale` is the focal length that
the matches imply over the nominal one.

Consistency (:func:`consistency_m`): each inlier match is one ground feature seen in two
photos; projected through each photo's pose it lands at two world points, and their
distance measures the alignment.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt
from PIL import Image as PILImage

from skyquery.align.gcp_file import GcpList, read_gcp_list
from skyquery.align.photo_ba import bundle_adjust, chain_landmarks, control_points
from skyquery.align.photo_types import (
    PairMatches,
    PhotoAlignParams,
    PhotoSet,
    distortion_to_opencv,
    ground_xy,
    undistort_terms,
)
from skyquery.align.pose import ground_points
from skyquery.arrays import FloatArray, Image, IndexArray
from skyquery.errors import ParamError, VideoError
from skyquery.flight.telemetry.exif import read_photos
from skyquery.geo.camera import Camera, Intrinsics, Pose
from skyquery.geo.crs import Region

#: Sensor widths (mm) of camera models, keyed by the EXIF ``Model``.
SENSOR_WIDTH_MM: dict[str, float] = {
    "FC350": 6.17,  # DJI Inspire 1 X3, 1/2.3" (6.17 x 4.55 mm)
    "FC300S": 6.17,  # DJI Phantom 3 Advanced, 1/2.3"
    "FC300X": 6.17,  # DJI Phantom 3 Professional, 1/2.3"
    "FC330": 6.17,  # DJI Phantom 4, 1/2.3"
    "FC6310": 13.2,  # DJI Phantom 4 Pro, 1"
}

#: Full-frame width (mm) behind EXIF ``FocalLengthIn35mmFilm``.
FULL_FRAME_WIDTH_MM = 36.0

_MODEL, _FOCAL, _FOCAL_35 = 0x0110, 0x920A, 0xA405

#: Quality of a photo aligned without image matches (its telemetry pose).
DIRECT_QUALITY = 0.3


@dataclass(frozen=True)
class HeadingEstimate:
    """Per-photo headings (radians, CCW from east).

    ``track_rad`` is the direction of flight; ``image_rad`` the heading from the image
    matches and GPS (NaN for a photo without matches); ``flipped`` says where the images
    turned the track heading by 180 degrees, giving ``resolved_rad``; ``yaw_rad`` is the
    starting heading of the refinement: ``resolved_rad`` where it is within
    ``max_track_dev_deg`` of ``image_rad`` (``from_track``), else ``image_rad``.
    """

    track_rad: FloatArray
    image_rad: FloatArray
    flipped: npt.NDArray[np.bool_]
    resolved_rad: FloatArray
    from_track: npt.NDArray[np.bool_]
    yaw_rad: FloatArray


@dataclass(frozen=True, eq=False)
class PhotoAlignment:
    """The result of :func:`align_photos`.

    ``poses``/``intrinsics`` are ours (refined, with the solved distortion);
    ``direct_poses``/``direct_intrinsics`` are DirectGeoRef's (GPS, EXIF height, the
    resolved track heading, the nominal pinhole camera). ``quality`` is in [0, 1] and
    ``reason`` says why a photo fell back; ``n_obs`` counts each photo's landmark
    observations and ``rms_px`` their final residual (processing-scale pixels).
    ``undistort_k`` is the solved undistortion ``(k1, k2)`` of the bundle adjustment.

    With ground control points, ``gcp`` is the list in the photo set's region frame,
    ``gcp_photo`` the photo of each of its observations (-1: not a photo of the set) and
    ``ground_z_m`` the ground plane's height in the list's vertical datum (the median
    height of the control points), and ``gcp_sigma_px`` the stated pixel noise they were
    weighted with; :mod:`skyquery.align.gcp_report` reports on them.
    """

    photos: PhotoSet
    pairs: list[PairMatches]
    headings: HeadingEstimate
    poses: list[Pose]
    intrinsics: Intrinsics
    direct_poses: list[Pose]
    direct_intrinsics: Intrinsics
    quality: FloatArray
    reason: tuple[str, ...]
    n_obs: IndexArray
    rms_px: float
    fx_scale: float
    undistort_k: FloatArray = field(default_factory=lambda: np.zeros(2))
    gcp: GcpList | None = None
    gcp_photo: IndexArray = field(default_factory=lambda: np.zeros(0, np.intp))
    ground_z_m: float = 0.0
    gcp_sigma_px: float = 1.0

    def H_img_to_world(self, direct: bool = False) -> FloatArray:
        """Stacked (N, 3, 3) undistorted-pixel-to-ground homographies."""
        intr = self.direct_intrinsics if direct else self.intrinsics
        poses = self.direct_poses if direct else self.poses
        return np.stack([Camera(intr, p).H_img_to_world() for p in poses])


# ----- photos and camera ------------------------------------------------------------------


def photo_intrinsics(
    width_px: int, height_px: int, focal_mm: float, sensor_width_mm: float
) -> Intrinsics:
    """An ideal camera from the lens and sensor: ``fx = width_px * focal_mm / sensor_width_mm``.

    Examples
    --------
    >>> round(photo_intrinsics(2400, 1800, 3.61, 6.17).fx, 1)  # DJI FC350
    1404.2
    """
    if not (focal_mm > 0 and sensor_width_mm > 0):
        raise ParamError(
            f"focal length and sensor width must be > 0 mm, got {focal_mm!r} and "
            f"{sensor_width_mm!r}"
        )
    fx = width_px * focal_mm / sensor_width_mm
    K = np.array([[fx, 0.0, width_px / 2.0], [0.0, fx, height_px / 2.0], [0.0, 0.0, 1.0]])
    return Intrinsics(width_px, height_px, K)


def exif_intrinsics(path: Path) -> Intrinsics:
    """The camera of one JPEG from its EXIF model, focal length and size."""
    try:
        with PILImage.open(path) as im:
            w, h = im.size
            exif = im.getexif()
            sub = exif.get_ifd(0x8769)
    except OSError as e:
        raise VideoError(f"{path}: expected a readable JPEG, got {e}") from e
    model = str(exif.get(_MODEL, "")).strip("\x00 ")
    focal = float(sub.get(_FOCAL, 0.0) or 0.0)
    if focal > 0 and model in SENSOR_WIDTH_MM:
        return photo_intrinsics(w, h, focal, SENSOR_WIDTH_MM[model])
    f35 = float(sub.get(_FOCAL_35, 0.0) or 0.0)
    if f35 > 0:
        return photo_intrinsics(w, h, f35, FULL_FRAME_WIDTH_MM)
    raise ParamError(
        f"{path}: expected an EXIF focal length of a known camera model "
        f"({', '.join(SENSOR_WIDTH_MM)}) or a 35 mm equivalent, found model {model!r}, "
        f"focal length {focal} mm"
    )


def load_photos(path: str | Path, params: PhotoAlignParams | None = None) -> PhotoSet:
    """Read a folder of geotagged JPEGs (EXIF GPS, no heading needed)."""
    p = params or PhotoAlignParams()
    root = Path(path)
    pt = read_photos(root)
    if len(pt.files) < 2:
        # Alignment is by matches between photos: one photo has none, and its report
        # would be NaN throughout.
        raise ParamError(
            f"expected at least 2 geotagged photos in {root} (photos are aligned by "
            f"matching them with each other), got {len(pt.files)}"
        )
    tel = pt.telemetry
    if not np.all(np.isfinite(tel.alt_m)) or np.any(tel.alt_m <= 0):
        raise ParamError(
            f"{root}: expected an EXIF height above take-off > 0 m on every photo, got "
            f"{np.round(tel.alt_m, 1).tolist()}"
        )
    region = Region(root.name or "photos", float(np.mean(tel.lon)), float(np.mean(tel.lat)))
    x, y = region.to_local(tel.lon, tel.lat)
    intr = exif_intrinsics(root / pt.files[0] if root.is_dir() else root)
    images = [_decode(root / f if root.is_dir() else root, p.scale) for f in pt.files]
    shapes = {im.shape for im in images}
    if len(shapes) != 1:
        raise VideoError(f"{root}: expected photos of one size, got sizes {sorted(shapes)}")
    hh, ww = images[0].shape[:2]
    return PhotoSet(
        root=root,
        files=pt.files,
        region=region,
        t=np.asarray(tel.t, dtype=np.float64),
        gps_xy_m=np.column_stack([x, y]),
        alt_m=np.asarray(tel.alt_m, dtype=np.float64),
        intrinsics=intr,
        images=images,
        scale_xy=np.array([ww / intr.width_px, hh / intr.height_px]),
    )


def _decode(path: Path, scale: float) -> Image:
    # JPEG decoding at 1/2, 1/4 or 1/8 is several times faster than decoding and resizing.
    reduced = {0.5: cv2.IMREAD_REDUCED_COLOR_2, 0.25: cv2.IMREAD_REDUCED_COLOR_4}
    reduced[0.125] = cv2.IMREAD_REDUCED_COLOR_8
    flag = reduced.get(scale, cv2.IMREAD_COLOR)
    img = cv2.imread(str(path), flag)
    if img is None:
        raise VideoError(f"{path}: expected a readable JPEG, could not decode it")
    if scale not in reduced and scale != 1.0:
        img = cv2.resize(img, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(img)


# ----- pair matches -----------------------------------------------------------------------

#: The seed of OpenCV's generator for the pairs' RANSAC (see :func:`match_pairs`).
RANSAC_SEED = 0


def candidate_pairs(photos: PhotoSet, overlap_frac: float) -> list[tuple[int, int]]:
    """Pairs ``i < j`` whose GPS positions are close enough for their photos to overlap."""
    intr = photos.intrinsics
    side_m = float(np.median(photos.alt_m)) * max(intr.width_px, intr.height_px) / intr.fx
    d = np.hypot(*(photos.gps_xy_m[:, None, :] - photos.gps_xy_m[None, :, :]).transpose(2, 0, 1))
    i, j = np.nonzero(np.triu(d < overlap_frac * side_m, k=1))
    return list(zip(i.tolist(), j.tolist(), strict=True))


def match_pairs(photos: PhotoSet, params: PhotoAlignParams | None = None) -> list[PairMatches]:
    """SIFT + ratio test + RANSAC homography between every overlapping pair.

    OpenCV's RANSAC draws from one process-wide generator; it is seeded here
    (``RANSAC_SEED``) so that a photo set's matches, and so its alignment, do not depend
    on what else the process ran before.
    """
    p = params or PhotoAlignParams()
    cv2.setRNGSeed(RANSAC_SEED)
    sift = cv2.SIFT_create(nfeatures=p.sift_features)  # type: ignore[attr-defined]
    kps: list[tuple[FloatArray, npt.NDArray[np.float32]]] = []
    for img in photos.images:
        gray = img if img.ndim == 2 else cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
        k, d = sift.detectAndCompute(gray, None)
        xy = np.asarray(cv2.KeyPoint_convert(k), dtype=np.float64).reshape(-1, 2) + 0.5  # type: ignore[attr-defined]
        kps.append((xy, np.zeros((0, 128), np.float32) if d is None else d))
    S = np.diag([*photos.scale_xy, 1.0])
    S_inv = np.diag([*(1.0 / photos.scale_xy), 1.0])
    flann = cv2.FlannBasedMatcher({"algorithm": 1, "trees": 4}, {"checks": 64})
    out: list[PairMatches] = []
    for i, j in candidate_pairs(photos, p.overlap_frac):
        (xi, di), (xj, dj) = kps[i], kps[j]
        if len(di) < p.min_inliers or len(dj) < p.min_inliers:
            continue
        knn = flann.knnMatch(di, dj, k=2)
        good = np.array(
            [
                (m[0].queryIdx, m[0].trainIdx)
                for m in knn
                if len(m) == 2 and m[0].distance < p.ratio * m[1].distance
            ],
            dtype=np.intp,
        ).reshape(-1, 2)
        if len(good) < p.min_inliers:
            continue
        src, dst = xi[good[:, 0]], xj[good[:, 1]]
        H, inl = cv2.findHomography(src, dst, cv2.RANSAC, p.ransac_px, maxIters=2000)
        if H is None or inl is None or int(inl.sum()) < p.min_inliers:
            continue
        m = inl.ravel().astype(bool)
        # The relative rotation, with y pointing up so that it adds to CCW headings.
        M, _ = cv2.estimateAffinePartial2D(
            src[m] * [1.0, -1.0], dst[m] * [1.0, -1.0], method=cv2.LMEDS
        )
        if M is None:
            continue
        scale = math.hypot(float(M[0, 0]), float(M[1, 0]))
        if not (0.7 < scale < 1.4):  # photos from one height: anything else is a false match
            continue
        out.append(
            PairMatches(
                i,
                j,
                good[m, 0],
                good[m, 1],
                photos.to_full_px(src[m]),
                photos.to_full_px(dst[m]),
                np.asarray(S_inv @ H @ S, dtype=np.float64),
                math.atan2(float(M[1, 0]), float(M[0, 0])),
            )
        )
    return out


# ----- headings ---------------------------------------------------------------------------


def _wrap(a: npt.ArrayLike) -> FloatArray:
    return np.asarray((np.asarray(a, dtype=np.float64) + np.pi) % (2 * np.pi) - np.pi)


def track_headings(xy_m: FloatArray, t_s: FloatArray) -> FloatArray:
    """The direction of flight at each photo (radians CCW from east).

    A photo's heading is the direction to its next photo or from its previous one,
    whichever is closer in time: along a survey line photos come at a steady interval,
    and a turn onto the next line takes longer.

    Examples
    --------
    >>> xy = np.array([[0.0, 0.0], [40.0, 0.0], [40.0, 40.0], [0.0, 40.0]])
    >>> np.round(np.degrees(track_headings(xy, np.array([0.0, 9.0, 30.0, 39.0])))).tolist()
    [0.0, 0.0, 180.0, 180.0]
    """
    n = len(xy_m)
    if n < 2:
        return np.full(n, math.pi / 2)
    d = np.diff(xy_m, axis=0)
    ang = np.arctan2(d[:, 1], d[:, 0])
    dt = np.diff(t_s)
    fwd = np.concatenate([ang, ang[-1:]])
    bwd = np.concatenate([ang[:1], ang])
    dt_f = np.concatenate([dt, [np.inf]])
    dt_b = np.concatenate([[np.inf], dt])
    return np.asarray(np.where(dt_f <= dt_b, fwd, bwd), dtype=np.float64)


def _circmean(angles: FloatArray, weights: FloatArray) -> float:
    return math.atan2(
        float(np.sum(weights * np.sin(angles))), float(np.sum(weights * np.cos(angles)))
    )


def estimate_headings(
    photos: PhotoSet, pairs: Sequence[PairMatches], max_track_dev_deg: float = 30.0
) -> HeadingEstimate:
    """Headings from the track, with the 180-degree ambiguity resolved by the images.

    For a pair ``(i, j)``, where photo ``j``'s centre falls in photo ``i`` (through the
    pair's homography) points, in photo ``i``'s image, towards photo ``j``; the
    GPS gives the same direction in the world. Their difference is photo ``i``'s heading
    (and, through the pair's relative rotation, photo ``j``'s). Each photo's image heading
    is the circular mean over its pairs, weighted by the GPS baseline (a short baseline
    gives a poor direction).
    """
    n = len(photos)
    intr = photos.intrinsics
    track = track_headings(photos.gps_xy_m, photos.t)
    est: list[list[tuple[float, float]]] = [[] for _ in range(n)]
    for pr in pairs:
        base = photos.gps_xy_m[pr.j] - photos.gps_xy_m[pr.i]
        b = float(np.hypot(*base))
        if b < 1.0:
            continue
        # Where photo j's centre falls in photo i, through the pair's homography.
        cj = np.linalg.solve(pr.H_i_to_j, [intr.cx, intr.cy, 1.0])
        off = cj[:2] / cj[2] - [intr.cx, intr.cy]
        img_dir = math.atan2(-float(off[1]), float(off[0]))  # y up
        world_dir = math.atan2(float(base[1]), float(base[0]))
        # In image i (y up), the heading is +90 deg: world = img rotated by (yaw_i - 90).
        yaw_i = world_dir - img_dir + math.pi / 2
        w = b * min(len(pr), 200)
        est[pr.i].append((yaw_i, w))
        est[pr.j].append((yaw_i - pr.rot_rad, w))
    image = np.full(n, np.nan)
    for k in range(n):
        if est[k]:
            a = np.array(est[k])
            image[k] = _circmean(a[:, 0], a[:, 1])
    image = np.where(np.isfinite(image), _wrap(image), np.nan)
    dev = np.abs(_wrap(image - track))
    flipped = np.isfinite(image) & (dev > math.pi / 2)
    resolved = _wrap(track + np.where(flipped, math.pi, 0.0))
    far = np.abs(_wrap(resolved - image)) > math.radians(max_track_dev_deg)
    yaw = np.where(far, image, resolved)
    return HeadingEstimate(track, image, flipped, resolved, ~far, np.asarray(yaw, dtype=np.float64))


# ----- landmarks and the bundle adjustment ------------------------------------------------


def align_photos(
    path: str | Path,
    params: PhotoAlignParams | None = None,
    gcp: GcpList | str | Path | None = None,
) -> PhotoAlignment:
    """Align a folder of overlapping nadir photos with EXIF GPS (see the module docstring).

    ``gcp`` is a gcp_list.txt (a path, read into the photo set's region) or a
    :class:`~skyquery.align.gcp_file.GcpList`: its control points join the joint
    refinement as weighted observations (``params.gcp_sigma_px``); its check points
    (labels ``chk...``) are left out, for :func:`skyquery.align.gcp_report.gcp_report`.

    Examples
    --------
    >>> al = align_photos("toledo_photos/", gcp="toledo_photos/gcp_list.txt")  # doctest: +SKIP
    >>> al.poses[0].yaw_rad, al.quality[0]  # doctest: +SKIP
    """
    p = params or PhotoAlignParams()
    photos = load_photos(path, p)
    if isinstance(gcp, str | Path):
        gcp = read_gcp_list(gcp, photos.region)
    pairs = match_pairs(photos, p)
    return align_loaded(photos, pairs, p, gcp=gcp)


def align_loaded(
    photos: PhotoSet,
    pairs: list[PairMatches],
    params: PhotoAlignParams | None = None,
    gcp: GcpList | None = None,
) -> PhotoAlignment:
    """:func:`align_photos` on photos already loaded and matched."""
    p = params or PhotoAlignParams()
    if gcp is not None:
        gcp = gcp.in_region(photos.region)
        control, gcp_photo, ground_z = control_points(gcp, photos.files, p.gcp_sigma_px)
    else:
        control, gcp_photo, ground_z = None, np.zeros(0, np.intp), 0.0
    extra = (np.zeros(2), gcp, gcp_photo, ground_z, p.gcp_sigma_px)
    n = len(photos)
    intr = photos.intrinsics
    heads = estimate_headings(photos, pairs, p.max_track_dev_deg)
    direct = [
        Pose(float(x), float(y), float(h), float(a))
        for (x, y), h, a in zip(photos.gps_xy_m, photos.alt_m, heads.resolved_rad, strict=True)
    ]
    lms = chain_landmarks(n, pairs)
    n_obs = np.bincount(lms.photo, minlength=n).astype(np.intp)
    if lms.n_landmarks == 0:
        return PhotoAlignment(
            photos, pairs, heads, direct, intr, direct, intr,
            np.full(n, DIRECT_QUALITY), ("no image matches; telemetry pose",) * n,
            n_obs, float("nan"), 1.0, *extra,
        )  # fmt: skip
    pose, _, k = bundle_adjust(photos, lms, heads.yaw_rad, p, control)
    # The residual of each observation at the solution, in processing-scale pixels.
    xyn = intr.pixel_to_normalized(lms.uv_px)
    r2, r4 = undistort_terms(xyn[:, 0], xyn[:, 1])
    f = 1.0 + k[0] * r2 + k[1] * r4
    g = ground_xy(pose[lms.photo], xyn[:, 0] * f, xyn[:, 1] * f)
    lm = np.zeros((lms.n_landmarks, 2))
    np.add.at(lm, lms.landmark, g)
    lm /= np.bincount(lms.landmark, minlength=lms.n_landmarks)[:, None]
    res_px = (
        np.hypot(*(g - lm[lms.landmark]).T)
        * intr.fx
        * float(np.mean(photos.scale_xy))
        / pose[lms.photo, 2]
    )
    rms = float(np.sqrt(np.median(res_px**2)))
    r_max = float(np.max(np.hypot(*intr.pixel_to_normalized([[0.0, 0.0]]).T)))
    ours_intr = Intrinsics(
        intr.width_px, intr.height_px, intr.K, distortion_to_opencv(k, r_max * 1.05)
    )
    poses, quality, reason = [], np.zeros(n), []
    for i in range(n):
        if n_obs[i] == 0:
            poses.append(direct[i])
            quality[i] = DIRECT_QUALITY
            reason.append("no image matches; telemetry pose")
            continue
        x, y, h, a = (float(v) for v in pose[i])
        poses.append(Pose(x, y, h, a))
        quality[i] = min(1.0, n_obs[i] / 300.0)
        reason.append("ok")
    fx_scale = float(np.median(photos.alt_m[n_obs > 0] / pose[n_obs > 0, 2]))
    return PhotoAlignment(
        photos, pairs, heads, poses, ours_intr, direct, intr, quality, tuple(reason),
        n_obs, rms, fx_scale, k, *extra[1:],
    )  # fmt: skip


# ----- consistency ------------------------------------------------------------------------


def project_px(intr: Intrinsics, pose: Pose, uv_px: FloatArray) -> FloatArray:
    """Observed full-resolution pixels to the ground under a nadir pose (N, 2)."""
    xyn = intr.pixel_to_normalized(uv_px)
    return ground_points(xyn[:, 0], xyn[:, 1], pose)


def consistency_m(
    pairs: Sequence[PairMatches], intr: Intrinsics, poses: Sequence[Pose]
) -> FloatArray:
    """For every inlier match, the distance between its two world projections (metres)."""
    if not pairs:
        return np.zeros(0)
    return np.concatenate(
        [
            np.hypot(
                *(
                    project_px(intr, poses[pr.i], pr.uv_i_px)
                    - project_px(intr, poses[pr.j], pr.uv_j_px)
                ).T
            )
            for pr in pairs
        ]
    )
