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

import math
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.spatial import cKDTree

from skyquery.align.stable import ClosedGroups
from skyquery.arrays import FloatArray, IntArray
from skyquery.errors import ParamError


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
        # When each group last took in a stable group (-inf: loaded from the store).
        self._last_t = np.full(64, -np.inf)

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
        # Grow with zeros (np.resize would fill the new rows with copies of the old ones).
        self._xyz_sum = _grown(self._xyz_sum, cap)
        self._count = _grown(self._count, cap)
        self._desc_sum = _grown(self._desc_sum, cap)
        self._xyz = _grown(self._xyz, cap)
        self._desc = _grown(self._desc, cap)
        last = np.full(cap, -np.inf)
        last[: len(self._last_t)] = self._last_t
        self._last_t = last

    def within(self, bounds_m: tuple[float, float, float, float]) -> IntArray:
        """Indices of the groups inside ``(x0, y0, x1, y1)``."""
        if self._n == 0:
            return np.zeros(0, dtype=np.int64)
        xy = self.xyz_m[:, :2]
        x0, y0, x1, y1 = bounds_m
        m = (xy[:, 0] >= x0) & (xy[:, 0] <= x1) & (xy[:, 1] >= y0) & (xy[:, 1] <= y1)
        return np.flatnonzero(m).astype(np.int64)

    def link(
        self,
        xy_m: FloatArray,
        desc: npt.NDArray[np.float32],
        radius_m: float,
        T_f: float,
        ratio: float = 1.0,
        before_t: float = math.inf,
        after_t: float = math.inf,
    ) -> IntArray:
        """For each query (predicted ground point, descriptor), the matching global group or -1.

        Position first, then descriptor: a candidate must lie within ``radius_m`` of the
        query's predicted ground point; among those the nearest descriptor wins if it is
        below ``T_f``, beats the second nearest by ``ratio`` (Lowe's test; 1 disables it)
        and is mutual (the query is also the candidate's nearest position-gated query).
        Matches are therefore one-to-one. Groups last updated between ``before_t`` and
        ``after_t`` (the recent past of the flight being aligned) are not candidates: a
        place seen moments ago is still held by an active stable group, and what is left
        of it in the global groups is the edge of a repeated pattern (parking stripes,
        lane marks) that would link a period away. Vectorised over a query-by-candidate
        matrix of the candidates inside the queries' bounding box.
        """
        out = np.full(len(xy_m), -1, dtype=np.int64)
        if self._n == 0 or len(xy_m) == 0:
            return out
        lo = xy_m.min(axis=0) - radius_m
        hi = xy_m.max(axis=0) + radius_m
        cand = self.within((lo[0], lo[1], hi[0], hi[1]))
        # Groups touched "later" belong to another flight (a flight re-aligned against a
        # newer map): they are not held by this flight's stable groups.
        last = self._last_t[cand]
        cand = cand[(last < before_t) | (last > after_t)]
        if len(cand) == 0:
            return out
        # Position gate first (sparse pairs from two k-d trees), then descriptors.
        pairs = cKDTree(xy_m).sparse_distance_matrix(
            cKDTree(self._xyz[cand, :2]), radius_m, output_type="ndarray"
        )
        if len(pairs) == 0:
            return out
        qi = pairs["i"].astype(np.int64)
        cj = pairs["j"].astype(np.int64)
        diff = np.asarray(desc, dtype=np.float32)[qi] - self._desc[cand[cj]]
        dd = np.sqrt(np.einsum("ij,ij->i", diff, diff))
        # Best and second-best candidate of each query: sort pairs by (query, distance).
        order = np.lexsort((dd, qi))
        qi, cj, dd = qi[order], cj[order], dd[order]
        first = np.flatnonzero(np.r_[True, qi[1:] != qi[:-1]])
        has_second = np.r_[first[1:], len(qi)] - first > 1
        second = np.full(len(first), np.inf)
        second[has_second] = dd[first[has_second] + 1]
        bq, bc, bd = qi[first], cj[first], dd[first]
        ok = (bd < T_f) & (bd < ratio * second if ratio < 1.0 else True)
        # Mutual nearest neighbour: the candidate's best gated query must be this one.
        order_c = np.lexsort((dd, cj))
        cfirst = np.flatnonzero(np.r_[True, cj[order_c][1:] != cj[order_c][:-1]])
        best_q_of = np.full(len(cand), -1, dtype=np.int64)
        best_q_of[cj[order_c][cfirst]] = qi[order_c][cfirst]
        ok &= best_q_of[bc] == bq
        out[bq[ok]] = cand[bc[ok]]
        return out

    def prune(self, cell_m: float, per_cell: int) -> int:
        """Keep at most ``per_cell`` groups per ``cell_m`` square, most often seen first.

        Without it every flight adds the keypoints it could not link and the groups grow
        with the time flown; with it they follow the area covered. Returns how many
        groups were dropped.
        """
        n = self._n
        return n - int(np.count_nonzero(self.prune_map(cell_m, per_cell) >= 0))

    def prune_map(self, cell_m: float, per_cell: int, protect: IntArray | None = None) -> IntArray:
        """:meth:`prune`, returning the old-to-new index of every group (-1: dropped).

        Groups in ``protect`` (e.g. those held by active stable groups) are always kept,
        so links made before the pruning stay valid after remapping them.
        """
        n = self._n
        if n == 0:
            return np.zeros(0, dtype=np.int64)
        xy = self._xyz[:n, :2]
        cell = np.floor(xy / cell_m).astype(np.int64)
        key = cell[:, 0] * 1_000_003 + cell[:, 1]
        # Within a cell: highest count first, then the most recently seen.
        order = np.lexsort((-self._last_t[:n], -self._count[:n], key))
        ks = key[order]
        start = np.flatnonzero(np.r_[True, ks[1:] != ks[:-1]])
        rank = np.arange(n) - np.repeat(start, np.diff(np.r_[start, n]))
        kept = np.zeros(n, dtype=bool)
        kept[order[rank < per_cell]] = True
        if protect is not None and len(protect):
            kept[np.asarray(protect, dtype=np.int64)] = True
        keep = np.flatnonzero(kept)
        remap = np.full(n, -1, dtype=np.int64)
        remap[keep] = np.arange(len(keep), dtype=np.int64)
        if len(keep) < n:
            for name in ("_xyz_sum", "_count", "_desc_sum", "_xyz", "_desc", "_last_t"):
                a = getattr(self, name)
                a[: len(keep)] = a[keep]
            self._n = len(keep)
        return remap

    def merge(
        self,
        closed: ClosedGroups,
        T_d_m: float,
        T_f: float,
        t: float = -math.inf,
        offset_xy_m: tuple[float, float] = (0.0, 0.0),
        votes: int = 1,
    ) -> None:
        """Fold closed stable groups in: linked ones into their group, the rest by distance.

        Every closed group enters the mean of its global group with weight 1 (one vote per
        stable group, i.e. per pass over the place, however many frames it spanned), with
        the position its own flight's GPS gave it: each pass is a new draw of the GPS bias,
        so the mean converges as passes and flights accumulate. ``offset_xy_m`` (the
        flight's measured ``map - GPS`` offset) moves the unlinked groups for the
        distance test, so that a flight whose GPS is a few metres off the map still finds
        the map's groups instead of starting duplicates, and it places the groups that
        start a new global group in the map's frame (new ground continues the map rather
        than restarting it at this flight's GPS bias). A sample that joins an existing
        group keeps its GPS position: that is the independent draw of the bias that
        makes the map converge. ``t`` (Unix seconds) is recorded as the time the touched
        groups were last seen. ``votes`` is the weight of each closed group in the means
        (and in ``count``): stable groups anchored to a reference orthophoto or to
        ground control points are placed in an absolute frame, and outvote the GPS draws
        of the flights before them.

        Examples
        --------
        >>> from skyquery.align.stable import ClosedGroups
        >>> def closed(x, gid):
        ...     return ClosedGroups(
        ...         np.array([[x, 0.0, 0.0]]), np.zeros((1, 128), np.float32),
        ...         np.array([5]), np.array([gid]))
        >>> g = GlobalGroups()
        >>> g.merge(closed(1.0, -1), 1.5, 250.0)
        >>> g.merge(closed(3.0, 0), 1.5, 250.0)
        >>> float(g.xyz_m[0, 0]), int(g.count[0])
        (2.0, 2)
        """
        if len(closed) == 0:
            return
        if isinstance(votes, bool) or not isinstance(votes, int) or votes < 1:
            raise ParamError(f"merge votes must be an integer >= 1, got {votes!r}")
        gid = closed.global_id.copy()
        free = np.flatnonzero(gid < 0)
        if len(free) and self._n:
            q = closed.xyz_m[free].copy()
            q[:, 0] += offset_xy_m[0]
            q[:, 1] += offset_xy_m[1]
            lo = q[:, :2].min(axis=0) - T_d_m
            hi = q[:, :2].max(axis=0) + T_d_m
            cand = self.within((lo[0], lo[1], hi[0], hi[1]))
            if len(cand):
                tree = cKDTree(self.xyz_m[cand])
                k = min(4, len(cand))
                dist, idx = tree.query(q, k=k, distance_upper_bound=T_d_m)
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
        xyz = closed.xyz_m.copy()
        xyz[new, 0] += offset_xy_m[0]
        xyz[new, 1] += offset_xy_m[1]
        if votes == 1:
            np.add.at(self._xyz_sum, gid, xyz)
            np.add.at(self._count, gid, 1)
            np.add.at(self._desc_sum, gid, closed.desc)
        else:
            np.add.at(self._xyz_sum, gid, votes * xyz)
            np.add.at(self._count, gid, votes)
            np.add.at(self._desc_sum, gid, np.float32(votes) * closed.desc)
        self._last_t[gid] = t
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


def _grown(a: npt.NDArray[Any], rows: int) -> npt.NDArray[Any]:
    """``a`` with zero rows appended up to ``rows`` rows."""
    out = np.zeros((rows, *a.shape[1:]), dtype=a.dtype)
    out[: len(a)] = a
    return out
