"""The constant-velocity box Kalman filter of SORT, batched over many tracks at once.

The state of one track is ``[u, v, s, r, u', v', s']``: the box centre ``(u, v)``, its
area ``s`` (SORT calls it the scale), its aspect ratio ``r = w / h`` (held constant), and
the velocities of the first three. The measurement is ``[u, v, s, r]``. Every constant
below is the published SORT's (Bewley et al. 2016, ``KalmanBoxTracker``), so the filter
reproduces it; all functions work on stacked arrays of ``n`` tracks, ``x`` of shape
``(n, 7)`` and ``P`` of shape ``(n, 7, 7)``.

Units: the boxes may be pixels or metres (the engine passes world boxes in metres); the
noise constants are unitless numbers taken as they are, in whatever unit the boxes use.
"""

from __future__ import annotations

import numpy as np

from skyquery.arrays import FloatArray

#: State transition: position += velocity, for u, v and s.
F = np.eye(7)
F[0, 4] = F[1, 5] = F[2, 6] = 1.0
#: Measurement matrix: the first four state entries are observed.
H = np.eye(4, 7)
#: Measurement noise, ``R[2:, 2:] *= 10`` on filterpy's identity.
R = np.diag([1.0, 1.0, 10.0, 10.0])
#: Process noise, ``Q[-1, -1] *= 0.01`` then ``Q[4:, 4:] *= 0.01`` on the identity.
Q = np.diag([1.0, 1.0, 1.0, 1.0, 0.01, 0.01, 0.0001])
#: Initial covariance, ``P[4:, 4:] *= 1000`` (unobserved velocities) then ``P *= 10``.
P0 = np.diag([10.0, 10.0, 10.0, 10.0, 10000.0, 10000.0, 10000.0])
_I7 = np.eye(7)
_R_DIAG = np.diagonal(R).copy()


def xyxy_to_z(xyxy: FloatArray) -> FloatArray:
    """Boxes ``(n, 4)`` as ``x1, y1, x2, y2`` to measurements ``(n, 4)`` ``u, v, s, r``."""
    wh = xyxy[:, 2:] - xyxy[:, :2]
    z = np.empty((len(xyxy), 4))
    z[:, :2] = xyxy[:, :2] + wh / 2.0
    z[:, 2] = wh[:, 0] * wh[:, 1]
    z[:, 3] = wh[:, 0] / wh[:, 1]
    return z


def x_to_xyxy(x: FloatArray) -> FloatArray:
    """States ``(n, >=4)`` to boxes ``(n, 4)``; a negative area gives a NaN box, as in SORT."""
    half = np.empty((len(x), 2))
    sr = x[:, 2] * x[:, 3]
    if (sr > 0).all():
        w = np.sqrt(sr, out=half[:, 0])
        np.divide(x[:, 2], w, out=half[:, 1])
    else:
        with np.errstate(invalid="ignore", divide="ignore"):
            w = np.sqrt(sr, out=half[:, 0])
            np.divide(x[:, 2], w, out=half[:, 1])
    half /= 2.0
    out = np.empty((len(x), 4))
    np.subtract(x[:, :2], half, out=out[:, :2])
    np.add(x[:, :2], half, out=out[:, 2:])
    return out


def initiate(z: FloatArray) -> tuple[FloatArray, FloatArray]:
    """New tracks from measurements ``z`` ``(k, 4)``: zero velocity, covariance ``P0``."""
    x = np.zeros((len(z), 7))
    x[:, :4] = z
    return x, np.broadcast_to(P0, (len(z), 7, 7)).copy()


def predict(x: FloatArray, P: FloatArray) -> tuple[FloatArray, FloatArray]:
    """One constant-velocity step for every track, with SORT's area clamp.

    When ``s + s' <= 0`` the area velocity is zeroed first, so that the area cannot turn
    negative. Returns new arrays; the inputs are not modified.
    """
    x = x.copy()
    x[x[:, 6] + x[:, 2] <= 0, 6] = 0.0
    x[:, :3] += x[:, 4:]
    # F P F^T + Q without the products by 0 and 1 (the same sums, so the same bits):
    # F adds the velocity rows onto the position rows, F^T the columns.
    P = P.copy()
    P[:, :3, :] += P[:, 4:, :]
    P[:, :, :3] += P[:, :, 4:]
    P += Q
    return x, P


def update(x: FloatArray, P: FloatArray, z: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The Kalman update of tracks ``x, P`` with measurements ``z`` ``(k, 4)`` (Joseph form).

    Same algebra as filterpy's ``KalmanFilter.update``: ``S = H P H^T + R``,
    ``K = P H^T S^-1``, ``x += K (z - H x)``, ``P = (I-KH) P (I-KH)^T + K R K^T``.
    """
    PHT = P[:, :, :4]
    # S = H P H^T + R is diagonal: SORT's P only couples each of u, v, s with its own
    # velocity (P0, Q and R are diagonal and F adds a velocity onto its own position), so
    # dividing by its diagonal is the product with its inverse.
    S_diag = np.diagonal(PHT[:, :4, :], axis1=1, axis2=2) + _R_DIAG
    K = PHT / S_diag[:, None, :]
    y = z - x[:, :4]
    x = x + (K @ y[:, :, None])[:, :, 0]
    I_KH = _I7 - K @ H
    P = I_KH @ P @ I_KH.transpose(0, 2, 1) + (K * _R_DIAG) @ K.transpose(0, 2, 1)
    return x, P


#: Rows of a block state (see :func:`block_initiate`).
BLOCK_ROWS = 24
_QP = np.diagonal(Q)[:4, None].copy()
_QV = np.append(np.diagonal(Q)[4:], 0.0)[:, None]
_R4 = _R_DIAG[:, None]


def block_initiate(z: FloatArray) -> FloatArray:
    """New tracks from ``z`` ``(k, 4)`` as block states ``(24, k)``, one column a track.

    SORT's covariance stays block-diagonal: each of ``u, v, s`` is coupled only with its
    own velocity, and ``r`` with nothing. The rows hold, four each for ``u, v, s, r``:
    the position (0-3), the velocity (4-7), then the 2x2 blocks ``P_pp`` (8-11),
    ``P_pv`` (12-15), ``P_vp`` (16-19) and ``P_vv`` (20-23). ``r`` has no velocity: its
    velocity and its ``P_pv, P_vp, P_vv`` are zeros that stay zero. :func:`block_predict`
    and :func:`block_update` give bit for bit the numbers of :func:`predict` and
    :func:`update` (the products by the zeros of the full matrices are exact).
    """
    out = np.zeros((BLOCK_ROWS, len(z)))
    out[:4] = z.T
    out[8:12] = np.diagonal(P0)[:4, None]
    out[20:23] = np.diagonal(P0)[4:, None]
    return out


def block_predict(st: FloatArray) -> None:
    """:func:`predict` on block states ``(24, n)``, in place."""
    clamp = st[6] + st[2] <= 0
    if clamp.any():
        st[6, clamp] = 0.0
    st[:4] += st[4:8]
    pp, pv, vp, vv = st[8:12], st[12:16], st[16:20], st[20:24]
    # The same sums, in the same order, as the row then column additions of predict().
    pp += vp
    pv += vv
    pp += pv
    vp += vv
    pp += _QP
    vv += _QV


def block_update(st: FloatArray, z: FloatArray) -> None:
    """:func:`update` of block states ``st`` ``(24, k)`` with ``z`` ``(4, k)``, in place."""
    pp, pv, vp, vv = st[8:12], st[12:16], st[16:20], st[20:24]
    s = pp + _R4
    kp = pp / s
    kv = np.divide(vp, s, out=s)
    y = z - st[:4]
    st[:4] += kp * y
    y *= kv
    st[4:8] += y
    a = 1.0 - kp
    nk = np.negative(kv, out=kv)
    app = a * pp
    apv = a * pv
    avp = nk * pp
    avp += vp
    avv = nk * pv
    avv += vv
    krp = kp * _R4
    krv = nk * _R4
    np.multiply(app, a, out=pp)
    pp += krp * kp
    np.multiply(app, nk, out=pv)
    pv += apv
    krp *= nk
    pv -= krp
    np.multiply(avp, a, out=vp)
    krv *= kp
    vp -= krv
    np.multiply(avp, nk, out=vv)
    vv += avv
    np.multiply(nk, _R4, out=krv)
    krv *= nk
    vv += krv
