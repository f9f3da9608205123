"""Pedestrians and cyclists seen from above: posed capsule figures with their long shadows.

A figure is a list of capsules (3-D segments with a radius) in the object's frame (``a``
along the heading, ``b`` to the left, ``z`` up). From above, each capsule is painted where it
is the highest thing (a z-buffer), shaded by the normals of the resulting height field. Its
shadow is the capsule projected onto the ground along the sun's rays, so a walker's shadow
shows the striding legs, the swinging arms and the head at its far end, the way a drone
sees people: mostly as their shadows.

The pose comes from a phase in ``[0, 1)``: the gait cycle for a walker (the legs and the
opposite arms swing by +-0.3 m), the crank's turn for a cyclist (the knees rise and fall).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from skyquery.arrays import Float32Array
from skyquery.sim.sprite_canvas import Canvas, SpriteLayers, Window, finish, shade, sun_local

Point3 = tuple[float, float, float]
RGB = tuple[float, float, float]


@dataclass(frozen=True)
class Capsule:
    """A segment ``p0``-``p1`` (metres, object frame) swept by a ball of ``radius_m``."""

    p0: Point3
    p1: Point3
    radius_m: float
    rgb: RGB


#: Trousers, hair and skin, drawn per person (0-255 RGB).
TROUSERS: tuple[RGB, ...] = (
    (40, 52, 80),
    (30, 30, 34),
    (90, 90, 92),
    (150, 132, 100),
    (60, 70, 110),
    (70, 55, 45),
)
HAIR: tuple[RGB, ...] = ((30, 24, 20), (70, 48, 30), (150, 120, 80), (120, 118, 115), (20, 20, 22))
SKIN: tuple[RGB, ...] = ((230, 190, 160), (200, 150, 115), (150, 105, 75), (95, 65, 45))
_SHOE: RGB = (35, 33, 32)
_TYRE: RGB = (28, 28, 30)


def walker(
    length_m: float, width_m: float, height_m: float, shirt: RGB, u: Float32Array, phase: float
) -> list[Capsule]:
    """A walking person whose shoulders span ``width_m`` and chest ``length_m``.

    ``u`` holds uniform draws for the trousers, hair and skin; ``phase`` is the gait cycle.
    """
    k = height_m / 1.7
    swing = math.sin(2 * math.pi * phase)
    trousers = TROUSERS[int(u[0] * len(TROUSERS))]
    hair = HAIR[int(u[1] * len(HAIR))]
    skin = SKIN[int(u[2] * len(SKIN))]
    rs = length_m / 2  # the shoulders' capsule radius makes the chest's depth
    half = width_m / 2
    caps: list[Capsule] = []
    for side, s in ((1.0, swing), (-1.0, -swing)):
        hip = (0.0, side * 0.09, 0.9 * k)
        foot = (0.30 * s, side * 0.11, 0.08 * k)
        caps.append(Capsule(hip, foot, 0.075, trousers))
        caps.append(Capsule(foot, (foot[0] + 0.16, foot[1], 0.05), 0.045, _SHOE))
        # Arms swing against the leg on their side.
        shoulder = (0.0, side * (half - 0.07), 1.40 * k)
        hand = (-0.24 * s, side * (half - 0.05), 0.85 * k)
        caps.append(Capsule(shoulder, hand, 0.05, shirt))
        caps.append(Capsule(hand, hand, 0.045, skin))
    caps.append(Capsule((0.0, 0.0, 0.95 * k), (0.0, 0.0, 1.35 * k), 0.15, shirt))
    caps.append(Capsule((0.0, half - rs, 1.40 * k), (0.0, -(half - rs), 1.40 * k), rs, shirt))
    caps.append(Capsule((0.02, 0.0, 1.50 * k), (0.02, 0.0, 1.50 * k), 0.055, skin))
    caps.append(Capsule((0.0, 0.0, height_m - 0.1), (0.0, 0.0, height_m - 0.1), 0.1, hair))
    return caps


def cyclist(
    length_m: float, width_m: float, height_m: float, shirt: RGB, u: Float32Array, phase: float
) -> list[Capsule]:
    """A rider on a bicycle ``length_m`` long (tyre to tyre) with handlebars ``width_m`` wide.

    ``phase`` is the crank's turn; the frame's colour is one of the rider's draws.
    """
    k = height_m / 1.7
    sa = length_m / 1.75
    frame = TROUSERS[int(u[3] * len(TROUSERS))]
    trousers = TROUSERS[int(u[0] * len(TROUSERS))]
    hair = HAIR[int(u[1] * len(HAIR))]
    skin = SKIN[int(u[2] * len(SKIN))]
    wheel_r = 0.34 * sa
    tyre = 0.02
    hub = length_m / 2 - wheel_r - tyre
    caps: list[Capsule] = []
    for ac in (hub, -hub):
        # A wheel is a vertical ring; as segments its shadow is the right ellipse.
        pts = [
            (ac + wheel_r * math.cos(t), 0.0, wheel_r + tyre + wheel_r * math.sin(t))
            for t in np.linspace(0.0, 2 * math.pi, 17)
        ]
        caps += [Capsule(p, q, tyre, _TYRE) for p, q in itertools.pairwise(pts)]
    seat = (-0.22 * sa, 0.0, 0.95 * k)
    head_tube = (0.38 * sa, 0.0, 0.85 * k)
    crank = (0.0, 0.0, 0.32)
    caps.append(Capsule(seat, head_tube, 0.02, frame))
    caps.append(Capsule(crank, head_tube, 0.02, frame))
    caps.append(Capsule(crank, (-hub, 0.0, wheel_r + tyre), 0.015, frame))
    caps.append(Capsule(head_tube, (hub, 0.0, wheel_r + tyre), 0.015, frame))
    grip = width_m / 2 - 0.015
    bar = (0.42 * sa, 0.0, 1.0 * k)
    caps.append(Capsule((bar[0], grip, bar[2]), (bar[0], -grip, bar[2]), 0.015, _TYRE))
    shoulders = (0.12 * sa, 0.0, 1.35 * k)
    for side in (1.0, -1.0):
        t = 2 * math.pi * phase + (0.0 if side > 0 else math.pi)
        pedal = (0.17 * math.cos(t), side * 0.12, 0.32 + 0.17 * math.sin(t))
        hip = (seat[0], side * 0.1, seat[2] + 0.05)
        knee = ((hip[0] + pedal[0]) / 2 + 0.22, side * 0.13, (hip[2] + pedal[2]) / 2 + 0.12)
        caps.append(Capsule(hip, knee, 0.07, trousers))
        caps.append(Capsule(knee, pedal, 0.055, trousers))
        sh = (shoulders[0], side * 0.17, shoulders[2])
        caps.append(Capsule(sh, (bar[0], side * (grip - 0.04), bar[2] + 0.03), 0.045, shirt))
    caps.append(Capsule(seat, shoulders, 0.15, shirt))
    caps.append(Capsule((shoulders[0], 0.1, 1.38 * k), (shoulders[0], -0.1, 1.38 * k), 0.12, shirt))
    caps.append(
        Capsule((0.22 * sa, 0.0, height_m - 0.12), (0.22 * sa, 0.0, height_m - 0.12), 0.1, hair)
    )
    del skin
    return caps


def figure_sprite(
    capsules: list[Capsule],
    half_l_m: float,
    half_w_m: float,
    height_m: float,
    heading_rad: float,
    m_per_px: float,
    shadows: bool = True,
) -> SpriteLayers:
    """Paint capsules from above with their cast shadow on a canvas of the given half sizes."""
    cv = Canvas.around(half_l_m, half_w_m, height_m, heading_rad, m_per_px, shadows)
    shape = (cv.height_px, cv.width_px)
    zbuf = np.full(shape, -1.0, dtype=np.float32)
    colour = np.zeros(shape + (3,), dtype=np.float32)
    alpha = np.zeros(shape, dtype=np.float32)
    shadow = np.zeros(shape, dtype=np.float32)
    da, db = sun_local(heading_rad)
    for c in capsules:
        win, cov, z = _capsule(cv, c.p0, c.p1, c.radius_m)
        zw = zbuf[win]
        top = (cov > 0) & (z > zw)
        w = (cov * top)[..., None]
        colour[win] = colour[win] * (1 - w) + np.asarray(c.rgb, dtype=np.float32) * w
        np.maximum(alpha[win], cov, out=alpha[win])
        zbuf[win] = np.where(top & (cov >= 0.5), z, zw)
        if shadows:
            p0 = (c.p0[0] + c.p0[2] * da, c.p0[1] + c.p0[2] * db, 0.0)
            p1 = (c.p1[0] + c.p1[2] * da, c.p1[1] + c.p1[2] * db, 0.0)
            swin, scov, _ = _capsule(cv, p0, p1, c.radius_m)
            np.maximum(shadow[swin], scov, out=shadow[swin])
    # Colour where coverage is partial is a blend towards black; undo it.
    flat = colour / np.maximum(alpha, 1e-3)[..., None]
    light, spec, _ = shade(m_per_px, np.maximum(zbuf, 0.0) * (alpha > 0), heading_rad)
    lit = flat * light[..., None] + (200.0 * 0.2 * spec)[..., None]
    return finish(cv, lit.astype(np.float32), alpha, shadow, shadows)


def _capsule(
    cv: Canvas, p0: Point3, p1: Point3, radius_m: float
) -> tuple[Window, Float32Array, Float32Array]:
    """A capsule seen from above on its window of the canvas: coverage and top height.

    The coverage is anti-aliased over one pixel; the height is the segment's height plus
    the ball's cap above it.
    """
    rad = radius_m
    win = cv.window_box(
        min(p0[0], p1[0]) - rad,
        max(p0[0], p1[0]) + rad,
        min(p0[1], p1[1]) - rad,
        max(p0[1], p1[1]) + rad,
    )
    a, b = cv.coords(win)
    ax, bx = p1[0] - p0[0], p1[1] - p0[1]
    den = ax * ax + bx * bx
    if den < 1e-12:
        t = np.zeros_like(a)
    else:
        t = np.clip(((a - p0[0]) * ax + (b - p0[1]) * bx) / den, 0.0, 1.0)
    d2 = (a - (p0[0] + t * ax)) ** 2 + (b - (p0[1] + t * bx)) ** 2
    cov = np.clip(0.5 + (rad - np.sqrt(d2)) / cv.m_per_px, 0.0, 1.0)
    z = p0[2] + t * (p1[2] - p0[2]) + np.sqrt(np.maximum(rad * rad - d2, 0.0))
    return win, cov.astype(np.float32), z.astype(np.float32)
