"""The flight directory: reading, checking and atomic writing."""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from media_helpers import write_test_video as make_video
from skyquery.errors import FlightFormatError
from skyquery.flight.io import is_partial, read_flight_dir, staged_dir, write_flight_dir
from skyquery.flight.model import Flight, Telemetry
from skyquery.geo.camera import Intrinsics
from skyquery.geo.crs import Region


def basic_dir(tmp_path: Path, test_data: Path) -> Path:
    """tests/data/flightdir_basic plus a fresh 2 s video."""
    d = tmp_path / "flight"
    shutil.copytree(test_data / "flightdir_basic", d)
    make_video(d / "video.mp4")
    return d


def test_read_basic_flight_dir(tmp_path: Path, test_data: Path) -> None:
    """flight.json, telemetry.csv and video.mp4 are read with the values in the files."""
    fd = read_flight_dir(basic_dir(tmp_path, test_data))
    f = fd.flight
    assert (f.id, f.drone, f.start_t, f.fps) == ("flightdir_basic", "sim-1", 1700000000.0, 10.0)
    assert (f.region.name, f.region.anchor_lon, f.region.anchor_lat) == ("demo", 8.68, 50.11)
    assert (f.camera.width_px, f.camera.height_px) == (64, 48)
    assert f.camera.fov_x_deg == pytest.approx(63.0, abs=1e-12)
    assert len(fd.telemetry) == 11
    assert fd.telemetry.t[3] == pytest.approx(1700000000.6, abs=1e-6)
    assert fd.telemetry.lat[10] == pytest.approx(50.111, abs=1e-12)
    assert fd.telemetry.yaw_deg[5] == 45.0
    assert fd.video_path == fd.root / "video.mp4"
    assert fd.media_path == fd.video_path and fd.media_kind == "video"
    assert fd.frames_dir is None and fd.groundtruth_dir is None
    assert fd.telemetry_path.name == "telemetry.csv"


def test_read_frames_and_groundtruth(tmp_path: Path, test_data: Path) -> None:
    """A frames/ folder stands in for the video, and groundtruth/ is carried as a path."""
    d = basic_dir(tmp_path, test_data)
    (d / "video.mp4").unlink()
    (d / "frames").mkdir()
    (d / "groundtruth").mkdir()
    (d / "groundtruth" / "poses.csv").write_text("frame_idx,x_m,y_m\n0,0,0\n")
    fd = read_flight_dir(d)
    assert fd.video_path is None
    assert fd.frames_dir == d / "frames" and fd.media_kind == "frames"
    assert fd.groundtruth_dir == d / "groundtruth"


def _rm(name: str) -> Callable[[Path], None]:
    def f(d: Path) -> None:
        (d / name).unlink()

    return f


def _write(name: str, text: str) -> Callable[[Path], None]:
    def f(d: Path) -> None:
        (d / name).write_text(text)

    return f


def _flight_json_without(key: str) -> Callable[[Path], None]:
    def f(d: Path) -> None:
        j = json.loads((d / "flight.json").read_text())
        del j[key]
        (d / "flight.json").write_text(json.dumps(j))

    return f


def _add_frames(d: Path) -> None:
    (d / "frames").mkdir()


BAD_DIRS = [
    (_rm("flight.json"), r"expected .*flight\.json, found no such file"),
    (
        _write("flight.json", '{"id": "x",\n  "drone": }'),
        r"flight\.json: expected valid JSON.*line 2",
    ),
    (_write("flight.json", "[1, 2]"), r"flight\.json: expected a JSON object, found list"),
    (_flight_json_without("camera"), r"flight\.json: expected a 'camera' field"),
    (_rm("video.mp4"), r"expected a video \(video\.mp4\) or a frames/ folder, found neither"),
    (_add_frames, r"expected video\.mp4 or frames/, found both"),
    (_write("video.mov", "x"), r"expected one video file, found 2 \(video\.mp4, video\.mov\)"),
    (_write("DJI_0001.SRT", "1\n"), r"expected one telemetry file, found 2 \(DJI_0001\.SRT"),
    (_rm("telemetry.csv"), r"expected a telemetry file .* found none"),
]


@pytest.mark.parametrize(("mutate", "message"), BAD_DIRS)
def test_bad_flight_dir(
    tmp_path: Path, test_data: Path, mutate: Callable[[Path], None], message: str
) -> None:
    """Each broken layout raises FlightFormatError naming the directory or file."""
    d = basic_dir(tmp_path, test_data)
    mutate(d)
    with pytest.raises(FlightFormatError, match=message) as e:
        read_flight_dir(d)
    assert str(d) in str(e.value)


def test_read_without_media_when_not_required(tmp_path: Path, test_data: Path) -> None:
    """With require_media=False a directory without video reads; media_path then raises."""
    d = basic_dir(tmp_path, test_data)
    (d / "video.mp4").unlink()
    fd = read_flight_dir(d, require_media=False)
    assert (fd.video_path, fd.frames_dir, fd.media_kind) == (None, None, "none")
    assert len(fd.telemetry) == 11
    with pytest.raises(FlightFormatError, match=r"expected a video or frames/ in flight dir"):
        _ = fd.media_path


def test_missing_directory(tmp_path: Path) -> None:
    """A path that is not a directory is a FlightFormatError naming it."""
    with pytest.raises(FlightFormatError, match=r"expected a flight directory at .*nope"):
        read_flight_dir(tmp_path / "nope")


def _flight() -> Flight:
    return Flight(
        id="w1",
        drone="sim-2",
        region=Region("town", 8.5, 47.25),
        camera=Intrinsics.from_fov(64, 48, 70.0),
        start_t=1700000100.0,
        fps=10.0,
        telemetry_offset_s=0.5,
        extra={"pilot": "ann"},
    )


def _telemetry() -> Telemetry:
    k = np.arange(5, dtype=np.float64)
    return Telemetry.from_columns(
        t=1700000100.0 + 0.5 * k,
        lon=8.5 + 1e-5 * k,
        lat=47.25 - 2e-5 * k,
        alt_m=50.0 + k,
        yaw_deg=[0.0, 90.0, 180.0, 270.0, 359.5],
    )


def test_write_read_round_trip(tmp_path: Path) -> None:
    """write_flight_dir then read_flight_dir gives back the same flight and telemetry."""
    video = make_video(tmp_path / "src.mp4")
    out = write_flight_dir(tmp_path / "out" / "w1", _flight(), _telemetry(), video_src=video)
    fd = read_flight_dir(out)
    assert fd.flight.to_dict() == _flight().to_dict()
    tel = _telemetry()
    for name in ("t", "lon", "lat", "alt_m", "yaw_deg"):
        np.testing.assert_allclose(
            getattr(fd.telemetry, name), getattr(tel, name), rtol=0, atol=1e-9
        )
    assert (out / "video.mp4").read_bytes() == video.read_bytes()
    assert sorted(p.name for p in out.parent.iterdir()) == ["w1"]


def test_write_frames_renumbers(tmp_path: Path) -> None:
    """Frame images are copied to frames/000000.jpg ... in the order given."""
    src = tmp_path / "imgs"
    src.mkdir()
    for name, body in [("b.jpg", b"B"), ("a.jpg", b"A")]:
        (src / name).write_bytes(body)
    out = write_flight_dir(
        tmp_path / "w", _flight(), _telemetry(), frames=[src / "b.jpg", src / "a.jpg"]
    )
    assert (out / "frames" / "000000.jpg").read_bytes() == b"B"
    assert (out / "frames" / "000001.jpg").read_bytes() == b"A"


def test_write_refuses_existing_and_overwrites(tmp_path: Path) -> None:
    """An existing target is an error unless overwrite=True, which replaces it whole."""
    video = make_video(tmp_path / "src.mp4")
    dest = tmp_path / "w"
    dest.mkdir()
    (dest / "old.txt").write_text("old")
    with pytest.raises(FlightFormatError, match=r"expected no file or folder at .*w, found one"):
        write_flight_dir(dest, _flight(), _telemetry(), video_src=video)
    write_flight_dir(dest, _flight(), _telemetry(), video_src=video, overwrite=True)
    assert sorted(p.name for p in dest.iterdir()) == ["flight.json", "telemetry.csv", "video.mp4"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["src.mp4", "w"]


def test_write_is_atomic_on_failure(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A failure half-way (the video copy) leaves neither the target nor a temp folder."""
    video = make_video(tmp_path / "src.mp4")

    def broken_copy(*_: object, **__: object) -> None:
        raise OSError("disk full")

    monkeypatch.setattr("skyquery.flight.io.shutil.copyfile", broken_copy)
    with pytest.raises(OSError, match="disk full"):
        write_flight_dir(tmp_path / "w", _flight(), _telemetry(), video_src=video)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["src.mp4"]


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({}, r"expected exactly one of video_src and frames, got neither"),
        ({"video_src": "a.mp4", "frames": "f"}, r"expected exactly one .* got both"),
        ({"video_src": "missing.mp4"}, r"video missing\.mp4 does not exist"),
        ({"frames": []}, r"expected at least one frame image, found none"),
    ],
)
def test_write_bad_arguments(tmp_path: Path, kwargs: dict[str, object], message: str) -> None:
    """Bad sources are FlightFormatErrors raised before anything is written."""
    with pytest.raises(FlightFormatError, match=message):
        write_flight_dir(tmp_path / "w", _flight(), _telemetry(), **kwargs)  # type: ignore[arg-type]
    assert not (tmp_path / "w").exists()


def test_partial_folder_is_refused(tmp_path: Path, test_data: Path) -> None:
    """A writer's leftover ``.NAME.partial-PID.x`` folder never reads as a flight."""
    d = basic_dir(tmp_path, test_data)
    partial = tmp_path / ".flight.partial-4242.ab12cd34"
    d.rename(partial)
    with pytest.raises(FlightFormatError, match=r"expected a complete flight directory, got .*"
                       r"partial-4242.*interrupted writer"):  # fmt: skip
        read_flight_dir(partial)


def test_promised_files_must_all_be_there(tmp_path: Path, test_data: Path) -> None:
    """A flight.json listing groundtruth/poses.csv is refused while that file is missing."""
    d = basic_dir(tmp_path, test_data)
    meta = json.loads((d / "flight.json").read_text())
    meta.setdefault("extra", {})["files"] = ["video.mp4", "telemetry.csv", "groundtruth/poses.csv"]
    (d / "flight.json").write_text(json.dumps(meta))
    with pytest.raises(FlightFormatError, match=r"lists, got no groundtruth/poses.csv \(an incomp"):
        read_flight_dir(d)
    (d / "groundtruth").mkdir()
    (d / "groundtruth/poses.csv").write_text("frame_idx\n")
    assert read_flight_dir(d).groundtruth_dir == d / "groundtruth"
    meta["extra"]["files"] = "video.mp4"
    (d / "flight.json").write_text(json.dumps(meta))
    with pytest.raises(FlightFormatError, match=r"expected extra.files to be a list"):
        read_flight_dir(d)


def test_staged_dir_renames_on_success_and_cleans_up_on_interrupt(tmp_path: Path) -> None:
    """The body writes to a hidden sibling; success renames it, KeyboardInterrupt removes it."""
    dest = tmp_path / "out"
    with pytest.raises(KeyboardInterrupt), staged_dir(dest) as tmp:
        assert tmp.parent == tmp_path and tmp.name.startswith(".out.partial-")
        assert is_partial(tmp)
        (tmp / "a.txt").write_text("half")
        raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []
    with staged_dir(dest) as tmp:
        (tmp / "a.txt").write_text("whole")
    assert [p.name for p in tmp_path.iterdir()] == ["out"]
    assert (dest / "a.txt").read_text() == "whole" and not is_partial(dest)


def test_write_restates_the_promised_files(tmp_path: Path) -> None:
    """A flight whose extra lists files is written with the list of what was really written."""
    video = make_video(tmp_path / "src.mp4")
    f = _flight()
    f = Flight.from_dict({**f.to_dict(), "extra": {"files": ["video.mp4", "layers/roads.png"]}})
    write_flight_dir(tmp_path / "w", f, _telemetry(), video_src=video)
    fd = read_flight_dir(tmp_path / "w")
    assert fd.flight.extra["files"] == ["telemetry.csv", "video.mp4"]
