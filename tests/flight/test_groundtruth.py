"""The ground-truth folder of a simulated flight: writers, readers and their errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from skyquery.errors import FlightFormatError
from skyquery.flight.groundtruth import (
    CycleLaneStops,
    Jaywalks,
    Lots,
    ParkedIntervals,
    Spots,
    TrueFootprints,
    TrueObjects,
    TruePoses,
    WorldTruth,
    read_footprints,
    read_objects,
    read_poses,
    read_world_truth,
    write_footprints,
    write_objects,
    write_poses,
    write_world_truth,
)

F = np.array([0.0, 1.5])
I = np.array([3, 4])  # noqa: E741


def test_poses_footprints_objects_round_trip(tmp_path: Path) -> None:
    """Hand-made tables come back with the same values, in the files' fixed formats."""
    poses = TruePoses(np.array([0, 1]), np.array([100.0, 100.2]), F, -F, np.array([60.0, 61.0]),
                      np.array([0.5, 0.6]), np.zeros(2), np.array([0.0, -0.02]))  # fmt: skip
    corners = np.arange(16, dtype=np.float64).reshape(2, 4, 2)
    objs = TrueObjects(
        frame_idx=np.array([1, 1]), object_id=I, cls=np.array(["car", "pedestrian"], object),
        x_m=F, y_m=F, heading_rad=np.array([1.570796, 0.0]), length_m=np.array([4.5, 0.5]),
        width_m=np.array([2.0, 0.5]), box_px=np.array([[1.0, 2.0, 3.0, 4.0], [5, 6, 7, 8.25]]),
    )  # fmt: skip
    write_poses(tmp_path, poses)
    write_footprints(tmp_path, TrueFootprints(np.array([0, 1]), corners))
    write_objects(tmp_path, objs)
    assert (tmp_path / "poses.csv").read_text().splitlines() == [
        "frame_idx,t,x_m,y_m,h_m,yaw_rad,pitch_rad,roll_rad",
        "0,100.000000,0.0000,-0.0000,60.0000,0.500000,0.000000,0.000000",
        "1,100.200000,1.5000,-1.5000,61.0000,0.600000,0.000000,-0.020000",
    ]
    assert (tmp_path / "objects.csv").read_text().splitlines()[2] == (
        "1,4,pedestrian,1.5000,1.5000,0.000000,0.500,0.500,5.00,6.00,7.00,8.25"
    )
    p = read_poses(tmp_path)
    assert p.frame_idx.tolist() == [0, 1] and p.t.tolist() == [100.0, 100.2]
    assert p.y_m.tolist() == [0.0, -1.5] and p.roll_rad.tolist() == [0.0, -0.02]
    fp = read_footprints(tmp_path)
    assert fp.frame_idx.tolist() == [0, 1] and np.array_equal(fp.corners_m, corners)
    o = read_objects(tmp_path)
    assert o.cls.tolist() == ["car", "pedestrian"] and o.object_id.tolist() == [3, 4]
    assert o.box_px.tolist() == [[1.0, 2.0, 3.0, 4.0], [5.0, 6.0, 7.0, 8.25]]
    assert o.heading_rad.tolist() == [1.570796, 0.0] and o.length_m.tolist() == [4.5, 0.5]


def test_world_truth_round_trip(tmp_path: Path) -> None:
    """The five world tables round-trip; a lot without a sale is an empty cell, read as NaN."""
    wkt = np.array(["POLYGON ((0 0, 1 0, 1 1, 0 0))", "POINT (2 3)"], object)
    truth = WorldTruth(
        spots=Spots(np.array([0, 1]), np.array([-1, 0]), np.array([5, -1]),
                    np.array(["kerb", "office"], object), np.array([0.25, 3.0]), wkt),
        lots=Lots(np.array([0, 1]), np.array(["office", "retail"], object),
                  np.array([np.nan, 1715695200.5]), wkt),
        parked=ParkedIntervals(I, np.array([0, 1]), F, F + 10.0),
        jaywalks=Jaywalks(I, np.array([2, 7]), F, F, F, F, F, F + 3),
        cycle_stops=CycleLaneStops(I[:0], I[:0], F[:0], F[:0], F[:0], F[:0], F[:0]),
    )  # fmt: skip
    write_world_truth(tmp_path / "world", truth)
    lots = (tmp_path / "world/lots.csv").read_text().splitlines()
    assert lots == ["lot_id,kind,sale_start_t,wkt", '0,office,,"POLYGON ((0 0, 1 0, 1 1, 0 0))"',
                    '1,retail,1715695200.500,"POINT (2 3)"']  # fmt: skip
    back = read_world_truth(tmp_path / "world")
    assert back.spots.kind.tolist() == ["kerb", "office"] and back.spots.wkt.tolist() == list(wkt)
    assert back.spots.lot_id.tolist() == [-1, 0] and back.spots.heading_rad.tolist() == [0.25, 3]
    assert np.isnan(back.lots.sale_start_t[0]) and back.lots.sale_start_t[1] == 1715695200.5
    assert back.parked.t_end.tolist() == [10.0, 11.5] and back.jaywalks.road_id.tolist() == [2, 7]
    assert len(back.cycle_stops.object_id) == 0 and back.cycle_stops.t_end.dtype == np.float64


@pytest.mark.parametrize(
    ("content", "match"),
    [
        (None, r"^expected the simulator's true poses at .*poses\.csv, found no such file$"),
        (
            "frame_idx,t,x_m,y_m,h_m\n0,0,0,0,60\n",
            r"^expected the columns \['frame_idx', .*\] in .*poses\.csv, got \['frame_idx', 't', "
            r"'x_m', 'y_m', 'h_m'\], missing \['yaw_rad', 'pitch_rad', 'roll_rad'\]$",
        ),
        (
            "frame_idx,t,x_m,y_m,h_m,yaw_rad,pitch_rad,roll_rad\n0,abc,0,0,60,0,0,0\n",
            r"^expected the simulator's true poses as CSV in .*poses\.csv, got unreadable "
            r"content \(.*abc.*\)$",
        ),
        (
            "frame_idx,t,x_m,y_m,h_m,yaw_rad,pitch_rad,roll_rad\n,0,0,0,60,0,0,0\n",
            r"^expected a value in every row of column 'frame_idx' in .*poses\.csv, got empty",
        ),
        ("", r"^expected the simulator's true poses as CSV in .*poses\.csv, got unreadable"),
    ],
)
def test_missing_or_garbled_file_is_one_line(
    tmp_path: Path, content: str | None, match: str
) -> None:
    """A missing file, a missing column or an unparsable cell: one error naming the file."""
    if content is not None:
        (tmp_path / "poses.csv").write_text(content)
    with pytest.raises(FlightFormatError, match=match) as e:
        read_poses(tmp_path)
    assert "\n" not in str(e.value)


def test_objects_error_names_its_file(tmp_path: Path) -> None:
    """The other readers say which file they expected, too."""
    with pytest.raises(FlightFormatError, match=r"^expected the simulator's true objects at "):
        read_objects(tmp_path)
    with pytest.raises(FlightFormatError, match=r"^expected the simulator's parking spots at "):
        read_world_truth(tmp_path)
