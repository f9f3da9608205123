"""A region's default reference and its cached features in the store."""

from __future__ import annotations

import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from skyquery.align.reference_io import write_reference_geotiff
from skyquery.errors import NotFoundError
from skyquery.geo.crs import Region
from skyquery.store.catalog import Catalog
from skyquery.store.references import (
    load_features,
    reference_features,
    region_reference,
    set_region_reference,
)

DEMO = Region("demo", 8.68, 50.11)


def write_texture_geotiff(path: Path, region: Region = DEMO) -> Path:
    """A 300 x 200 px textured image at 0.25 m/px around the anchor, as a UTM 32N GeoTIFF."""
    rng = np.random.default_rng(4)
    img = cv2.GaussianBlur((rng.random((200, 300)) * 255).astype(np.uint8), (0, 0), 2.0)
    img = cv2.normalize(img, None, 0, 255, cv2.NORM_MINMAX)
    H = np.array([[4.0, 0.0, 150.0], [0.0, -4.0, 100.0], [0.0, 0.0, 1.0]])
    return write_reference_geotiff(path, img, H, region, "EPSG:32632", 0.25)


@pytest.fixture()
def demo_cat(cat: Catalog) -> Catalog:
    """The in-memory catalog with the region 'demo'."""
    cat.cursor().execute("INSERT INTO regions VALUES ('demo', 8.68, 50.11)")
    return cat


def test_the_default_reference_is_kept_per_region(demo_cat: Catalog, tmp_path: Path) -> None:
    """set_region_reference records the absolute path and the hash; a second call replaces."""
    a = write_texture_geotiff(tmp_path / "a.tif")
    assert region_reference(demo_cat, "demo") is None
    ref = set_region_reference(demo_cat, "demo", a)
    got = region_reference(demo_cat, "demo")
    assert got is not None and got.path == a.resolve() and got.sha256 == ref.sha256
    b = tmp_path / "b.tif"
    shutil.copyfile(a, b)
    set_region_reference(demo_cat, "demo", b)
    got = region_reference(demo_cat, "demo")
    assert got is not None and got.path == b.resolve() and got.sha256 == ref.sha256


def test_a_reference_needs_a_known_region(cat: Catalog, tmp_path: Path) -> None:
    """A region that is not in the store is a NotFoundError naming it."""
    with pytest.raises(NotFoundError, match="expected a region 'nowhere'"):
        set_region_reference(cat, "nowhere", write_texture_geotiff(tmp_path / "a.tif"))


def test_features_are_extracted_once_and_found_by_the_file_hash(
    demo_cat: Catalog, tmp_path: Path
) -> None:
    """The first call extracts and caches; a copy of the file elsewhere reads the cache."""
    a = write_texture_geotiff(tmp_path / "a.tif")
    first = reference_features(demo_cat, DEMO, a)
    assert first is not None and not first.cached and len(first.features) > 100
    b = tmp_path / "moved" / "a.tif"
    b.parent.mkdir()
    shutil.copyfile(a, b)
    again = reference_features(demo_cat, DEMO, b)
    assert again is not None and again.cached
    np.testing.assert_array_equal(again.features.xy_m, first.features.xy_m)
    np.testing.assert_array_equal(again.features.desc, first.features.desc)
    assert again.features.bounds_m == pytest.approx(first.features.bounds_m)
    assert again.features.extract_s == pytest.approx(first.features.extract_s)
    assert load_features(demo_cat, "demo", "0" * 64) is None


def test_the_region_default_is_used_when_no_file_is_given(
    demo_cat: Catalog, tmp_path: Path
) -> None:
    """No file: the region's default; none set: None; its file gone: NotFoundError."""
    assert reference_features(demo_cat, DEMO) is None
    assert reference_features(None, DEMO) is None
    a = write_texture_geotiff(tmp_path / "a.tif")
    set_region_reference(demo_cat, "demo", a)
    got = reference_features(demo_cat, DEMO)
    assert got is not None and got.path == a.resolve()
    a.unlink()
    with pytest.raises(NotFoundError, match=r"expected region 'demo''s reference at .*a\.tif"):
        reference_features(demo_cat, DEMO)
