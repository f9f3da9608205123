"""Readers for the standard orienteering benchmark formats.

- **Chao–Golden–Wasil TOP** (team orienteering): three header lines ``n N``, ``m M`` and
  ``tmax T``, then N rows ``x y score``. The first row is the start, the last row the end.
- **Tsiligirides** (single-vehicle orienteering): a header line ``Tmax P``, then rows
  ``x y score``. Row 0 is the start and row 1 the end.

Distances are exact Euclidean in floating point. An instance becomes a
:class:`~skyquery.routing.problem.RoutingProblem` with :meth:`OrienteeringInstance.to_problem`:
the end row is the depot, each of the ``m`` vehicles is a drone at the start row with
``tmax`` of battery and unit speed, and every other row is a cell whose id is its row.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from skyquery.arrays import FloatArray
from skyquery.errors import RoutingError
from skyquery.routing.problem import Cells, Drone, Plan, RoutingProblem

FORMATS: tuple[str, ...] = ("top", "tsiligirides")


@dataclass(frozen=True)
class OrienteeringInstance:
    """An orienteering instance as read from a file.

    Parameters
    ----------
    name : str
        The file name.
    format : {"top", "tsiligirides"}
        The format it was read from.
    xy : array of shape (N, 2)
        Node coordinates, in file order.
    score : array of shape (N,)
        Node scores (zero at the start and the end in the standard sets).
    tmax : float
        Length limit of each path.
    n_vehicles : int
        Number of paths (``m``; ``P`` in Tsiligirides files).
    start, end : int
        Row indices of the start and end nodes.
    """

    name: str
    format: str
    xy: FloatArray
    score: FloatArray
    tmax: float
    n_vehicles: int
    start: int
    end: int

    @property
    def n(self) -> int:
        """Number of nodes, start and end included."""
        return len(self.score)

    def to_problem(self) -> RoutingProblem:
        """The instance as a routing problem (depot = end row, drones at the start row)."""
        rows = np.array([i for i in range(self.n) if i not in (self.start, self.end)])
        sx, sy = self.xy[self.start]
        drones = tuple(
            Drone(f"v{i}", float(sx), float(sy), battery_s=self.tmax, speed_mps=1.0)
            for i in range(self.n_vehicles)
        )
        cells = Cells.from_columns(
            ids=rows,
            x_m=self.xy[rows, 0],
            y_m=self.xy[rows, 1],
            prize=self.score[rows],
        )
        ex, ey = self.xy[self.end]
        return RoutingProblem((float(ex), float(ey)), drones, cells)

    def paths(self, plan: Plan, problem: RoutingProblem) -> list[list[int]]:
        """The plan's routes as row indices of this instance, start and end included."""
        ids = problem.cells.ids
        return [[self.start, *(int(i) for i in ids[r.cells]), self.end] for r in plan.routes]


def _numbers(line: str, path: Path, lineno: int, count: int, what: str) -> list[float]:
    parts = line.split()
    if len(parts) != count:
        raise RoutingError(
            f"{path}:{lineno}: expected {count} numbers ({what}), got {line.strip()!r}"
        )
    try:
        return [float(p) for p in parts]
    except ValueError:
        raise RoutingError(
            f"{path}:{lineno}: expected {count} numbers ({what}), got {line.strip()!r}"
        ) from None


def _rows(lines: list[tuple[int, str]], path: Path) -> tuple[FloatArray, FloatArray]:
    vals = np.array(
        [_numbers(line, path, no, 3, "x y score") for no, line in lines], dtype=np.float64
    ).reshape(-1, 3)
    if not np.isfinite(vals).all():
        raise RoutingError(f"{path}: expected finite coordinates and scores, got NaN or inf")
    if (vals[:, 2] < 0).any():
        raise RoutingError(f"{path}: expected scores >= 0, got {vals[:, 2].min():g}")
    return vals[:, :2].copy(), vals[:, 2].copy()


def _lines(path: Path) -> list[tuple[int, str]]:
    if path.is_dir():
        raise RoutingError(f"expected an instance file, got the folder {path}")
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise RoutingError(f"expected an instance file, found nothing at {path}") from None
    except UnicodeDecodeError:
        raise RoutingError(f"expected a text instance file, got binary data in {path}") from None
    return [(i + 1, ln) for i, ln in enumerate(text.splitlines()) if ln.strip()]


def read_top(path: str | Path) -> OrienteeringInstance:
    """Read a Chao–Golden–Wasil team-orienteering file (``n``, ``m``, ``tmax`` header)."""
    p = Path(path)
    lines = _lines(p)
    header: dict[str, float] = {}
    for key, (no, line) in zip(("n", "m", "tmax"), lines[:3], strict=False):
        parts = line.split()
        if len(parts) != 2 or parts[0] != key:
            raise RoutingError(f"{p}:{no}: expected a header line '{key} VALUE', got {line!r}")
        header[key] = _numbers(parts[1], p, no, 1, key)[0]
    if len(header) != 3:
        raise RoutingError(f"{p}: expected the header lines n, m and tmax, got {len(lines)} lines")
    n, m = int(header["n"]), int(header["m"])
    if n != header["n"] or m != header["m"] or n < 2 or m < 1:
        raise RoutingError(f"{p}: expected integers n >= 2 and m >= 1, got n={n}, m={m}")
    xy, score = _rows(lines[3:], p)
    if len(score) != n:
        raise RoutingError(f"{p}: expected n = {n} node rows, got {len(score)}")
    return OrienteeringInstance(p.name, "top", xy, score, header["tmax"], m, 0, n - 1)


def read_tsiligirides(path: str | Path) -> OrienteeringInstance:
    """Read a Tsiligirides orienteering file (``Tmax P`` header; row 0 start, row 1 end)."""
    p = Path(path)
    lines = _lines(p)
    if not lines:
        raise RoutingError(f"{p}: expected a header line 'Tmax P', got an empty file")
    no, line = lines[0]
    tmax, paths = _numbers(line, p, no, 2, "Tmax P")
    if paths != int(paths) or paths < 1:
        raise RoutingError(f"{p}:{no}: expected an integer P >= 1 paths, got {paths:g}")
    xy, score = _rows(lines[1:], p)
    if len(score) < 2:
        raise RoutingError(f"{p}: expected at least a start and an end row, got {len(score)}")
    return OrienteeringInstance(p.name, "tsiligirides", xy, score, tmax, int(paths), 0, 1)


def read_instance(path: str | Path, format: str | None = None) -> OrienteeringInstance:
    """Read a TOP or Tsiligirides file; the format is detected from the header when omitted."""
    p = Path(path)
    if format is None:
        lines = _lines(p)
        first = lines[0][1].split() if lines else []
        format = "top" if first and first[0] == "n" else "tsiligirides"
    if format == "top":
        return read_top(p)
    if format == "tsiligirides":
        return read_tsiligirides(p)
    raise RoutingError(f"instance format must be one of {', '.join(FORMATS)}, got {format!r}")
