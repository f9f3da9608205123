"""Tests for skyquery.geo.raster: GeoJSON masks, GeoTIFF and PNG layers on a grid."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import rasterio
import rasterio.features
import shapely
from affine import Affine
from PIL import Image
from pyproj import Transformer
from shapely.geometry import LineString, Point, box, mapping

from skyquery.errors import ParamError, RasterError
from skyquery.geo.crs import Region
from skyquery.geo.grid import Grid
from skyquery.geo.raster import (
    RasterizeParams,
    ResampleParams,
    geojson_fraction,
    geojson_mask,
    grid_transform,
    rasterize_fraction,
    rasterize_mask,
    read_geotiff,
    read_png,
    read_world_file,
    threshold_mask,
)
from skyquery.geo.vector import load_geojson_local, read_geojson

G10 = Grid(origin_m=(0.0, 0.0), cell_m=10.0, shape=(8, 10))
REGION = Region("frankfurt", anchor_lon=8.68, anchor_lat=50.11)


def _block(rows: range, cols: range, shape: tuple[int, int] = (8, 10)) -> np.ndarray:
    m = np.zeros(shape, dtype=bool)
    m[rows.start : rows.stop, cols.start : cols.stop] = True
    return m


# ------------------------------------------------------------- vector layers


def test_grid_transform_by_hand() -> None:
    """The north-up affine of a 4x6 grid of 5 m cells at (100, 200) starts at its top-left."""
    g = Grid((100.0, 200.0), 5.0, (4, 6))
    assert grid_transform(g) == Affine(5.0, 0.0, 100.0, 0.0, -5.0, 220.0)


def test_square_mask_is_exactly_cells_2_to_4_by_3_to_5() -> None:
    """A local square x 30..60, y 20..50 rasterises to rows 2..4, columns 3..5 (row 0 south)."""
    mask = rasterize_mask([box(30.0, 20.0, 60.0, 50.0)], G10)
    assert mask.dtype == np.bool_
    assert np.array_equal(mask, _block(range(2, 5), range(3, 6)))


def test_square_in_lonlat_geojson_gives_the_same_cells() -> None:
    """The same square given as WGS84 GeoJSON through a Region gives the same cells."""
    lon, lat = REGION.to_lonlat([30.0, 60.0, 60.0, 30.0, 30.0], [20.0, 20.0, 50.0, 50.0, 20.0])
    fc = {
        "type": "FeatureCollection",
        "features": [
            {
                "type": "Feature",
                "properties": {},
                "geometry": {"type": "Polygon", "coordinates": [list(zip(lon, lat, strict=True))]},
            }
        ],
    }
    assert np.array_equal(geojson_mask(fc, G10, REGION), _block(range(2, 5), range(3, 6)))


def test_all_touched_takes_cells_without_centres() -> None:
    """A square x 36..44, y 26..34 holds no centre but touches cells (2..3, 3..4)."""
    sq = [box(36.0, 26.0, 44.0, 34.0)]
    assert not rasterize_mask(sq, G10).any()
    touched = rasterize_mask(sq, G10, RasterizeParams(all_touched=True))
    assert np.array_equal(touched, _block(range(2, 4), range(3, 5)))


def test_two_metre_line_along_row_of_centres_is_that_row() -> None:
    """A 2 m wide line along y = 25 (the centres of row 2) marks exactly row 2."""
    lon, lat = REGION.to_lonlat([0.0, 100.0], [25.0, 25.0])
    line = {"type": "LineString", "coordinates": [[lon[0], lat[0]], [lon[1], lat[1]]]}
    mask = geojson_mask(line, G10, REGION, params=RasterizeParams(line_width_m=2.0))
    assert np.array_equal(mask, _block(range(2, 3), range(0, 10)))


def test_fraction_of_half_covered_column() -> None:
    """A square x 35..60, y 20..50 covers column 3 by half and columns 4..5 fully in rows 2..4."""
    frac = rasterize_fraction([box(35.0, 20.0, 60.0, 50.0)], G10)
    expected = np.zeros((8, 10))
    expected[2:5, 3] = 0.5
    expected[2:5, 4:6] = 1.0
    np.testing.assert_allclose(frac, expected, atol=1e-12)


def test_fraction_merges_overlaps_and_buffers_points() -> None:
    """Overlapping squares count their union once; a point of width 2 m covers a 32-gon."""
    frac = rasterize_fraction([box(0, 0, 10, 10), box(5, 0, 15, 10)], G10)
    assert frac[0, :3].tolist() == pytest.approx([1.0, 0.5, 0.0])
    dot = rasterize_fraction([Point(55.0, 55.0)], G10, RasterizeParams(line_width_m=2.0))
    # shapely buffers with 8 segments a quarter: a regular 32-gon of area 16 sin(pi/16) r^2.
    assert dot.sum() * 100.0 == pytest.approx(16.0 * np.sin(np.pi / 16.0))
    assert dot[5, 5] == dot.max()


def test_local_geojson_and_fraction_entry_point() -> None:
    """crs='local' takes GeoJSON as region metres; geojson_fraction matches the shapes' area."""
    feat = {"type": "Feature", "properties": {}, "geometry": mapping(box(0.0, 0.0, 25.0, 10.0))}
    frac = geojson_fraction(feat, G10, None, crs="local")
    assert frac[0, :4].tolist() == pytest.approx([1.0, 1.0, 0.5, 0.0])
    assert frac.sum() * G10.cell_area_m2 == pytest.approx(250.0)


@pytest.mark.parametrize(
    ("source", "match"),
    [
        (
            "raster_topology.geojson",
            r"Feature or Geometry in .*raster_topology\.geojson, got type 'Topology'",
        ),
        ("raster_not_json.geojson", r"expected JSON in GeoJSON file .*raster_not_json\.geojson"),
        (
            "raster_feature_not_feature.geojson",
            r"feature 0 in .*feature_not_feature\.geojson to be a GeoJSON Feature",
        ),
        (
            "raster_missing.geojson",
            r"expected a GeoJSON file at .*raster_missing\.geojson, found nothing",
        ),
    ],
)
def test_bad_geojson_files(test_data: Path, source: str, match: str) -> None:
    """GeoJSON that is missing, not JSON, or not a FeatureCollection/Geometry raises RasterError."""
    with pytest.raises(RasterError, match=match):
        read_geojson(test_data / source)


def test_geojson_that_is_a_list_is_rejected() -> None:
    """A JSON array is not GeoJSON."""
    with pytest.raises(RasterError, match=r"FeatureCollection, Feature or Geometry, got list"):
        read_geojson([1, 2])  # type: ignore[arg-type]


def test_line_without_width_is_rejected() -> None:
    """Rasterising a line without line_width_m raises ParamError naming the geometry."""
    with pytest.raises(ParamError, match=r"line_width_m is needed .* got None for a LineString"):
        rasterize_mask([LineString([(0, 5), (50, 5)])], G10)


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (
            lambda: RasterizeParams(line_width_m=0.0),
            r"line_width_m must be a finite number > 0 or None, got 0\.0",
        ),
        (lambda: RasterizeParams(line_width_m=float("inf")), r"line_width_m must be .* got inf"),
        (lambda: RasterizeParams(all_touched="yes"), r"all_touched must be a bool, got 'yes'"),
        (
            lambda: ResampleParams(resampling="lanczos"),
            r"resampling must be one of \[.*\], got 'lanczos'",
        ),
        (lambda: ResampleParams(band=0), r"band must be an integer >= 1 \(1-based\), got 0"),
    ],
)
def test_bad_params(make: object, match: str) -> None:
    """Invalid rasterise/resample parameters raise ParamError with the bad value."""
    with pytest.raises(ParamError, match=match):
        make()  # type: ignore[operator]


def test_threshold_mask() -> None:
    """threshold_mask keeps values >= (or <=) the threshold and never NaN."""
    v = np.array([[0.2, np.nan], [0.5, 0.9]])
    assert threshold_mask(v, 0.5).tolist() == [[False, False], [True, True]]
    assert threshold_mask(v, 0.5, above=False).tolist() == [[True, False], [True, False]]


# ------------------------------------------------------------------ PNG layers


def _pattern_png(tmp_path: Path, world: str | None) -> Path:
    """A 4x6 grey PNG whose pixel (row, col) is 10 * row + col; row 0 is the top (north)."""
    img = (10 * np.arange(4)[:, None] + np.arange(6)[None, :]).astype(np.uint8)
    path = tmp_path / "pattern.png"
    Image.fromarray(img, mode="L").save(path)
    if world is not None:
        # 2 m pixels; upper-left pixel centre at (1, 7): the image spans x 0..12, y 0..8.
        (tmp_path / f"pattern{world}").write_text("2.0\n0.0\n0.0\n-2.0\n1.0\n7.0\n")
    return path


@pytest.mark.parametrize("suffix", [".pgw", ".pngw", ".wld"])
def test_png_with_world_file_nearest_on_aligned_grid(tmp_path: Path, suffix: str) -> None:
    """On a grid aligned with the pixels, cell (i, j) holds pixel (3 - i, j) = 10 * (3 - i) + j."""
    png = _pattern_png(tmp_path, suffix)
    g = Grid((0.0, 0.0), 2.0, (4, 6))
    vals = read_png(png, g, params=ResampleParams(resampling="nearest"))
    assert vals[0, 0] == 30.0 and vals[3, 5] == 5.0 and vals[1, 2] == 22.0
    i, j = np.meshgrid(np.arange(4), np.arange(6), indexing="ij")
    assert np.array_equal(vals, 10.0 * (3 - i) + j)


def test_png_average_onto_coarser_grid(tmp_path: Path) -> None:
    """4 m cells average 2x2 pixels: cell (0, 0) = mean(20, 21, 30, 31) and so on."""
    png = _pattern_png(tmp_path, ".pgw")
    vals = read_png(png, Grid((0.0, 0.0), 4.0, (2, 3)), params=ResampleParams(resampling="average"))
    assert vals.tolist() == [[25.5, 27.5, 29.5], [5.5, 7.5, 9.5]]


def test_png_with_bounds_and_partial_overlap(tmp_path: Path) -> None:
    """Explicit bounds place the image; grid cells west of it are NaN."""
    png = _pattern_png(tmp_path, None)
    g = Grid((-2.0, 0.0), 2.0, (4, 7))
    vals = read_png(png, g, bounds_m=(0.0, 0.0, 12.0, 8.0), params=ResampleParams("nearest"))
    assert np.isnan(vals[:, 0]).all()
    assert vals[:, 1].tolist() == [30.0, 20.0, 10.0, 0.0]
    assert vals[0, 6] == 35.0
    assert threshold_mask(vals, 30.0).sum() == 6


def test_png_channel_choice(tmp_path: Path) -> None:
    """band=2 reads the green channel of an RGB PNG."""
    rgb = np.zeros((2, 2, 3), dtype=np.uint8)
    rgb[..., 1] = [[1, 2], [3, 4]]
    path = tmp_path / "rgb.png"
    Image.fromarray(rgb, mode="RGB").save(path)
    vals = read_png(path, Grid((0.0, 0.0), 1.0, (2, 2)), bounds_m=(0, 0, 2, 2),
                    params=ResampleParams("nearest", band=2))  # fmt: skip
    assert vals.tolist() == [[3.0, 4.0], [1.0, 2.0]]


def test_png_errors(tmp_path: Path, test_data: Path) -> None:
    """A PNG without world file or bounds, off the grid, unreadable or missing: RasterError."""
    png = _pattern_png(tmp_path, None)
    no_world = r"expected a world file \(\.pgw, \.pngw or \.wld\) beside .*pattern\.png or bounds_m"
    with pytest.raises(RasterError, match=no_world):
        read_png(png, G10)
    off_grid = r"expected .*pattern\.png to overlap the grid \(0\.0, 0\.0, 100\.0, 80\.0\)"
    with pytest.raises(RasterError, match=off_grid):
        read_png(png, G10, bounds_m=(500.0, 500.0, 512.0, 508.0))
    with pytest.raises(
        RasterError, match=r"expected a readable image at .*raster_not_an_image\.png"
    ):
        read_png(test_data / "raster_not_an_image.png", G10, bounds_m=(0, 0, 1, 1))
    with pytest.raises(RasterError, match=r"expected an? image file at .*nope\.png, found nothing"):
        read_png(tmp_path / "nope.png", G10)
    with pytest.raises(RasterError, match=r"expected channel 2 in .*pattern\.png, found 1 channel"):
        read_png(png, G10, bounds_m=(0, 0, 12, 8), params=ResampleParams(band=2))


def test_world_file_five_lines(test_data: Path) -> None:
    """A world file with five lines raises RasterError naming the file."""
    five = r"six numbers .* in world file .*raster_five_lines\.pgw, found 5 line"
    with pytest.raises(RasterError, match=five):
        read_world_file(test_data / "raster_five_lines.pgw")


def test_world_file_to_corner_affine(tmp_path: Path) -> None:
    """World file A D B E C F = 2 0 0 -2 1 7 gives the corner affine (2, 0, 0, 0, -2, 8)."""
    png = _pattern_png(tmp_path, ".wld")
    assert read_world_file(png.with_suffix(".wld")) == Affine(2.0, 0.0, 0.0, 0.0, -2.0, 8.0)


def test_geotiff_errors(tmp_path: Path, test_data: Path) -> None:
    """A missing or unreadable GeoTIFF raises RasterError naming the file."""
    with pytest.raises(RasterError, match=r"expected a raster file at .*nope\.tif, found nothing"):
        read_geotiff(tmp_path / "nope.tif", G10, REGION)
    with pytest.raises(
        RasterError, match=r"expected a readable raster at .*raster_not_a_tiff\.tif"
    ):
        read_geotiff(test_data / "raster_not_a_tiff.tif", G10, REGION)


# ------------------------------------------------------- the real GeoTIFF

_UTM = "EPSG:32616"
_CENTRE_UTM = (733826.0, 3724914.0)  # centre of the 900x900 px, 0.5 m raster


@pytest.fixture(scope="module")
def sat(shared_data: Path) -> dict[str, object]:
    """The satellite GeoTIFF, its labels, a Region at its centre and a 2 m grid of 400 m."""
    folder = shared_data / "imagery" / "satellite_geotiff"
    lon, lat = Transformer.from_crs(_UTM, "EPSG:4326", always_xy=True).transform(*_CENTRE_UTM)
    region = Region("satellite", anchor_lon=lon, anchor_lat=lat)
    grid = Grid.covering((-200.0, -200.0, 200.0, 200.0), 2.0)
    return {
        "tif": folder / "sample_geotiff.tif",
        "labels": folder / "geotiff_labels.geojson",
        "region": region,
        "grid": grid,
    }


def _utm_of_local(region: Region, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    lon, lat = region.to_lonlat(x, y)
    e, n = Transformer.from_crs("EPSG:4326", _UTM, always_xy=True).transform(lon, lat)
    return np.asarray(e), np.asarray(n)


def test_geotiff_nearest_equals_pixel_at_same_point(sat: dict) -> None:
    """Nearest resampling: a cell's value is the raster pixel read directly at the cell centre."""
    grid, region = sat["grid"], sat["region"]
    vals = read_geotiff(sat["tif"], grid, region, ResampleParams(resampling="nearest"))
    assert vals.shape == (200, 200) and not np.isnan(vals).any()
    ids = np.random.default_rng(7).choice(grid.n_cells, 12, replace=False)
    e, n = _utm_of_local(region, *grid.id_centre_m(ids))
    with rasterio.open(sat["tif"]) as ds:
        direct = np.array([p[0] for p in ds.sample(list(zip(e, n, strict=True)))], dtype=float)
    i, j = grid.id_to_ij(ids)
    assert vals[i, j].tolist() == direct.tolist()


def test_geotiff_average_equals_mean_of_pixels_in_cell(sat: dict) -> None:
    """Average resampling: a cell's value is within 2 % of the mean of 16x16 samples inside it."""
    grid, region = sat["grid"], sat["region"]
    vals = read_geotiff(sat["tif"], grid, region, ResampleParams(resampling="average"))
    ids = np.random.default_rng(3).choice(grid.n_cells, 8, replace=False)
    x, y = grid.id_centre_m(ids)
    off = ((np.arange(16) + 0.5) / 16 - 0.5) * grid.cell_m
    ox, oy = (a.ravel() for a in np.meshgrid(off, off))
    e, n = _utm_of_local(region, (x[:, None] + ox).ravel(), (y[:, None] + oy).ravel())
    with rasterio.open(sat["tif"]) as ds:
        samples = np.array([p[0] for p in ds.sample(list(zip(e, n, strict=True)))], dtype=float)
    i, j = grid.id_to_ij(ids)
    np.testing.assert_allclose(vals[i, j], samples.reshape(8, -1).mean(axis=1), rtol=0.02)


def test_labels_crs_is_utm_16n(sat: dict) -> None:
    """The labels carry a legacy 'crs' member, EPSG:32616, with 43 building polygons."""
    geoms, crs = read_geojson(sat["labels"])
    assert crs is not None and crs.to_epsg() == 32616
    assert len(geoms) == 43 and set(shapely.get_type_id(geoms).tolist()) == {3}


def test_building_cells_match_building_area(sat: dict) -> None:
    """Building cells (centre rule) match the buildings' local area share within 0.2 points."""
    grid, region = sat["grid"], sat["region"]
    geoms = load_geojson_local(sat["labels"], region)
    area = shapely.intersection(shapely.union_all(geoms), box(*grid.bounds_m)).area
    share = area / (400.0 * 400.0)
    assert share == pytest.approx(0.0439, abs=5e-4)  # about 7 000 m2 of 160 000 m2
    mask = geojson_mask(sat["labels"], grid, region)
    assert mask.mean() == pytest.approx(share, abs=2e-3)
    frac = geojson_fraction(sat["labels"], grid, region)
    assert frac.mean() == pytest.approx(share, rel=1e-9)
    # grid.cells_in_polygon (shapely, centre rule) agrees with rasterio's mask.
    ids = np.unique(np.concatenate([grid.cells_in_polygon(g) for g in geoms]))
    assert np.array_equal(grid.mask_of(ids), mask)


def test_building_mask_lines_up_with_raster(sat: dict, tmp_path: Path) -> None:
    """Footprints burnt into the raster's pixels and read back as a layer match the vector mask."""
    grid, region = sat["grid"], sat["region"]
    with rasterio.open(sat["tif"]) as ds:
        profile = ds.profile
        burnt = rasterio.features.rasterize(
            ((g, 1) for g in read_geojson(sat["labels"])[0]),
            out_shape=(ds.height, ds.width),
            transform=ds.transform,
            dtype="uint8",
        )
    profile.update(dtype="uint8", nodata=None)
    label_tif = tmp_path / "labels.tif"
    with rasterio.open(label_tif, "w", **profile) as out:
        out.write(burnt, 1)
    from_raster = threshold_mask(
        read_geotiff(label_tif, grid, region, ResampleParams(resampling="nearest")), 0.5
    )
    from_vector = geojson_mask(sat["labels"], grid, region)

    def iou(a: np.ndarray, b: np.ndarray) -> float:
        return float((a & b).sum() / (a | b).sum())

    assert iou(from_raster, from_vector) > 0.93
    # One cell (2 m) off is clearly worse, so the test would see a misalignment.
    assert iou(from_raster[1:], from_vector[:-1]) < 0.85
    assert iou(from_raster[:, 1:], from_vector[:, :-1]) < 0.85


def test_geotiff_off_the_grid(sat: dict) -> None:
    """A grid 10 km from the raster raises RasterError saying where each one is."""
    far = Grid((10_000.0, 10_000.0), 2.0, (10, 10))
    off = r"sample_geotiff\.tif to overlap the grid \(10000\.0, 10000\.0, 10020\.0, 10020\.0\), but"
    with pytest.raises(RasterError, match=off):
        read_geotiff(sat["tif"], far, sat["region"])


def test_geotiff_band_out_of_range(sat: dict) -> None:
    """Asking for band 2 of a one-band GeoTIFF raises RasterError."""
    with pytest.raises(
        RasterError, match=r"expected band 2 in .*sample_geotiff\.tif, found 1 band"
    ):
        read_geotiff(sat["tif"], sat["grid"], sat["region"], ResampleParams(band=2))


def test_labels_json_roundtrip_through_mapping(sat: dict) -> None:
    """Passing the parsed labels (a mapping) gives the same mask as passing the path."""
    grid, region = sat["grid"], sat["region"]
    obj = json.loads(Path(sat["labels"]).read_text())
    assert np.array_equal(
        geojson_mask(obj, grid, region), geojson_mask(sat["labels"], grid, region)
    )


def test_png_with_utm_world_file_equals_geotiff(sat: dict, tmp_path: Path) -> None:
    """The GeoTIFF saved as a 16-bit PNG with a UTM world file reads back identically."""
    with rasterio.open(sat["tif"]) as ds:
        pixels, t = ds.read(1), ds.transform
    png = tmp_path / "sat.png"
    Image.fromarray(pixels.astype(np.uint16)).save(png)
    # A world file names the centre of the upper-left pixel.
    centre = (t.c + 0.5 * t.a, t.f + 0.5 * t.e)
    png.with_suffix(".pgw").write_text(f"{t.a}\n{t.d}\n{t.b}\n{t.e}\n{centre[0]}\n{centre[1]}\n")
    nearest = ResampleParams(resampling="nearest")
    from_png = read_png(png, sat["grid"], region=sat["region"], crs=_UTM, params=nearest)
    from_tif = read_geotiff(sat["tif"], sat["grid"], sat["region"], nearest)
    assert np.array_equal(from_png, from_tif)
