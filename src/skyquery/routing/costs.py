"""Travel costs between points in a region's local frame (metres, x east, y north)."""

from __future__ import annotations

from typing import Literal

import numpy as np

from skyquery.arrays import FloatArray
from skyquery.errors import RoutingError

#: How a drone's flight distance between two points is measured.
Metric = Literal["euclidean", "manhattan"]
METRICS: tuple[str, ...] = ("euclidean", "manhattan")


def distance_matrix_m(xy_m: FloatArray, metric: str = "euclidean") -> FloatArray:
    """All pairwise distances between points, in metres.

    Parameters
    ----------
    xy_m : array of shape (n, 2)
        Points in a local metric frame.
    metric : {"euclidean", "manhattan"}
        Straight-line flight, or flight along the grid axes (the paper's grid graph).

    Returns
    -------
    array of shape (n, n)
        ``D[i, j]`` is the distance from point ``i`` to point ``j``; the diagonal is zero.

    Examples
    --------
    >>> distance_matrix_m(np.array([[0.0, 0.0], [3.0, 4.0]]))[0, 1]
    np.float64(5.0)
    >>> distance_matrix_m(np.array([[0.0, 0.0], [3.0, 4.0]]), "manhattan")[0, 1]
    np.float64(7.0)
    """
    pts = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
    diff = pts[:, None, :] - pts[None, :, :]
    if metric == "euclidean":
        return np.asarray(np.sqrt(np.einsum("ijk,ijk->ij", diff, diff)), dtype=np.float64)
    if metric == "manhattan":
        return np.asarray(np.abs(diff).sum(axis=2), dtype=np.float64)
    raise RoutingError(f"metric must be one of {', '.join(METRICS)}, got {metric!r}")
