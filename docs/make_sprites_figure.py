"""Make docs/img/sprites_vs_real.png: a real car park beside a simulated one at 0.045 m/px.

Left: the parked rows of the Stanford Drone Dataset's ``nexus/video5`` reference frame
(``$SKYQUERY_SHARED_DATA/tracking/sdd/``; its ground resolution from
``estimated_scales.yaml``). Right: the simulator's fullest parking lot (world seed 7, at
10:00 local time, with walkers and a few cyclists added on its aisle) rendered with the
default sensor effects from the altitude whose ground sample distance matches. Below both:
one car of each body style (about 2x enlarged) and four motion phases of a walker and of
a cyclist (about 4x).

Usage: ``python docs/make_sprites_figure.py [--out docs/img/sprites_vs_real.png]``.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import cv2
import numpy as np
import yaml
from shapely.geometry import Point

from skyquery.geo.camera import DEFAULT_FOV_X_DEG, Pose
from skyquery.sim.agents import Agents, AgentsParams
from skyquery.sim.objects import CLASS_ID, ObjectStates
from skyquery.sim.render import Renderer, RenderParams, paper_camera
from skyquery.sim.sprite_car import CAR_MODELS
from skyquery.sim.sprites import SpriteDrawer
from skyquery.sim.world import World, WorldParams
from skyquery.sim.worldfile import shared_data_dir

ROOT = Path(__file__).resolve().parents[1]
#: The real frame's parked rows (rows, columns of reference.jpg).
REAL_CROP = (slice(1090, 1330), slice(0, 1100))


def _real(sdd: Path) -> tuple[np.ndarray, float]:
    scales = yaml.safe_load((sdd / "estimated_scales.yaml").read_text())
    m_per_px = float(scales["nexus"]["video5"]["scale"])
    bgr = cv2.imread(str(sdd / "nexus" / "video5" / "reference.jpg"))
    if bgr is None:
        raise SystemExit(f"error: cannot read {sdd / 'nexus/video5/reference.jpg'}")
    return cv2.cvtColor(bgr[REAL_CROP], cv2.COLOR_BGR2RGB), m_per_px


def _extras(lot_xy: tuple[float, float], n: int) -> ObjectStates:
    """Walkers and cyclists on the lot's aisle, in varied directions and phases."""
    rng = np.random.default_rng(5)
    cls = np.where(np.arange(n) % 3 == 2, CLASS_ID["cyclist"], CLASS_ID["pedestrian"])
    cyc = cls == CLASS_ID["cyclist"]
    return ObjectStates(
        np.arange(900_000, 900_000 + n),
        cls,
        lot_xy[0] + rng.uniform(-20, 20, n),
        lot_xy[1] + rng.uniform(-6, 6, n),
        rng.uniform(-math.pi, math.pi, n),
        np.where(cyc, 1.75, 0.3),
        np.where(cyc, 0.6, 0.5),
        np.full(n, 1.7),
        rng.integers(40, 230, size=(n, 3)).astype(np.uint8),
    )


def _sim(m_per_px: float, shape: tuple[int, int]) -> np.ndarray:
    world = World(WorldParams(seed=7))
    t = 1715695200.0 + 4 * 3600.0  # 10:00 local (UTC-5)
    agents = Agents(world.plan, AgentsParams(seed=7), t - 600.0, 1200.0)
    st = agents.states(t)
    cars = st.select(st.cls == CLASS_ID["car"])
    pts = [Point(x, y) for x, y in zip(cars.x_m, cars.y_m, strict=True)]
    lot = max(world.plan.lots, key=lambda g: sum(g.contains(p) for p in pts))
    c = lot.centroid
    cam = paper_camera()
    # The altitude whose ground sample distance is the real frame's.
    alt_m = m_per_px * cam.width_px / (2 * math.tan(math.radians(DEFAULT_FOV_X_DEG) / 2))
    r = Renderer(world, cam, RenderParams(seed=3))
    objs = ObjectStates.concat([st, _extras((c.x, c.y), 9)])
    img = r.render(Pose(c.x, c.y, alt_m, 0.0), objs, t_s=20.0).copy()
    h, w = shape
    y0, x0 = (img.shape[0] - h) // 2, (img.shape[1] - w) // 2
    return img[y0 : y0 + h, x0 : x0 + w]


def _gallery(width_px: int) -> np.ndarray:
    """Each body style once, and a walker's and a cyclist's motion phases, 2x enlarged."""
    res, zoom = 0.02, 2.0 * 0.02 / 0.045
    d = SpriteDrawer(seed=11)
    cols = [(235, 235, 232), (25, 25, 28), (185, 188, 190), (30, 60, 140), (160, 25, 30)]
    cars = []
    for k, m in enumerate(CAR_MODELS):
        oid = next(i for i in range(10_000) if _model(d, i) == m.name)
        size = (4.7, 1.85, 1.55)
        sp = d.sprite(CLASS_ID["car"], oid, 0.0, 0.0, math.pi / 2, size, cols[k], res)
        cars.append(_on_ground(sp.layers))
    people = []
    kinds = (("pedestrian", (0.3, 0.5, 1.7), 0.175), ("cyclist", (1.75, 0.6, 1.7), 0.5625))
    for cls, size, step in kinds:
        for ph in range(0, 8, 2):
            sp = d.sprite(CLASS_ID[cls], 3, 0.0, ph * step, 0.0, size, (60, 110, 170), res)
            people.append(_on_ground(sp.layers))
    rows = [_row(cars, zoom, width_px), _row(people, 2 * zoom, width_px)]
    return np.vstack(rows)


def _row(tiles: list[np.ndarray], zoom: float, width_px: int) -> np.ndarray:
    hmax = max(t.shape[0] for t in tiles)
    pad = [
        np.pad(t, ((6, hmax - t.shape[0] + 6), (0, 6), (0, 0)), constant_values=96) for t in tiles
    ]
    strip = np.hstack(pad)
    zoom = min(zoom, width_px / strip.shape[1])  # the figure's width holds the whole row
    row = cv2.resize(strip, None, fx=zoom, fy=zoom, interpolation=cv2.INTER_AREA)
    out = np.full((row.shape[0] + 10, width_px, 3), 255, np.uint8)
    w = min(width_px, row.shape[1])
    out[5 : 5 + row.shape[0], :w] = row[:, :w]
    return out


def _model(d: SpriteDrawer, object_id: int) -> str:
    from skyquery.sim.sprites import car_model_of

    return car_model_of(d.seed, object_id, 4.7)


def _on_ground(layers: np.ndarray) -> np.ndarray:
    bg = np.full(layers.shape[:2] + (3,), 96.0, np.float32)
    out = bg * layers[..., 3:].astype(np.float32) / 255.0 + layers[..., :3]
    return np.clip(out, 0, 255).astype(np.uint8)


def _label(img: np.ndarray, text: str) -> np.ndarray:
    bar = np.full((30, img.shape[1], 3), 255, np.uint8)
    cv2.putText(bar, text, (6, 21), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 1, cv2.LINE_AA)
    return np.vstack([bar, img])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "img" / "sprites_vs_real.png")
    args = ap.parse_args()
    sdd = shared_data_dir() / "tracking" / "sdd"
    if not sdd.is_dir():
        sys.exit(f"error: the real frame needs {sdd} (set $SKYQUERY_SHARED_DATA)")
    real, m_per_px = _real(sdd)
    sim = _sim(m_per_px, real.shape[:2])
    top = np.vstack(
        [
            _label(real, f"real: SDD nexus/video5, {m_per_px:.4f} m/px"),
            _label(sim, f"simulated: world seed 7, {m_per_px:.4f} m/px, sensor effects on"),
        ]
    )
    fig = np.vstack(
        [
            top,
            _label(
                _gallery(top.shape[1]),
                "sedan, hatchback, SUV, van, pickup (~2x); walker and cyclist phases (~4x)",
            ),
        ]
    )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(args.out), cv2.cvtColor(fig, cv2.COLOR_RGB2BGR))
    print(f"wrote {args.out} ({fig.shape[1]}x{fig.shape[0]} px)")


if __name__ == "__main__":
    main()
