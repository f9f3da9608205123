"""The worlds bench/detect.py flies: training worlds with dense car parks, and the held-out
orthophoto world (Aukerman park's real car park, its baked-in cars masked out).

Training worlds. The small city (seed 7) that the first runs trained on has sparse lots under
the bench's route: 38 cars in view, nearest neighbour 6.2 m, none closer than 3 m. The
held-out world (seed 11) has 159, nearest neighbour 2.6 m, 63 % closer than 3 m. A model
that has never seen cars parked side by side merges them, so two generated worlds with
dense lots under the route (seeds 17 and 3: 154 and 141 cars, 80 % and 61 % closer than
3 m) join the training set. Seeds 11 and 13 (reported) are never trained on.

The orthophoto world. ``examples/worlds/aukerman_park.json``'s mosaic (0.45 m/px, real) shows
a car park with two rows of stalls, and ten cars baked into the photo. The bench adds a
``spots`` layer along those rows (stalls 2.7 m x 5 m, drawn here from the photo's pixels),
so the simulator parks its cars there. The baked cars carry no label: a zone of
``BAKED_RADIUS_M`` around each (centres read off the photo by hand) is masked out of the
scoring, truths and detections alike.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np

from skyquery.detect.train import in_zones
from skyquery.sim.drone import Route
from skyquery.sim.world import World, WorldParams
from skyquery.sim.worldfile import load_world

ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = ROOT.parent / "shared" / "data"
#: Generated worlds with dense car parks under :data:`CITY_ROUTE`, trained on.
DENSE_TRAIN_WORLDS = (17, 3)
#: The city route: a loop over the middle of a 600 m generated world.
CITY_ROUTE = Route(
    np.array([[-90.0, -50.0], [90.0, -50.0], [90.0, -15.0], [-90.0, -15.0]]), loop=True
)

# Aukerman's mosaic: 1053 x 810 px at 0.45 m/px, centred on the region's anchor, north up.
_AUK_RES_M, _AUK_W_PX, _AUK_H_PX = 0.45, 1053, 810
#: Each stall row: its outer edge (two photo pixels, north to south) and the inward side.
_AUK_ROWS_PX = (((198.0, 374.5), (209.0, 477.5), +1.0), ((251.0, 370.0), (262.0, 475.0), -1.0))
#: Centres (photo pixels) of the cars baked into the photo: nine in the lot, one on the road.
_AUK_BAKED_PX = (
    (205.0, 392.5), (205.0, 399.5), (209.0, 412.5), (240.0, 397.5), (242.5, 418.0),
    (244.0, 424.5), (213.0, 453.0), (248.0, 451.0), (216.0, 472.0), (136.0, 465.0),
)  # fmt: skip
BAKED_RADIUS_M = 3.5
STALL_W_M, STALL_D_M = 2.7, 5.0
#: A loop over the car park (local metres).
AUK_ROUTE = Route(
    np.array([[-150.0, -30.0], [-115.0, -30.0], [-115.0, 12.0], [-150.0, 12.0]]), loop=True
)


# Toledo's mosaic (OpenDroneMap's test data): 751 x 852 px. Its resolution is not stated;
# 0.5 m/px makes its road 6 m wide and its cars 4.5 m long. It is a training world only.
_TOL_RES_M, _TOL_W_PX, _TOL_H_PX = 0.5, 751, 852
#: Stall rows on empty pavement: two perpendicular rows, and kerbside stalls (2.4 x 6 m)
#: along the east edge of the north-south road.
_TOL_LOT_ROWS_PX = (((352.0, 410.0), (352.0, 445.0), +1.0), ((297.0, 425.0), (297.0, 468.0), +1.0))
_TOL_KERB_ROWS_PX = (((252.0, 300.0), (252.0, 470.0), -1.0),)
#: Ignore zones (photo pixels x, y and metres) on the cars baked into the photo.
_TOL_BAKED = (
    (323.0, 377.0, 4.0), (321.0, 386.0, 4.0), (320.0, 396.0, 4.0), (319.0, 405.0, 4.0),
    (318.0, 418.0, 4.0), (323.0, 442.0, 4.5), (334.0, 391.0, 4.0), (347.0, 396.0, 4.0),
    (342.0, 406.0, 4.0), (360.0, 388.0, 4.0), (284.0, 311.0, 4.0), (300.0, 322.0, 4.0),
    (312.0, 329.0, 4.0), (303.0, 416.0, 3.0), (345.0, 349.0, 4.0), (360.0, 227.0, 4.0),
    (437.0, 303.0, 4.0),
)  # fmt: skip
#: A loop over the road, the pavement and the car park (local metres).
TOL_ROUTE = Route(np.array([[-55.0, 55.0], [-5.0, 55.0], [-5.0, -15.0], [-55.0, -15.0]]), loop=True)


def _tol_local(uv_px: np.ndarray) -> np.ndarray:
    return _photo_local(uv_px, _TOL_RES_M, _TOL_W_PX, _TOL_H_PX)


def toledo_stalls() -> list[list[list[float]]]:
    """The Toledo world's stalls (local metres, closed rings)."""
    return _stall_rings(_TOL_LOT_ROWS_PX, _tol_local, STALL_W_M, STALL_D_M) + _stall_rings(
        _TOL_KERB_ROWS_PX, _tol_local, 6.0, 2.4
    )


def toledo_zones_m() -> np.ndarray:
    """(K, 3) ignore zones of the Toledo world: local x, y and radius, metres."""
    z = np.array(_TOL_BAKED)
    return np.column_stack([_tol_local(z[:, :2]), z[:, 2]])


def auk_zones_m() -> np.ndarray:
    """(10, 3) ignore zones of the Aukerman world: local x, y and radius, metres."""
    b = baked_cars_xy()
    return np.column_stack([b, np.full(len(b), BAKED_RADIUS_M)])


def toledo_world(work: Path) -> World | None:
    """Toledo's orthophoto with stalls on its empty pavement; None without the shared data."""
    image = SHARED_DATA / "imagery" / "toledo_orthomosaic.png"
    if not image.is_file():
        return None
    base = {
        "kind": "orthophoto", "name": "toledo", "seed": 23, "image": str(image),
        "image_resolution_m": _TOL_RES_M, "anchor_lon": -83.55, "anchor_lat": 41.65,
        "resolution_m": 0.05, "detail": 1.0, "pad_xy_m": [-30.0, 20.0],
    }  # fmt: skip
    # An office lot: at the flights' start (08:26 local time there) 75 % of its stalls are
    # taken, against 15 % for a shop's; the training set needs the cars.
    return _ortho_world(work, "toledo_lot", base, toledo_stalls(), lot_kind="office")


def dense_world(seed: int) -> World:
    """A generated 600 m city (as the held-out one is generated)."""
    return World(WorldParams(seed=seed, size_m=(600.0, 600.0)))


def _photo_local(uv_px: np.ndarray, res_m: float, w_px: int, h_px: int) -> np.ndarray:
    """Photo pixels to the region's local metres (a PNG is centred on the anchor, north up)."""
    uv = np.atleast_2d(np.asarray(uv_px, dtype=np.float64))
    x0, y1 = -w_px * res_m / 2, h_px * res_m / 2
    return np.column_stack([x0 + uv[:, 0] * res_m, y1 - uv[:, 1] * res_m])


def _auk_local(uv_px: np.ndarray) -> np.ndarray:
    return _photo_local(uv_px, _AUK_RES_M, _AUK_W_PX, _AUK_H_PX)


def _stall_rings(
    rows: tuple[tuple[tuple[float, float], tuple[float, float], float], ...],
    to_local: Callable[[np.ndarray], np.ndarray],
    along_m: float,
    depth_m: float,
) -> list[list[list[float]]]:
    """Stall rectangles (local metres, closed rings) along rows given by an outer edge (two
    photo pixels) and the side (+1 east, -1 west) the stalls extend to."""
    rings = []
    for a_px, b_px, inward in rows:
        a, b = to_local(np.array([a_px, b_px]))
        along = (b - a) / np.linalg.norm(b - a)
        normal = np.array([along[1], -along[0]])
        normal = normal if np.sign(normal[0]) == np.sign(inward) else -normal
        n = int(np.linalg.norm(b - a) // along_m)
        for k in range(n):
            p0 = a + along * k * along_m
            p1 = p0 + along * along_m
            ring = [p0, p1, p1 + normal * depth_m, p0 + normal * depth_m, p0]
            rings.append([[round(float(x), 3), round(float(y), 3)] for x, y in ring])
    return rings


def aukerman_stalls() -> list[list[list[float]]]:
    """Stall rectangles (local metres, closed rings) along the two rows of the car park."""
    return _stall_rings(_AUK_ROWS_PX, _auk_local, STALL_W_M, STALL_D_M)


def baked_cars_xy() -> np.ndarray:
    """(10, 2) local metres of the cars baked into the photo."""
    return _auk_local(np.array(_AUK_BAKED_PX))


def _ortho_world(
    work: Path,
    name: str,
    base: dict[str, object],
    stalls: list[list[list[float]]],
    lot_kind: str = "retail",
) -> World:
    """An orthophoto world file with a stalls layer and one lot around them, loaded."""

    def collection(rings: list[list[list[list[float]]]]) -> str:
        feats = [
            {"type": "Feature", "properties": {},
             "geometry": {"type": "Polygon", "coordinates": r}}
            for r in rings
        ]  # fmt: skip
        return json.dumps({"type": "FeatureCollection", "features": feats})

    spots, lots = work / f"{name}_spots.geojson", work / f"{name}_lots.geojson"
    spots.write_text(collection([[r] for r in stalls]))
    # The lot: the stalls' bounding ring, so that its cars follow the lot's day profile.
    xy = np.array([p for r in stalls for p in r])
    (x0, y0), (x1, y1) = xy.min(axis=0), xy.max(axis=0)
    lots.write_text(collection([[[[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]]]]))
    wf = work / f"{name}.json"
    wf.write_text(json.dumps({
        **base, "layers": {"spots": str(spots), "lots": str(lots)}, "layers_crs": "local",
        "lot_kind": lot_kind,
    }, indent=1))  # fmt: skip
    return load_world(wf)


def aukerman_world(work: Path) -> World | None:
    """The Aukerman orthophoto world with the stalls layer; None without the shared data."""
    image = SHARED_DATA / "imagery" / "aukerman_orthomosaic.png"
    if not image.is_file():
        return None
    base = json.loads((ROOT / "examples/worlds/aukerman_park.json").read_text())
    return _ortho_world(work, "aukerman_lot", {**base, "image": str(image)}, aukerman_stalls())


def baked_mask(xy: np.ndarray) -> np.ndarray:
    """True for (N, 2) local points within :data:`BAKED_RADIUS_M` of a baked-in car."""
    return in_zones(np.asarray(xy, np.float64).reshape(-1, 2), auk_zones_m())
