"""The fast method anchored to a reference orthophoto and to GCPs, on a simulated flight."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from skyquery.align import AlignParams, FastAligner, frame_errors_m
from skyquery.align.gcp_file import Gcp, GcpList
from skyquery.align.ortho import orthoimage
from skyquery.align.reference import ReferenceFeatures, ReferenceMatcher, extract_features
from skyquery.align.reference_gcp import VideoGcps, gcp_residuals
from skyquery.align.reference_io import load_reference, write_reference_geotiff
from skyquery.errors import ParamError
from skyquery.sim import World, WorldParams
from skyquery.sim.gcp import observe_gcps, place_gcps

UTM17N = "EPSG:32617"
BOUNDS_M = (-110.0, -60.0, 110.0, 60.0)


@pytest.fixture(scope="module")
def flight(flight_factory) -> Any:  # type: ignore[no-untyped-def]
    """20 s at 5 fps, 480 x 270, the simulator's default telemetry noise (seed 11)."""
    return flight_factory(noise=True, seconds=20.0, seed=11)  # type: ignore[no-any-return]


def _features(tmp: Path, seed: int, shift_x_m: float = 0.0) -> ReferenceFeatures:
    """World ``seed``'s orthoimage at 0.2 m/px as a UTM GeoTIFF, read back and described."""
    w = World(WorldParams(seed=seed))
    img, H = orthoimage(w, BOUNDS_M, 0.2)
    # The image shows world point x at x + shift: a reference that is shifted east.
    H = H @ np.array([[1.0, 0.0, -shift_x_m], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    path = write_reference_geotiff(
        tmp / f"ref{seed}_{shift_x_m:g}.tif", img, H, w.region, UTM17N, 0.2
    )
    return extract_features(load_reference(path, w.region))


def _run(fl: Any, ref: ReferenceFeatures | None = None, gcps: VideoGcps | None = None):  # type: ignore[no-untyped-def]
    m = ReferenceMatcher(ref) if ref is not None else None
    a = FastAligner(fl.intr, AlignParams(scale=1.0), None, m, gcps)
    out = [
        a.push(k, float(fl.t[k]), im, fx)
        for k, (im, fx) in enumerate(zip(fl.images, fl.fixes, strict=True))
    ]
    a.close()
    err = frame_errors_m(fl.intr, np.stack([f.H_img_to_world for f in out]), fl.truth)
    return out, err, m


@pytest.fixture(scope="module")
def baseline(flight: Any):  # type: ignore[no-untyped-def]
    """The fast method without a reference."""
    return _run(flight)


def test_a_reference_brings_the_first_flight_to_decimetres(
    flight: Any, baseline, tmp_path_factory: pytest.TempPathFactory
) -> None:  # type: ignore[no-untyped-def]
    """With the world's own orthoimage as reference the error falls from GPS's metre to cm."""
    _, err0, _ = baseline
    out, err, m = _run(flight, _features(tmp_path_factory.mktemp("ref"), 1))
    assert float(np.median(err0)) > 0.8  # GPS-limited without it
    assert float(np.median(err)) < 0.25
    assert float(np.median(err)) < 0.25 * float(np.median(err0))
    assert m is not None and m.n_matched >= 0.8 * m.n_tried > 0
    assert sum(f.reason == "ok" for f in out) > 0.9 * len(out)


@pytest.mark.parametrize(
    ("seed", "shift_x_m", "reason"),
    [
        (2, 0.0, "reference: "),  # another city: nothing consistent to match
        (1, 20.0, "from the telemetry (limit 8 m / 10 deg)"),  # the right city, 20 m off
    ],
)
def test_a_wrong_reference_leaves_the_poses_to_the_map_and_gps(
    flight: Any,
    baseline,  # type: ignore[no-untyped-def]
    tmp_path_factory: pytest.TempPathFactory,
    seed: int,
    shift_x_m: float,
    reason: str,
) -> None:
    """A reference of another place or one shifted by 20 m is never used; frames say why."""
    out0, _, _ = baseline
    out, _, m = _run(flight, _features(tmp_path_factory.mktemp("bad"), seed, shift_x_m))
    assert m is not None and m.n_matched == 0 and m.n_tried > 5
    for f, f0 in zip(out, out0, strict=True):
        np.testing.assert_allclose(f.H_img_to_world, f0.H_img_to_world)
        # The reasons without the reference, plus the reference's own.
        assert set(f0.reason.split("; ")) <= set(f.reason.split("; "))
        assert "reference: " in f.reason
        assert f.quality <= f0.quality
    assert any(reason in f.reason for f in out)


def test_a_reference_that_does_not_cover_the_flight_says_so(flight: Any, baseline) -> None:  # type: ignore[no-untyped-def]
    """Features 5 km away: every frame is 'outside the reference' and posed as without it."""
    rng = np.random.default_rng(0)
    far = ReferenceFeatures(
        rng.uniform(5000.0, 5100.0, (500, 2)), rng.random((500, 128)).astype(np.float32),
        (5000.0, 5000.0, 5100.0, 5100.0), 0.2, "far",
    )  # fmt: skip
    out, _, _ = _run(flight, far)
    assert all("reference: outside the reference" in f.reason for f in out[1:])
    np.testing.assert_allclose(out[-1].H_img_to_world, baseline[0][-1].H_img_to_world)


def _gcps(fl: Any, n: int, noise_px: float, moved: dict[str, float] | None = None) -> GcpList:
    pts = place_gcps(fl.truth, fl.intr, n, seed=5)
    rows = observe_gcps(
        pts, [f"gcp{k + 1}" for k in range(n)], fl.truth,
        [("video.mp4", k) for k in range(len(fl.truth))], fl.intr, noise_px, seed=6,
    )  # fmt: skip
    moved = moved or {}
    rows = [replace(g, x_m=g.x_m + moved.get(g.label, 0.0)) for g in rows]
    return GcpList("local", tuple(rows))


def test_gcps_on_video_beat_gps_and_report_their_residuals(flight: Any, baseline) -> None:  # type: ignore[no-untyped-def]
    """5 GCPs at 1 px: the error shrinks, control residuals stay decimetres, none flagged."""
    _, err0, _ = baseline
    gl = _gcps(flight, 5, 0.25)  # 1 px at 1080p is 0.25 px at this 480 x 270 camera
    out, err, _ = _run(flight, gcps=VideoGcps.from_gcp_list(gl))
    assert float(np.median(err)) < 0.7 * float(np.median(err0))
    res = gcp_residuals(out, flight.intr, gl)
    assert {r.label for r in res} == {f"gcp{k}" for k in range(1, 6)}
    # A point seen alone is put exactly on its pixel; two seen together fit a rigid move.
    assert all(r.mean_m < 0.5 and not r.flagged for r in res)


def test_a_gcp_surveyed_10_m_off_is_not_used_and_is_flagged(flight: Any) -> None:
    """A point whose coordinates are 10 m wrong disagrees with the others and is flagged."""
    gl = _gcps(flight, 5, 0.25, moved={"gcp3": 10.0})
    out, _, _ = _run(flight, gcps=VideoGcps.from_gcp_list(gl))
    res = {r.label: r for r in gcp_residuals(out, flight.intr, gl)}
    assert res["gcp3"].flagged and res["gcp3"].mean_m > 5.0
    assert not any(r.flagged for k, r in res.items() if k != "gcp3")


def test_a_photo_gcp_list_has_no_video_frames() -> None:
    """Rows naming photos cannot anchor a video: a one-line error says what was expected."""
    gl = GcpList("EPSG:4326", (Gcp("gcp1", 0.0, 0.0, 0.0, 5.0, 5.0, "DJI_0083.JPG"),))
    with pytest.raises(
        ParamError, match=r"expected control points on video frames .* got none of 1"
    ):
        VideoGcps.from_gcp_list(gl)
