"""The joint refinement of a photo set: landmarks from chained matches, and a bundle adjustment.

The inlier matches of every photo pair are chained into ground landmarks
(:func:`chain_landmarks`). :func:`bundle_adjust` then solves every photo's
``(x, y, h, yaw)`` and two radial distortion terms shared by all photos from the
keypoints' rays (the paper's equations (1)-(2) with the ground at ``h = 0``), with the GPS
positions and EXIF heights as priors, by a robust (Huber) Levenberg-Marquardt in which the
landmarks are eliminated analytically. It is hand-written rather than SciPy's
``least_squares``; why, and the timings, are in docs/align.md ("Photo sets").

Ground control points (:class:`ControlPoints`) enter as weighted observations: a marked
pixel's ray, at the point's surveyed height above the ground plane, must land on the
surveyed point, with the marking's stated pixel noise as its standard deviation
(docs/align_gcp.md).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import PurePath

import numpy as np
from scipy import sparse
from scipy.sparse.csgraph import connected_components

from skyquery.align.gcp_file import Gcp, GcpList
from skyquery.align.photo_types import PairMatches, PhotoAlignParams, PhotoSet, ground_xy
from skyquery.arrays import FloatArray, IndexArray
from skyquery.errors import ParamError
from skyquery.geo.crs import wrap_angle_rad


@dataclass(frozen=True)
class Landmarks:
    """Observations of ground features: photo (M,), landmark (M,), full-res pixel (M, 2)."""

    photo: IndexArray
    landmark: IndexArray
    uv_px: FloatArray
    n_landmarks: int


def chain_landmarks(n_photos: int, pairs: Sequence[PairMatches]) -> Landmarks:
    """Chain the pair matches into landmarks (connected keypoints across photos).

    A chain that holds two keypoints of one photo is ambiguous and dropped.
    """
    if not pairs:
        return Landmarks(np.zeros(0, np.intp), np.zeros(0, np.intp), np.zeros((0, 2)), 0)
    n_kp = np.zeros(n_photos, dtype=np.intp)
    for pr in pairs:
        n_kp[pr.i] = max(n_kp[pr.i], int(pr.kp_i.max()) + 1)
        n_kp[pr.j] = max(n_kp[pr.j], int(pr.kp_j.max()) + 1)
    off = np.concatenate([[0], np.cumsum(n_kp)])
    a = np.concatenate([off[pr.i] + pr.kp_i for pr in pairs])
    b = np.concatenate([off[pr.j] + pr.kp_j for pr in pairs])
    uv = np.zeros((int(off[-1]), 2))
    for pr in pairs:
        uv[off[pr.i] + pr.kp_i] = pr.uv_i_px
        uv[off[pr.j] + pr.kp_j] = pr.uv_j_px
    g = sparse.coo_matrix((np.ones(len(a)), (a, b)), shape=(int(off[-1]),) * 2)
    _, label = connected_components(g, directed=False)
    nodes = np.unique(np.concatenate([a, b]))
    photo = np.searchsorted(off, nodes, side="right") - 1
    comp = label[nodes]
    # A component with two keypoints of one photo: two features merged by a bad match.
    key = comp.astype(np.int64) * n_photos + photo
    uniq, counts = np.unique(key, return_counts=True)
    bad = np.unique(uniq[counts > 1] // n_photos)
    keep = ~np.isin(comp, bad)
    comp_kept, lm = np.unique(comp[keep], return_inverse=True)
    return Landmarks(
        photo[keep].astype(np.intp), lm.astype(np.intp), uv[nodes[keep]], len(comp_kept)
    )


@dataclass(frozen=True)
class ControlPoints:
    """Ground control point observations tied to fixed, surveyed world points.

    ``photo`` (G,) is the photo of each observation, ``uv_px`` (G, 2) its marked
    full-resolution pixel, ``xy_m`` (G, 2) the surveyed point in the region frame and
    ``dz_m`` (G,) its height above the ground plane; ``sigma_px`` is the marking's
    standard deviation in full-resolution pixels.
    """

    photo: IndexArray
    uv_px: FloatArray
    xy_m: FloatArray
    dz_m: FloatArray
    sigma_px: float

    def __len__(self) -> int:
        return len(self.photo)


def control_points(
    gcp: GcpList, files: Sequence[str], sigma_px: float
) -> tuple[ControlPoints | None, IndexArray, float]:
    """The control observations of ``gcp`` (region frame) that name photos of ``files``.

    An image name matches a photo by its file name (case-insensitively when nothing
    matches exactly); a video frame names no photo. Returns the control points (None
    when no control point is seen), the photo of every observation of ``gcp`` (-1 for
    none) and the ground plane's height: the median height of the control points seen
    (of all points seen, when only check points are).

    Raises
    ------
    ParamError
        No row of ``gcp`` names a photo of ``files``.
    """
    exact = {f: i for i, f in enumerate(files)}
    by_name = {PurePath(f).name: i for i, f in enumerate(files)}
    folded = {PurePath(f).name.lower(): i for i, f in enumerate(files)}

    def find(g: Gcp) -> int:
        if g.frame is not None and _frame_of_video(g):
            return -1
        name = PurePath(g.image.replace("\\", "/")).name
        for table, key in ((exact, g.image), (by_name, name), (folded, name.lower())):
            if key in table:
                return table[key]
        return -1

    photo = np.array([find(g) for g in gcp.gcps], dtype=np.intp)
    seen = photo >= 0
    if not seen.any():
        names = sorted({g.image_name for g in gcp.gcps})
        raise ParamError(
            f"expected GCP rows naming photos of the set (e.g. {files[0]}), got none of "
            f"{len(gcp.gcps)} rows (they name {', '.join(names[:3])}"
            f"{', ...' if len(names) > 3 else ''})"
        )
    is_ctl = seen & ~np.array([g.is_check for g in gcp.gcps], dtype=bool)
    z_of = {
        g.label: g.z_m for g, m in zip(gcp.gcps, is_ctl if is_ctl.any() else seen, strict=True) if m
    }
    ground_z = float(np.median(list(z_of.values())))
    if not is_ctl.any():
        return None, photo, ground_z
    sel = [g for g, m in zip(gcp.gcps, is_ctl, strict=True) if m]
    control = ControlPoints(
        photo=photo[is_ctl],
        uv_px=np.array([[g.u_px, g.v_px] for g in sel], dtype=np.float64),
        xy_m=np.array([[g.x_m, g.y_m] for g in sel], dtype=np.float64),
        dz_m=np.array([g.z_m - ground_z for g in sel], dtype=np.float64),
        sigma_px=float(sigma_px),
    )
    return control, photo, ground_z


def _frame_of_video(g: Gcp) -> bool:
    """Whether an observation names a frame of a video (not a photo or a frame file)."""
    return g.image_name != g.image


def ray_ground_xy(
    xy_n: FloatArray, pose: FloatArray, k: FloatArray, dz_m: FloatArray
) -> FloatArray:
    """Where distorted normalised rays (N, 2) under poses (N, 4) reach heights ``dz_m`` (N,).

    The undistortion is ``(k1, k2)`` of :func:`bundle_adjust`; a point ``dz_m`` above the
    ground plane lies ``h - dz_m`` below the camera.
    """
    xd, yd = xy_n[:, 0], xy_n[:, 1]
    r2 = xd * xd + yd * yd
    f = 1.0 + k[0] * r2 + k[1] * r2 * r2
    depth = np.column_stack([pose[:, :2], pose[:, 2] - dz_m, pose[:, 3]])
    return ground_xy(depth, xd * f, yd * f)


def bundle_adjust(
    photos: PhotoSet,
    lms: Landmarks,
    yaw0_rad: FloatArray,
    params: PhotoAlignParams | None = None,
    control: ControlPoints | None = None,
    prior_scale: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Solve ``(x, y, h, yaw)`` per photo, landmarks ``(x, y)`` and distortion ``(k1, k2)``.

    The undistortion is ``xu = xd (1 + k1 r^2 + k2 r^4)`` on normalised coordinates of the
    nominal camera. Residuals, in units of their standard deviation: a keypoint's ground
    point minus its landmark over the photo's height (normalised image units, so a
    reprojection error; ``pixel_sigma_px``), the GPS position and the EXIF height minus
    the photo's, and, with ``control``, each control point observation's ray at the
    point's height minus the surveyed point over the camera's height above it
    (``control.sigma_px``, full-resolution pixels). ``prior_scale`` (N,) multiplies each
    photo's GPS and height standard deviations (a photo whose position is already known
    gets a small one).

    For given poses the best landmark is the mean of its keypoints' ground points, so
    the landmarks are eliminated (variable projection): the solver sees only the
    ``4 N + 2`` pose and lens unknowns, with a dense Jacobian, and converges in a few
    iterations where the joint sparse problem (thousands of landmarks) stalls.

    Returns ``(poses (N, 4), landmarks (L, 2), k (2,))``.
    """
    p = params or PhotoAlignParams()
    n, L = len(photos), lms.n_landmarks
    intr = photos.intrinsics
    xyn = intr.pixel_to_normalized(lms.uv_px)
    xd, yd = xyn[:, 0], xyn[:, 1]
    r2 = xd * xd + yd * yd
    pk, lk = lms.photo, lms.landmark
    m = len(pk)
    # A keypoint's standard deviation in normalised image units; a ground residual over
    # the photo's height is then in those units, so scaling the scene changes nothing.
    sig_n = p.pixel_sigma_px / float(np.mean(photos.scale_xy)) / intr.fx
    w = 1.0 / photos.alt_m[pk] ** 2
    w_lm = np.bincount(lk, weights=w, minlength=L)
    # Weighted mean of each landmark's observations, broadcast back to them: one sparse
    # (M x M) product (np.add.at over the dense Jacobian would dominate the run time).
    A = sparse.csr_matrix((w / w_lm[lk], (lk, np.arange(len(pk)))), shape=(L, len(pk)))
    B = (
        sparse.csr_matrix((np.ones(len(pk)), (np.arange(len(pk)), lk)), shape=(len(pk), L)) @ A
    ).tocsr()
    gps, alt = photos.gps_xy_m, photos.alt_m
    ps = np.ones(n) if prior_scale is None else np.asarray(prior_scale, dtype=np.float64)
    sig_g, sig_h = p.gps_sigma_m * ps, p.height_sigma_m * ps
    nk = 2 if p.fit_distortion else 0
    n_par = 4 * n + nk

    def unpack(z: FloatArray) -> tuple[FloatArray, FloatArray]:
        return z[: 4 * n].reshape(n, 4), (z[4 * n :] if nk else np.zeros(2))

    def centred(a: FloatArray) -> FloatArray:
        # Each observation's row minus its landmark's weighted mean.
        return np.asarray(a - (B @ a.reshape(len(a), -1)).reshape(a.shape), dtype=np.float64)

    def ground(z: FloatArray) -> FloatArray:
        pose, k = unpack(z)
        f = 1.0 + k[0] * r2 + k[1] * r2 * r2
        return ground_xy(pose[pk], xd * f, yd * f)

    cp = control.photo if control is not None else np.zeros(0, np.intp)
    cxy = intr.pixel_to_normalized(control.uv_px) if control is not None else np.zeros((0, 2))
    cxd, cyd = cxy[:, 0], cxy[:, 1]
    cr2 = cxd * cxd + cyd * cyd
    c_xy = control.xy_m if control is not None else np.zeros((0, 2))
    c_dz = control.dz_m if control is not None else np.zeros(0)
    sig_c = (control.sigma_px if control is not None else 1.0) / intr.fx
    mc = len(cp)

    def control_res(z: FloatArray) -> FloatArray:
        pose, k = unpack(z)
        depth = pose[cp, 2] - c_dz
        g = ray_ground_xy(cxy, pose[cp], k, c_dz)
        return np.asarray((g - c_xy) / (depth * sig_c)[:, None], dtype=np.float64)

    def fun(z: FloatArray) -> FloatArray:
        pose, _ = unpack(z)
        g = ground(z)
        r_obs = centred(g) / (pose[pk, 2:3] * sig_n)
        r_gps = (pose[:, :2] - gps) / sig_g[:, None]
        r_h = (pose[:, 2] - alt) / sig_h
        return np.concatenate([r_obs.ravel(), r_gps.ravel(), r_h, control_res(z).ravel()])

    def control_jac(z: FloatArray) -> FloatArray:
        pose, k = unpack(z)
        f = 1.0 + k[0] * cr2 + k[1] * cr2 * cr2
        xu, yu = cxd * f, cyd * f
        depth = pose[cp, 2] - c_dz
        rc, cb = np.arange(mc), 4 * cp
        D = _ray_jacobian(cp, xu, yu, cxd, cyd, cr2, depth, pose[cp, 3], n_par, nk)
        e = ray_ground_xy(cxy, pose[cp], k, c_dz) - c_xy
        J = D / (depth * sig_c)[:, None, None]
        J[rc, :, cb + 2] -= e / (depth * depth * sig_c)[:, None]
        return J.reshape(2 * mc, n_par)

    rows = np.arange(m)

    def jac(z: FloatArray) -> FloatArray:
        pose, k = unpack(z)
        f = 1.0 + k[0] * r2 + k[1] * r2 * r2
        xu, yu = xd * f, yd * f
        h = pose[pk, 2]
        cb = 4 * pk
        D = _ray_jacobian(pk, xu, yu, xd, yd, r2, h, pose[pk, 3], n_par, nk)
        e = centred(ground(z))
        J_obs = centred(D) / (h * sig_n)[:, None, None]
        J_obs[rows, :, cb + 2] -= e / (h * h * sig_n)[:, None]
        J_pri = np.zeros((3 * n, n_par))
        i = np.arange(n)
        J_pri[2 * i, 4 * i] = 1.0 / sig_g
        J_pri[2 * i + 1, 4 * i + 1] = 1.0 / sig_g
        J_pri[2 * n + i, 4 * i + 2] = 1.0 / sig_h
        return np.vstack([J_obs.reshape(2 * m, n_par), J_pri, control_jac(z)])

    x0 = np.concatenate([np.column_stack([gps, alt, yaw0_rad]).ravel(), np.zeros(nk)])
    z = _huber_lm(fun, jac, x0, p.huber_sigmas)
    pose, k = unpack(z)
    pose = pose.copy()
    pose[:, 3] = wrap_angle_rad(pose[:, 3])
    lm = np.asarray((A @ ground(z)), dtype=np.float64)
    return pose, lm, np.asarray(k, dtype=np.float64)


def _ray_jacobian(
    photo: IndexArray,
    xu: FloatArray,
    yu: FloatArray,
    xd: FloatArray,
    yd: FloatArray,
    r2: FloatArray,
    depth: FloatArray,
    yaw: FloatArray,
    n_par: int,
    nk: int,
) -> FloatArray:
    """d(ground point)/d(unknowns) of rays (M, 2, n_par): the photo's ``(x, y, h, yaw)`` and
    the ``nk`` distortion terms (last), for undistorted rays ``(xu, yu)`` of distorted
    ``(xd, yd)`` (``r2`` their squared radius) at ``depth`` below the camera."""
    s, c = np.sin(yaw), np.cos(yaw)
    D = np.zeros((len(photo), 2, n_par))
    rows, cb = np.arange(len(photo)), 4 * photo
    D[rows, 0, cb] = 1.0
    D[rows, 1, cb + 1] = 1.0
    D[rows, 0, cb + 2] = s * xu - c * yu
    D[rows, 1, cb + 2] = -c * xu - s * yu
    D[rows, 0, cb + 3] = depth * (c * xu + s * yu)
    D[rows, 1, cb + 3] = depth * (s * xu - c * yu)
    k0 = n_par - nk
    for j, t in enumerate((r2, r2 * r2)[:nk]):
        dxu, dyu = xd * t, yd * t
        D[:, 0, k0 + j] = depth * (s * dxu - c * dyu)
        D[:, 1, k0 + j] = depth * (-c * dxu - s * dyu)
    return D


def _huber_lm(
    fun: Callable[[FloatArray], FloatArray],
    jac: Callable[[FloatArray], FloatArray],
    x0: FloatArray,
    delta: float,
    max_iter: int = 50,
) -> FloatArray:
    """Levenberg-Marquardt on the Huber cost, by reweighted normal equations.

    The unknowns are few (``4 N + 2``) and the residuals many, so the small normal
    matrix is cheap where SciPy's dense solver factors the whole Jacobian each step.
    """

    def cost(r: FloatArray) -> float:
        a = np.abs(r)
        return float(np.sum(np.where(a <= delta, 0.5 * r * r, delta * (a - 0.5 * delta))))

    z = x0.copy()
    r = fun(z)
    c = cost(r)
    lam = 1e-3
    for _ in range(max_iter):
        J = jac(z)
        w = np.minimum(1.0, delta / np.maximum(np.abs(r), 1e-12))
        H = J.T @ (J * w[:, None])
        g = J.T @ (w * r)
        d = np.maximum(np.diag(H), 1e-12)
        for _ in range(10):
            step = np.linalg.solve(H + lam * np.diag(d), -g)
            r_new = fun(z + step)
            c_new = cost(r_new)
            if c_new < c:
                break
            lam *= 4.0
        else:
            return z
        z, r = z + step, r_new
        done = c - c_new < 1e-9 * c
        c = c_new
        lam = max(lam / 3.0, 1e-9)
        if done:
            break
    return z


# ----- the pipeline -----------------------------------------------------------------------
