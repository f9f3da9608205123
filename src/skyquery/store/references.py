"""Reference orthophotos in the store: a region's default reference and its cached features.

Tables (created here, on first use, like :mod:`skyquery.store.models`):

* ``region_references``: region (primary key), path (absolute), sha256, set_t: the
  reference that ``skyquery align`` uses for a region's flights when none is given.
* ``reference_features``: region, sha256, resolution_m, x0_m, y0_m, x1_m, y1_m, n,
  xy (N x 2 float64 as a BLOB), descriptor (N x 128 float32 as a BLOB), extract_s,
  created_t. One row per region and reference file content: the SIFT features are
  extracted once per region (their cost, ``extract_s``, is reported apart from the
  alignment's) and found again by the file's hash, wherever the file has moved.

:func:`reference_features` is the one entry point of the aligner's callers: the
features of an explicit file or of the region's default, from the cache or extracted and
cached.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from skyquery.align.reference import ReferenceFeatures, ReferenceParams, extract_features
from skyquery.align.reference_io import file_sha256, load_reference
from skyquery.errors import NotFoundError
from skyquery.geo.crs import Region
from skyquery.store.catalog import Catalog

_SCHEMA = """
CREATE TABLE IF NOT EXISTS region_references (
    region VARCHAR PRIMARY KEY, path VARCHAR NOT NULL, sha256 VARCHAR NOT NULL,
    set_t DOUBLE NOT NULL);
CREATE TABLE IF NOT EXISTS reference_features (
    region VARCHAR NOT NULL, sha256 VARCHAR NOT NULL, resolution_m DOUBLE NOT NULL,
    x0_m DOUBLE NOT NULL, y0_m DOUBLE NOT NULL, x1_m DOUBLE NOT NULL, y1_m DOUBLE NOT NULL,
    n BIGINT NOT NULL, xy BLOB NOT NULL, descriptor BLOB NOT NULL, extract_s DOUBLE NOT NULL,
    created_t DOUBLE NOT NULL, PRIMARY KEY (region, sha256));
"""


@dataclass(frozen=True)
class RegionReference:
    """A region's default reference: the file and its content hash."""

    region: str
    path: Path
    sha256: str
    set_t: float


@dataclass(frozen=True, eq=False)
class LoadedReference:
    """What :func:`reference_features` found: the features, the file, whether cached."""

    features: ReferenceFeatures
    path: Path
    cached: bool


def _ensure(cat: Catalog) -> None:
    with cat.transaction() as cur:
        cur.execute(_SCHEMA)


def set_region_reference(cat: Catalog, region: str, path: str | Path) -> RegionReference:
    """Make ``path`` the default reference of ``region`` (which must exist in the store)."""
    cat.get_region(region)  # NotFoundError names the store
    file = Path(path).resolve()
    ref = RegionReference(region, file, file_sha256(file), time.time())
    with cat.transaction() as cur:
        cur.execute(_SCHEMA)
        cur.execute("DELETE FROM region_references WHERE region = ?", [region])
        cur.execute(
            "INSERT INTO region_references VALUES (?, ?, ?, ?)",
            [region, str(ref.path), ref.sha256, ref.set_t],
        )
    return ref


def region_reference(cat: Catalog, region: str) -> RegionReference | None:
    """The default reference of ``region``, or None when it has none."""
    _ensure(cat)
    rows = cat.query(
        "SELECT path, sha256, set_t FROM region_references WHERE region = ?", [region]
    ).to_pylist()
    if not rows:
        return None
    r = rows[0]
    return RegionReference(region, Path(r["path"]), r["sha256"], float(r["set_t"]))


def save_features(cat: Catalog, region: str, feats: ReferenceFeatures) -> None:
    """Cache a reference's features for ``region`` (replacing those of the same file)."""
    x0, y0, x1, y1 = feats.bounds_m
    xy = np.ascontiguousarray(feats.xy_m, dtype=np.float64).tobytes()
    desc = np.ascontiguousarray(feats.desc, dtype=np.float32).tobytes()
    with cat.transaction() as cur:
        cur.execute(_SCHEMA)
        cur.execute(
            "DELETE FROM reference_features WHERE region = ? AND sha256 = ?",
            [region, feats.sha256],
        )
        cur.execute(
            "INSERT INTO reference_features VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
            [
                region,
                feats.sha256,
                feats.resolution_m,
                x0,
                y0,
                x1,
                y1,
                len(feats),
                xy,
                desc,
                feats.extract_s,
                time.time(),
            ],
        )


def load_features(cat: Catalog, region: str, sha256: str) -> ReferenceFeatures | None:
    """The cached features of the reference file with hash ``sha256``, or None."""
    _ensure(cat)
    rows = cat.query(
        "SELECT resolution_m, x0_m, y0_m, x1_m, y1_m, n, xy, descriptor, extract_s "
        "FROM reference_features WHERE region = ? AND sha256 = ?",
        [region, sha256],
    ).to_pylist()
    if not rows:
        return None
    r = rows[0]
    n = int(r["n"])
    xy = np.frombuffer(r["xy"], dtype=np.float64).reshape(n, 2).copy()
    desc = np.frombuffer(r["descriptor"], dtype=np.float32).reshape(n, 128).copy()
    bounds = (float(r["x0_m"]), float(r["y0_m"]), float(r["x1_m"]), float(r["y1_m"]))
    return ReferenceFeatures(
        xy, desc, bounds, float(r["resolution_m"]), sha256, float(r["extract_s"])
    )


def reference_features(
    cat: Catalog | None,
    region: Region,
    path: str | Path | None = None,
    params: ReferenceParams | None = None,
) -> LoadedReference | None:
    """The features of ``path``, or of the region's default reference (None without one).

    With a store, features are looked up by the file's hash and extracted and cached
    when absent; without one (``cat`` None) they are extracted. A default reference
    whose file has gone missing is a :class:`~skyquery.errors.NotFoundError`.
    """
    if path is None:
        if cat is None:
            return None
        default = region_reference(cat, region.name)
        if default is None:
            return None
        if not default.path.is_file():
            raise NotFoundError(
                f"expected region {region.name!r}'s reference at {default.path}, found no "
                "file there (set another with skyquery region set-reference)"
            )
        path = default.path
    return file_features(cat, region, path, params)


def file_features(
    cat: Catalog | None,
    region: Region,
    path: str | Path,
    params: ReferenceParams | None = None,
) -> LoadedReference:
    """The features of the reference file ``path``: cached by its hash, else extracted."""
    file = Path(path)
    if cat is not None and file.is_file():
        cached = load_features(cat, region.name, file_sha256(file))
        if cached is not None:
            return LoadedReference(cached, file, True)
    feats = extract_features(load_reference(file, region), params)
    if cat is not None:
        save_features(cat, region.name, feats)
    return LoadedReference(feats, file, False)
