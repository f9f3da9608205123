"""A simulated flight's ground truth: the one reader and writer of ``groundtruth/``.

A flight directory the simulator writes holds (file names and columns are defined here once)::

    groundtruth/poses.csv        frame_idx,t,x_m,y_m,h_m,yaw_rad,pitch_rad,roll_rad (true)
    groundtruth/footprints.csv   frame_idx, then the image corners on the ground (x0_m..y3_m)
    groundtruth/objects.csv      frame_idx,object_id,cls,x_m,y_m,heading_rad,length_m,width_m,
                                 x0_px,y0_px,x1_px,y1_px (every object seen, box in the image)
    groundtruth/world/           spots.csv, lots.csv, parked_intervals.csv, jaywalks.csv,
                                 cycle_lane_stops.csv (the world's events; a fleet writes
                                 this folder once, beside its flights)

Each file is one typed table (:class:`TruePoses`, :class:`TrueFootprints`,
:class:`TrueObjects`, and the five tables of :class:`WorldTruth`). The writers use fixed
number formats, so the same values give the same bytes. The readers check the file is there,
has the expected columns and parses, and raise :class:`~skyquery.errors.FlightFormatError`
naming the file otherwise. Metres are in the region frame, radians counter-clockwise from east,
times in Unix seconds.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.csv as pacsv

from skyquery.arrays import FloatArray, IntArray, ObjectArray
from skyquery.errors import FlightFormatError
from skyquery.flight.io import GROUNDTRUTH_DIR

POSES_CSV = "poses.csv"
FOOTPRINTS_CSV = "footprints.csv"
OBJECTS_CSV = "objects.csv"
#: The world's ground truth, inside ``groundtruth/`` (or a fleet folder).
WORLD_DIR = "world"
SPOTS_CSV = "spots.csv"
LOTS_CSV = "lots.csv"
PARKED_INTERVALS_CSV = "parked_intervals.csv"
JAYWALKS_CSV = "jaywalks.csv"
CYCLE_LANE_STOPS_CSV = "cycle_lane_stops.csv"

#: (column, type, write format) of each file; the types are "int", "float" and "str".
POSE_COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("frame_idx", "int", "%d"),
    ("t", "float", "%.6f"),
    ("x_m", "float", "%.4f"),
    ("y_m", "float", "%.4f"),
    ("h_m", "float", "%.4f"),
    ("yaw_rad", "float", "%.6f"),
    ("pitch_rad", "float", "%.6f"),
    ("roll_rad", "float", "%.6f"),
)
FOOTPRINT_COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("frame_idx", "int", "%d"),
    *((f"{a}{i}_m", "float", "%.4f") for i in range(4) for a in ("x", "y")),
)
OBJECT_COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("frame_idx", "int", "%d"),
    ("object_id", "int", "%d"),
    ("cls", "str", "%s"),
    ("x_m", "float", "%.4f"),
    ("y_m", "float", "%.4f"),
    ("heading_rad", "float", "%.6f"),
    ("length_m", "float", "%.3f"),
    ("width_m", "float", "%.3f"),
    ("x0_px", "float", "%.2f"),
    ("y0_px", "float", "%.2f"),
    ("x1_px", "float", "%.2f"),
    ("y1_px", "float", "%.2f"),
)
SPOT_COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("spot_id", "int", "%d"),
    ("lot_id", "int", "%d"),
    ("road_id", "int", "%d"),
    ("kind", "str", "%s"),
    ("heading_rad", "float", "%.6f"),
    ("wkt", "str", '"%s"'),
)
LOT_COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("lot_id", "int", "%d"),
    ("kind", "str", "%s"),
    ("sale_start_t", "float", "%.3f"),  # empty when the lot is not sold
    ("wkt", "str", '"%s"'),
)
PARKED_INTERVAL_COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("object_id", "int", "%d"),
    ("spot_id", "int", "%d"),
    ("t_start", "float", "%.3f"),
    ("t_end", "float", "%.3f"),
)
JAYWALK_COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("object_id", "int", "%d"),
    ("road_id", "int", "%d"),
    *((c, "float", "%.3f") for c in ("x0_m", "y0_m", "x1_m", "y1_m", "t_start", "t_end")),
)
CYCLE_LANE_STOP_COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("object_id", "int", "%d"),
    ("lane_id", "int", "%d"),
    ("x_m", "float", "%.3f"),
    ("y_m", "float", "%.3f"),
    ("heading_rad", "float", "%.6f"),
    ("t_start", "float", "%.3f"),
    ("t_end", "float", "%.3f"),
)


@dataclass(frozen=True)
class TruePoses:
    """``poses.csv``: the true camera pose of each frame (columns as :data:`POSE_COLUMNS`)."""

    frame_idx: IntArray
    t: FloatArray
    x_m: FloatArray
    y_m: FloatArray
    h_m: FloatArray
    yaw_rad: FloatArray
    pitch_rad: FloatArray
    roll_rad: FloatArray

    def __len__(self) -> int:
        return len(self.frame_idx)


@dataclass(frozen=True)
class TrueFootprints:
    """``footprints.csv``: each frame's image corners on the ground.

    Parameters
    ----------
    frame_idx : IntArray
    corners_m : FloatArray
        (N, 4, 2): the ground points of pixels (0, 0), (W, 0), (W, H), (0, H).
    """

    frame_idx: IntArray
    corners_m: FloatArray

    def __len__(self) -> int:
        return len(self.frame_idx)


@dataclass(frozen=True)
class TrueObjects:
    """``objects.csv``: every object in view of each frame.

    Parameters
    ----------
    frame_idx, object_id : IntArray
    cls : ObjectArray
        Class names (``'car'``, ``'pedestrian'``, ...).
    x_m, y_m, heading_rad, length_m, width_m : FloatArray
        The object's true box on the ground.
    box_px : FloatArray
        (N, 4): ``x0, y0, x1, y1`` in the image, clipped to it.
    """

    frame_idx: IntArray
    object_id: IntArray
    cls: ObjectArray
    x_m: FloatArray
    y_m: FloatArray
    heading_rad: FloatArray
    length_m: FloatArray
    width_m: FloatArray
    box_px: FloatArray

    def __len__(self) -> int:
        return len(self.frame_idx)


@dataclass(frozen=True)
class Spots:
    """``world/spots.csv``: parking spots (``lot_id`` -1 on the kerb), polygons as WKT."""

    spot_id: IntArray
    lot_id: IntArray
    road_id: IntArray
    kind: ObjectArray
    heading_rad: FloatArray
    wkt: ObjectArray


@dataclass(frozen=True)
class Lots:
    """``world/lots.csv``: parking lots; ``sale_start_t`` is NaN for a lot with no sale."""

    lot_id: IntArray
    kind: ObjectArray
    sale_start_t: FloatArray
    wkt: ObjectArray


@dataclass(frozen=True)
class ParkedIntervals:
    """``world/parked_intervals.csv``: when each parked car stood in which spot."""

    object_id: IntArray
    spot_id: IntArray
    t_start: FloatArray
    t_end: FloatArray


@dataclass(frozen=True)
class Jaywalks:
    """``world/jaywalks.csv``: pedestrians crossing a road away from a crosswalk."""

    object_id: IntArray
    road_id: IntArray
    x0_m: FloatArray
    y0_m: FloatArray
    x1_m: FloatArray
    y1_m: FloatArray
    t_start: FloatArray
    t_end: FloatArray


@dataclass(frozen=True)
class CycleLaneStops:
    """``world/cycle_lane_stops.csv``: cars standing in a cycle lane."""

    object_id: IntArray
    lane_id: IntArray
    x_m: FloatArray
    y_m: FloatArray
    heading_rad: FloatArray
    t_start: FloatArray
    t_end: FloatArray


@dataclass(frozen=True)
class WorldTruth:
    """The world's ground truth: the five tables of ``world/``."""

    spots: Spots
    lots: Lots
    parked: ParkedIntervals
    jaywalks: Jaywalks
    cycle_stops: CycleLaneStops


# ----- writing ------------------------------------------------------------------------


def write_poses(gt_dir: str | Path, poses: TruePoses) -> None:
    """Write ``poses.csv`` into the folder ``gt_dir``."""
    _write_numeric(Path(gt_dir) / POSES_CSV, POSE_COLUMNS, _fields(poses))


def write_footprints(gt_dir: str | Path, footprints: TrueFootprints) -> None:
    """Write ``footprints.csv`` into the folder ``gt_dir``."""
    corners = np.asarray(footprints.corners_m, dtype=np.float64).reshape(-1, 8)
    _write_numeric(
        Path(gt_dir) / FOOTPRINTS_CSV,
        FOOTPRINT_COLUMNS,
        [footprints.frame_idx, *corners.T],
    )


def write_objects(gt_dir: str | Path, objects: TrueObjects) -> None:
    """Write ``objects.csv`` into the folder ``gt_dir``."""
    o = objects
    nums = np.column_stack(
        [o.x_m, o.y_m, o.heading_rad, o.length_m, o.width_m, np.reshape(o.box_px, (-1, 4))]
    ).astype(np.float64)
    fmt = ",".join(f for _, _, f in OBJECT_COLUMNS)
    with open(Path(gt_dir) / OBJECTS_CSV, "w", encoding="utf-8", newline="\n") as f:
        f.write(_header(OBJECT_COLUMNS) + "\n")
        for k, oid, c, r in zip(o.frame_idx, o.object_id, o.cls, nums, strict=True):
            f.write(fmt % (int(k), int(oid), c, *r) + "\n")


def write_world_truth(d: str | Path, truth: WorldTruth) -> None:
    """Write the world's ground truth into folder ``d`` (created with its parents).

    Files: ``spots.csv``, ``lots.csv``, ``parked_intervals.csv``, ``jaywalks.csv`` and
    ``cycle_lane_stops.csv`` (columns in docs/simulator.md).
    """
    d = Path(d)
    d.mkdir(parents=True, exist_ok=True)
    sp = truth.spots
    with open(d / SPOTS_CSV, "w", encoding="utf-8", newline="\n") as f:
        f.write(_header(SPOT_COLUMNS) + "\n")
        for i, lot, road, kind, hd, wkt in zip(
            sp.spot_id, sp.lot_id, sp.road_id, sp.kind, sp.heading_rad, sp.wkt, strict=True
        ):
            f.write(f'{i},{lot},{road},{kind},{hd:.6f},"{wkt}"\n')
    lots = truth.lots
    with open(d / LOTS_CSV, "w", encoding="utf-8", newline="\n") as f:
        f.write(_header(LOT_COLUMNS) + "\n")
        for i, kind, sale, wkt in zip(
            lots.lot_id, lots.kind, lots.sale_start_t, lots.wkt, strict=True
        ):
            f.write(f'{i},{kind},{"" if np.isnan(sale) else f"{sale:.3f}"},"{wkt}"\n')
    _write_numeric(d / PARKED_INTERVALS_CSV, PARKED_INTERVAL_COLUMNS, _fields(truth.parked))
    _write_numeric(d / JAYWALKS_CSV, JAYWALK_COLUMNS, _fields(truth.jaywalks))
    _write_numeric(d / CYCLE_LANE_STOPS_CSV, CYCLE_LANE_STOP_COLUMNS, _fields(truth.cycle_stops))


def _fields(table: Any) -> list[npt.ArrayLike]:
    return [getattr(table, f.name) for f in fields(table)]


def _header(columns: tuple[tuple[str, str, str], ...]) -> str:
    return ",".join(c for c, _, _ in columns)


def _write_numeric(
    path: Path, columns: tuple[tuple[str, str, str], ...], cols: list[npt.ArrayLike]
) -> None:
    data = np.column_stack([np.asarray(c, dtype=np.float64) for c in cols])
    with open(path, "w", encoding="utf-8", newline="\n") as f:
        f.write(_header(columns) + "\n")
        if len(data):
            np.savetxt(f, data, fmt=[fm for _, _, fm in columns], delimiter=",")


# ----- reading ------------------------------------------------------------------------


def read_poses(gt_dir: str | Path) -> TruePoses:
    """Read ``poses.csv`` from the folder ``gt_dir``.

    Raises
    ------
    FlightFormatError
        The file is missing, lacks a column, or does not parse.
    """
    cols = _read_table(Path(gt_dir) / POSES_CSV, "true poses", POSE_COLUMNS)
    return TruePoses(**cols)


def read_footprints(gt_dir: str | Path) -> TrueFootprints:
    """Read ``footprints.csv`` from the folder ``gt_dir`` (errors as :func:`read_poses`)."""
    cols = _read_table(Path(gt_dir) / FOOTPRINTS_CSV, "true footprints", FOOTPRINT_COLUMNS)
    xy = np.column_stack([cols[c] for c, _, _ in FOOTPRINT_COLUMNS[1:]])
    return TrueFootprints(cols["frame_idx"], xy.reshape(-1, 4, 2))


def read_objects(gt_dir: str | Path) -> TrueObjects:
    """Read ``objects.csv`` from the folder ``gt_dir`` (errors as :func:`read_poses`)."""
    cols = _read_table(Path(gt_dir) / OBJECTS_CSV, "true objects", OBJECT_COLUMNS)
    box = np.column_stack([cols.pop(c) for c in ("x0_px", "y0_px", "x1_px", "y1_px")])
    return TrueObjects(**cols, box_px=box)


def read_world_truth(d: str | Path) -> WorldTruth:
    """Read the five tables of a ``world/`` folder (errors as :func:`read_poses`)."""
    d = Path(d)
    return WorldTruth(
        spots=Spots(**_read_table(d / SPOTS_CSV, "parking spots", SPOT_COLUMNS)),
        lots=Lots(**_read_table(d / LOTS_CSV, "parking lots", LOT_COLUMNS)),
        parked=ParkedIntervals(
            **_read_table(d / PARKED_INTERVALS_CSV, "parked intervals", PARKED_INTERVAL_COLUMNS)
        ),
        jaywalks=Jaywalks(**_read_table(d / JAYWALKS_CSV, "jaywalks", JAYWALK_COLUMNS)),
        cycle_stops=CycleLaneStops(
            **_read_table(d / CYCLE_LANE_STOPS_CSV, "cycle-lane stops", CYCLE_LANE_STOP_COLUMNS)
        ),
    )


def groundtruth_dir(flight_dir: str | Path) -> Path:
    """The ``groundtruth/`` folder of a flight directory (whether or not it exists)."""
    return Path(flight_dir) / GROUNDTRUTH_DIR


_ARROW_TYPES = {"int": pa.int64(), "float": pa.float64(), "str": pa.string()}


def _read_table(path: Path, what: str, columns: tuple[tuple[str, str, str], ...]) -> dict[str, Any]:
    """The columns of one ground-truth CSV, as NumPy arrays of their declared types."""
    if not path.is_file():
        raise FlightFormatError(f"expected the simulator's {what} at {path}, found no such file")
    names = [c for c, _, _ in columns]
    try:
        table = pacsv.read_csv(
            path,
            convert_options=pacsv.ConvertOptions(
                column_types={c: _ARROW_TYPES[k] for c, k, _ in columns}
            ),
        )
    except pa.ArrowInvalid as e:
        msg = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise FlightFormatError(
            f"expected the simulator's {what} as CSV in {path}, got unreadable content ({msg})"
        ) from None
    missing = [c for c in names if c not in table.column_names]
    if missing:
        raise FlightFormatError(
            f"expected the columns {names} in {path}, got {table.column_names}, missing {missing}"
        )
    out: dict[str, Any] = {}
    for c, kind, _ in columns:
        col = table.column(c)
        if kind == "float":
            out[c] = np.asarray(pc.fill_null(col, np.nan).to_numpy(), dtype=np.float64)
        elif col.null_count:
            raise FlightFormatError(
                f"expected a value in every row of column {c!r} in {path}, got empty cells"
            )
        elif kind == "int":
            out[c] = np.asarray(col.to_numpy(), dtype=np.int64)
        else:
            out[c] = np.asarray(col.to_numpy(zero_copy_only=False), dtype=object)
    return out
