"""Telemetry at frame times: linear interpolation, shortest-arc yaw, coverage checks.

Frames rarely fall on telemetry samples (a DJI SRT may tick once a second
under a 30 fps video), so each frame's pose comes from the two samples around
it. Positions, altitudes and extra columns are linear in time. Angles (yaw and
every extra column whose name ends in ``yaw_deg``) take the shorter way round
the circle, so 359° to 1° passes through 0°, never 180°. A NaN on either side
stays NaN: an unknown heading is not invented.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from skyquery.errors import ParamError, TelemetryCoverageError
from skyquery.flight.model import FloatArray, Telemetry

__all__ = ["frame_times", "interpolate"]


def interpolate(tel: Telemetry, t_s: npt.ArrayLike, *, extrapolate_s: float = 0.0) -> Telemetry:
    """Telemetry resampled at the times ``t_s``.

    Parameters
    ----------
    tel : Telemetry
        The samples, at least one.
    t_s : array of float
        Strictly increasing query times, on ``tel``'s clock (Unix seconds).
    extrapolate_s : float
        How far (seconds) a query may lie outside ``tel``'s span; such
        queries get the nearest end sample (clamped, not extrapolated).

    Returns
    -------
    Telemetry
        One row per query time, with the same columns and source as ``tel``.

    Raises
    ------
    TelemetryCoverageError
        When a query lies more than ``extrapolate_s`` outside the span.

    Examples
    --------
    >>> tel = Telemetry.from_columns(t=[0.0, 2.0], lon=[8.0, 8.0], lat=[50.0, 50.0],
    ...                              alt_m=[10.0, 20.0], yaw_deg=[350.0, 10.0])
    >>> out = interpolate(tel, [1.0])
    >>> float(out.alt_m[0]), float(out.yaw_deg[0])
    (15.0, 0.0)
    """
    if not (math.isfinite(extrapolate_s) and extrapolate_s >= 0):
        raise ParamError(f"extrapolate_s must be a finite number >= 0, got {extrapolate_s!r}")
    q = np.asarray(t_s, dtype=np.float64)
    if q.ndim != 1:
        raise ParamError(f"t_s must be a 1-D array of times, got shape {q.shape}")
    if not bool(np.all(np.isfinite(q))):
        raise ParamError("t_s must hold finite times, got NaN or infinity")
    if len(q) > 1 and not bool(np.all(np.diff(q) > 0)):
        raise ParamError("t_s must be strictly increasing, got repeated or decreasing times")
    where = f" from {tel.source}" if tel.source else ""
    if len(tel) == 0:
        raise TelemetryCoverageError(f"telemetry{where} has no samples to interpolate")
    if len(q) == 0:
        return tel[np.zeros(0, dtype=np.intp)]

    t0, t1 = tel.span_s
    outside = (q < t0 - extrapolate_s) | (q > t1 + extrapolate_s)
    if bool(np.any(outside)):
        bad = float(q[np.flatnonzero(outside)[0]])
        raise TelemetryCoverageError(
            f"telemetry{where} covers {t0:.3f}..{t1:.3f} s "
            f"(±{extrapolate_s:g} s allowed), got a time {bad:.3f} s outside it"
        )

    qc = np.clip(q, t0, t1)
    if len(tel) == 1:
        i = np.zeros(len(q), dtype=np.intp)
        j = i
        w = np.zeros(len(q))
    else:
        i = np.clip(np.searchsorted(tel.t, qc, side="right") - 1, 0, len(tel) - 2)
        j = i + 1
        w = (qc - tel.t[i]) / (tel.t[j] - tel.t[i])

    def lin(col: FloatArray) -> FloatArray:
        a, b = col[i], col[j]
        mid = a + w * (b - a)
        return np.where(w == 0.0, a, np.where(w == 1.0, b, mid))

    def arc(col: FloatArray) -> FloatArray:
        a, b = col[i], col[j]
        d = np.mod(b - a + 180.0, 360.0) - 180.0
        mid = np.mod(a + w * d, 360.0)
        out = np.where(w == 0.0, np.mod(a, 360.0), np.where(w == 1.0, np.mod(b, 360.0), mid))
        return np.where(out >= 360.0, 0.0, out)

    return Telemetry(
        t=q,
        lon=lin(tel.lon),
        lat=lin(tel.lat),
        alt_m=lin(tel.alt_m),
        yaw_deg=arc(tel.yaw_deg),
        extra={k: (arc(v) if k.endswith("yaw_deg") else lin(v)) for k, v in tel.extra.items()},
        source=tel.source,
        clock=tel.clock,
    )


def frame_times(start_t: float, fps: float, n_frames: int, offset_s: float = 0.0) -> FloatArray:
    """Times of video frames on the telemetry clock, ready for :func:`interpolate`.

    Frame ``k`` is at ``start_t + k / fps`` on the video clock.
    ``offset_s`` has the meaning of :attr:`Flight.telemetry_offset_s`: it is
    added to telemetry times to put them on the video clock, so it is
    subtracted here: ``t_k = start_t + k / fps - offset_s``.

    Parameters
    ----------
    start_t : float
        Unix time of frame 0 (video clock).
    fps : float
        Frames per second, > 0.
    n_frames : int
        Number of frames, >= 0.
    offset_s : float
        Telemetry-to-video clock offset (seconds).

    Examples
    --------
    >>> frame_times(100.0, 4.0, 3, offset_s=0.5).tolist()
    [99.5, 99.75, 100.0]
    """
    if not math.isfinite(start_t):
        raise ParamError(f"start_t must be a finite Unix time, got {start_t!r}")
    if not (math.isfinite(fps) and fps > 0):
        raise ParamError(f"fps must be a finite number > 0, got {fps!r}")
    if isinstance(n_frames, bool) or not isinstance(n_frames, int | np.integer) or n_frames < 0:
        raise ParamError(f"n_frames must be an integer >= 0, got {n_frames!r}")
    if not math.isfinite(offset_s):
        raise ParamError(f"offset_s must be a finite number, got {offset_s!r}")
    # k / fps, not a running sum, so long videos do not drift.
    return float(start_t) - float(offset_s) + np.arange(int(n_frames), dtype=np.float64) / fps
