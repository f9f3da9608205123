"""Global groups: stable groups of the same world location merged over passes and flights.

A global group's position is the mean of its members' least-squares positions, one vote
per stable group: each pass over a place brings an independent draw of the slowly varying
GPS bias, so the mean converges as passes accumulate (paper §4.1). A closed stable group
joins the global group it was linked to while it was tracked, or else the nearest one within
``T_d_m`` (3-D) whose mean descriptor is within ``T_f``; otherwise it starts a new one.
Global groups persist per region (:mod:`skyquery.store.groups`), so later flights align
against what earlier flights saw. Their number follows the area covered, not the time flown.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.spatial import cKDTree

from skyquery.align.stable import ClosedGroups
from skyquery.errors import ParamError

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


class GlobalGroups:
    """A region's global groups (parallel, growable columns)."""

    def __init__(self) -> None:
        self._n = 0
        self._xyz_sum = np.zeros((64, 3))
        self._count = np.zeros(64, dtype=np.int64)
        self._desc_sum = np.zeros((64, 128), dtype=np.float32)
        # Means kept up to date for the touched rows only (the sums are the truth).
        self._xyz = np.zeros((64, 3))
        self._desc = np.zeros((64, 128), dtype=np.float32)

    def __len__(self) -> int:
        return self._n

    @property
    def xyz_m(self) -> FloatArray:
        """Mean positions (N, 3)."""
        return self._xyz[: self._n]

    @property
    def count(self) -> IntArray:
        """Stable groups merged into each global group."""
        return self._count[: self._n]

    @property
    def desc(self) -> npt.NDArray[np.float32]:
        """Mean descriptors (N, 128)."""
        return self._desc[: self._n]

    def _refresh(self, idx: IntArray) -> None:
        self._xyz[idx] = self._xyz_sum[idx] / self._count[idx, None]
        self._desc[idx] = self._desc_sum[idx] / self._count[idx, None]

    def _grow(self, extra: int) -> None:
        need = self._n + extra
        if need <= len(self._count):
            return
        cap = max(need, 2 * len(self._count))
        self._xyz_sum = np.resize(self._xyz_sum, (cap, 3))
        self._count = np.resize(self._count, cap)
        self._desc_sum = np.resize(self._desc_sum, (cap, 128))
        self._xyz = np.resize(self._xyz, (cap, 3))
        self._desc = np.resize(self._desc, (cap, 128))

    def within(self, bounds_m: tuple[float, float, float, float]) -> IntArray:
        """Indices of the groups inside ``(x0, y0, x1, y1)``."""
        if self._n == 0:
            return np.zeros(0, dtype=np.int64)
        xy = self.xyz_m[:, :2]
        x0, y0, x1, y1 = bounds_m
        m = (xy[:, 0] >= x0) & (xy[:, 0] <= x1) & (xy[:, 1] >= y0) & (xy[:, 1] <= y1)
        return np.flatnonzero(m).astype(np.int64)

    def link(
        self, xy_m: FloatArray, desc: npt.NDArray[np.float32], radius_m: float, T_f: float
    ) -> IntArray:
        """For each query (ground point, descriptor), the best global group or -1.

        Candidates lie within ``radius_m`` on the ground; the one with the smallest
        descriptor distance below ``T_f`` wins.
        """
        out = np.full(len(xy_m), -1, dtype=np.int64)
        if self._n == 0 or len(xy_m) == 0:
            return out
        lo = xy_m.min(axis=0) - radius_m
        hi = xy_m.max(axis=0) + radius_m
        cand = self.within((lo[0], lo[1], hi[0], hi[1]))
        if len(cand) == 0:
            return out
        tree = cKDTree(self.xyz_m[cand, :2])
        k = min(12, len(cand))
        dist, idx = tree.query(xy_m, k=k, distance_upper_bound=radius_m)
        dist = dist.reshape(len(xy_m), k)
        idx = idx.reshape(len(xy_m), k)
        valid = np.isfinite(dist)
        q = np.repeat(np.arange(len(xy_m)), k)[valid.ravel()]
        g = cand[idx.ravel()[valid.ravel()]]
        dd = np.linalg.norm(self.desc[g] - desc[q], axis=1)
        good = dd < T_f
        q, g, dd = q[good], g[good], dd[good]
        order = np.argsort(dd, kind="stable")
        q, g = q[order], g[order]
        _, first = np.unique(q, return_index=True)
        q, g = q[first], g[first]
        # Each global group is taken by one query at most (the best).
        _, first_g = np.unique(g, return_index=True)
        out[q[first_g]] = g[first_g]
        return out

    def merge(self, closed: ClosedGroups, T_d_m: float, T_f: float) -> None:
        """Fold closed stable groups in: linked ones into their group, the rest by distance."""
        if len(closed) == 0:
            return
        gid = closed.global_id.copy()
        free = np.flatnonzero(gid < 0)
        if len(free) and self._n:
            lo = closed.xyz_m[free, :2].min(axis=0) - T_d_m
            hi = closed.xyz_m[free, :2].max(axis=0) + T_d_m
            cand = self.within((lo[0], lo[1], hi[0], hi[1]))
            if len(cand):
                tree = cKDTree(self.xyz_m[cand])
                k = min(4, len(cand))
                dist, idx = tree.query(closed.xyz_m[free], k=k, distance_upper_bound=T_d_m)
                dist = dist.reshape(len(free), k)
                idx = idx.reshape(len(free), k)
                for j in range(k):  # k <= 4 columns, vectorised over the groups
                    ok = np.isfinite(dist[:, j]) & (gid[free] < 0)
                    if not ok.any():
                        continue
                    g = cand[idx[ok, j]]
                    dd = np.linalg.norm(self.desc[g] - closed.desc[free[ok]], axis=1)
                    hit = dd < T_f
                    gid[free[np.flatnonzero(ok)[hit]]] = g[hit]
        new = np.flatnonzero(gid < 0)
        self._grow(len(new))
        gid[new] = np.arange(self._n, self._n + len(new))
        self._n += len(new)
        np.add.at(self._xyz_sum, gid, closed.xyz_m)
        np.add.at(self._count, gid, 1)
        np.add.at(self._desc_sum, gid, closed.desc)
        self._refresh(np.unique(gid))

    # ----- persistence ---------------------------------------------------------------
    def to_columns(self) -> dict[str, Any]:
        """Columns ``gid, x_m, y_m, h_m, count, desc`` (desc: (N, 128) float32)."""
        xyz = self.xyz_m
        return {
            "gid": np.arange(self._n, dtype=np.int64),
            "x_m": xyz[:, 0].copy(),
            "y_m": xyz[:, 1].copy(),
            "h_m": xyz[:, 2].copy(),
            "count": self.count.copy(),
            "desc": self.desc,
        }

    @classmethod
    def from_columns(cls, cols: dict[str, Any]) -> GlobalGroups:
        """Rebuild from :meth:`to_columns` output."""
        try:
            xyz = np.column_stack([cols["x_m"], cols["y_m"], cols["h_m"]]).astype(np.float64)
            count = np.asarray(cols["count"], dtype=np.int64)
            desc = np.asarray(cols["desc"], dtype=np.float32).reshape(len(count), 128)
        except (KeyError, ValueError) as e:
            raise ParamError(
                f"global groups need columns x_m, y_m, h_m, count, desc (N x 128), got {e}"
            ) from e
        if len(xyz) != len(count) or np.any(count < 1):
            raise ParamError("global groups need one count >= 1 per position")
        g = cls()
        g._grow(len(count))
        g._n = len(count)
        g._xyz_sum[: g._n] = xyz * count[:, None]
        g._count[: g._n] = count
        g._desc_sum[: g._n] = desc * count[:, None]
        g._refresh(np.arange(g._n))
        return g
