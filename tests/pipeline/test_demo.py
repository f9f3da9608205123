"""Tests for the demo pipeline: simulate, ingest, summarise, draw."""

from __future__ import annotations

from pathlib import Path

import pytest
from PIL import Image

from skyquery.errors import ParamError
from skyquery.pipeline.demo import DemoParams, run_demo


def test_demo_end_to_end(tmp_path: Path) -> None:
    """A 6 s demo flight: frame, telemetry and aligned-frame counts, errors of metres, two PNGs."""
    s = run_demo(
        tmp_path / "demo", DemoParams(minutes=0.1, fps=5.0, camera_scale=0.1, altitude_m=15.0)
    )
    assert s.n_frames == 30  # 6 s at 5 fps
    assert s.n_telemetry == 61  # 6 s at 10 Hz, both ends included
    assert s.store_rows == {"regions": 1, "flights": 1, "telemetry": 61, "frames": 30}
    # The simulator's GPS bias is 1.5 m per axis with 0.3 m white noise: errors of metres.
    assert 0.1 < s.gps_error_median_m < 6.0
    # Direct georeferencing inherits the GPS bias; every frame gets an error either way.
    assert 0.1 < s.align_direct_median_m < 6.0
    assert 0.0 < s.align_fast_median_m < 6.0
    with Image.open(s.frame_png) as im:
        assert im.size[0] >= 150
    with Image.open(s.map_png) as im:
        assert im.size == (990, 990)
    assert (tmp_path / "demo" / "flight" / "video.mp4").stat().st_size > 0


def test_demo_replaces_its_folder(tmp_path: Path) -> None:
    """Running the demo twice into one folder starts afresh instead of conflicting."""
    p = DemoParams(minutes=0.05, fps=2.0, camera_scale=0.1, altitude_m=15.0)
    run_demo(tmp_path / "d", p)
    (tmp_path / "d" / "stale.txt").write_text("old")
    s = run_demo(tmp_path / "d", p)
    assert not (tmp_path / "d" / "stale.txt").exists()
    assert s.store_rows["flights"] == 1


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"minutes": 0.0}, r"minutes must be in \(0, 60\], got 0.0"),
        ({"fps": 100.0}, r"fps must be in \(0, 60\], got 100.0"),
        ({"camera_scale": 2.0}, r"camera_scale must be in \[0.05, 1\], got 2.0"),
    ],
)
def test_demo_params(kwargs: dict, match: str) -> None:  # type: ignore[type-arg]
    """Out-of-range demo settings are rejected with the bad value."""
    with pytest.raises(ParamError, match=match):
        DemoParams(**kwargs)
