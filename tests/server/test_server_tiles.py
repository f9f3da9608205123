"""Tiles: the region's layers as the basemap, the aligned frames as the orthomosaic, in place."""

from __future__ import annotations

import io
import math
from pathlib import Path

import numpy as np
import pytest
import shapely
from _server_fixtures import H_IMG_TO_WORLD, N_FRAMES, REGION, START_T, TestClient, add_flight
from PIL import Image
from pyproj import Transformer

from skyquery.align.frames_table import FramesTable
from skyquery.server import create_app
from skyquery.server.tiles import GROUND_COLOUR, LAYER_COLOURS, MERCATOR_HALF_M
from skyquery.store.catalog import Catalog
from skyquery.store.layers import RegionLayer, put_region_layers

Z = 22
#: The one frame with a homography (grey value 10 * 7 = 70 in the test video).
ORTHO_FRAME = 7


def _png(mask: np.ndarray) -> bytes:
    buf = io.BytesIO()
    Image.fromarray((mask * 255).astype(np.uint8), "L").save(buf, format="PNG")
    return buf.getvalue()


@pytest.fixture()
def tiles_client(tmp_path: Path, video: Path):  # type: ignore[no-untyped-def]
    """A store with one flight (only frame 7 aligned) and a 'roads' layer: x < 20 m of 0..40 m."""
    db = tmp_path / "t.duckdb"
    with Catalog.open(db) as cat:
        add_flight(cat, 0, video)
        H = np.full((N_FRAMES, 3, 3), np.nan)
        H[ORTHO_FRAME] = H_IMG_TO_WORLD
        cat.put_frames(
            "f0",
            FramesTable(
                frame_idx=np.arange(N_FRAMES),
                t=START_T + 0.1 * np.arange(N_FRAMES),
                footprint=[shapely.box(0, 0, 40, 40)] * N_FRAMES,
                H_img_to_world=H,
            ),
        )
        mask = np.zeros((40, 40), dtype=bool)
        mask[:, :20] = True  # 1 m pixels, columns 0..19 = x 0..20 m
        world = "1.0\n0.0\n0.0\n-1.0\n0.5\n39.5\n"  # upper-left pixel centre (0.5, 39.5)
        with cat.transaction() as cur:
            put_region_layers(cur, "lot", [RegionLayer("roads", _png(mask), world)])
    app = create_app(db, token="tiles-token-123")
    with TestClient(app, raise_server_exceptions=False) as c:
        yield c
    app.state.server.close()


def _tile_of(x_m: float, y_m: float) -> tuple[int, int, int, int]:
    """(x, y, col, row): the zoom-Z tile holding local point (x_m, y_m) and its pixel there."""
    lon, lat = REGION.to_lonlat([x_m], [y_m])
    ex, ny = Transformer.from_crs("EPSG:4326", "EPSG:3857", always_xy=True).transform(
        lon[0], lat[0]
    )
    fx = (ex + MERCATOR_HALF_M) / (2 * MERCATOR_HALF_M) * 2**Z
    fy = (MERCATOR_HALF_M - ny) / (2 * MERCATOR_HALF_M) * 2**Z
    return int(fx), int(fy), int((fx % 1) * 256), int((fy % 1) * 256)


def _pixel(client, x_m: float, y_m: float, layers: str) -> tuple[int, ...]:  # type: ignore[no-untyped-def]
    tx, ty, col, row = _tile_of(x_m, y_m)
    r = client.get(f"/tiles/{Z}/{tx}/{ty}.png?layers={layers}")
    assert r.status_code == 200 and r.headers["content-type"] == "image/png"
    img = np.asarray(Image.open(io.BytesIO(r.content)))
    assert img.shape == (256, 256, 4)
    return tuple(int(v) for v in img[row, col])


def test_basemap_paints_the_layer_where_its_mask_is(tiles_client) -> None:  # type: ignore[no-untyped-def]
    """At x = 10 m the road colour, at x = 30 m the ground, 200 m away nothing (transparent)."""
    assert _pixel(tiles_client, 10.0, 20.0, "basemap") == LAYER_COLOURS["roads"]
    assert _pixel(tiles_client, 30.0, 20.0, "basemap") == GROUND_COLOUR
    assert _pixel(tiles_client, -200.0, -200.0, "basemap")[3] == 0


def test_ortho_warps_the_aligned_frame_into_place(tiles_client) -> None:  # type: ignore[no-untyped-def]
    """Inside the frame's footprint the tile shows frame 7 (grey 70); outside it, nothing."""
    r, g, b, a = _pixel(tiles_client, 30.0, 20.0, "ortho")
    assert a == 255 and all(abs(v - 70) <= 4 for v in (r, g, b))
    assert _pixel(tiles_client, 45.0, 20.0, "ortho")[3] == 0
    # Both layers: the frame is painted over the basemap.
    assert abs(_pixel(tiles_client, 10.0, 20.0, "basemap,ortho")[0] - 70) <= 4


def test_region_lists_its_layers_and_extent(tiles_client) -> None:  # type: ignore[no-untyped-def]
    """The region shows its layer and lon/lat bounds covering the 40 m square."""
    reg = tiles_client.get("/api/regions/lot").json()["region"]
    assert reg["layers"] == ["roads"]
    lon, lat = REGION.to_lonlat([0.0, 40.0], [0.0, 40.0])
    w, s, e, n = reg["bounds_lonlat"]
    assert w == pytest.approx(lon[0], abs=1e-7) and e == pytest.approx(lon[1], abs=1e-7)
    assert s == pytest.approx(lat[0], abs=1e-7) and n == pytest.approx(lat[1], abs=1e-7)
    png = tiles_client.get("/api/regions/lot/layers/roads.png")
    assert png.status_code == 200 and np.asarray(Image.open(io.BytesIO(png.content)))[0, :20].all()
    assert tiles_client.get("/api/regions/lot/layers/rivers.png").status_code == 404


def test_tiles_outside_the_grid_are_404(tiles_client) -> None:  # type: ignore[no-untyped-def]
    """z above 24, x or y past 2^z - 1, or an unknown region are 404; a bad layer is 422."""
    assert tiles_client.get("/tiles/25/0/0.png").status_code == 404
    assert tiles_client.get("/tiles/2/4/0.png").status_code == 404
    assert tiles_client.get("/tiles/2/0/-1.png").status_code in (404, 422)
    assert tiles_client.get("/tiles/2/0/0.png?region=nowhere").status_code == 404
    r = tiles_client.get("/tiles/2/0/0.png?layers=basemap,satellite")
    assert r.status_code == 422 and "expected layers among basemap, ortho" in r.json()["error"]
    assert math.isclose(MERCATOR_HALF_M, 20037508.342789244)
