"""Cars seen from above: a shaded height field per model, glass, lights and a cast shadow.

A car is drawn on a canvas in its own frame (``a`` metres along the heading, ``b`` metres to
the left) as a height field: a body with rounded plan-view corners and rolled-off sides at
beltline height, and a greenhouse whose sloped faces are the glass (windscreen, rear window,
side windows) and whose flat top is the roof. The height field gives everything else:

* the shading, Lambertian with a specular highlight, from its normals and the sun of
  :data:`skyquery.sim.world.SHADOW_DIR_M` (about 60 degrees up, in the south-west);
* the shadow, by marching from each canvas pixel towards the sun and asking whether the car
  is higher there than the ray: on the ground this is the cast shadow, on the car itself
  the cabin's shadow on the boot or on a pickup's load bed;
* a soft contact shadow under the body (ambient occlusion), whatever the sun.

The models (:data:`CAR_MODELS`) are one table: where the windscreen, roof and rear window
begin as fractions of the length, the beltline height, the cabin's width, the corner radii
and a few extras (a pickup's load bed, an SUV's roof rails). The object's own length, width
and height are kept exactly, so the painted footprint is the object's footprint.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from skyquery.arrays import Float32Array
from skyquery.sim.sprite_canvas import SKY_SHARE, Canvas, SpriteLayers, cast_shadow, finish, shade


@dataclass(frozen=True)
class CarModel:
    """One body style, as fractions of the car's own size.

    Positions along the car (``*_f``) are fractions of the length from the front bumper;
    widths are fractions of the half width; heights fractions of the car's height.

    Parameters
    ----------
    name : str
        The style's name.
    share : float
        Its share of the fleet (the shares are normalised over the table).
    cabin_front_f, roof_front_f, roof_rear_f, cabin_rear_f : float
        Windscreen base, windscreen top (roof front), roof rear, rear-window base.
    belt_h : float
        Height of the bonnet, boot and beltline.
    cabin_w, roof_w : float
        Half width of the greenhouse at its base and at the roof.
    front_r, rear_r : float
        Plan-view corner radii.
    bed_f : float
        A pickup's load bed from here to the tailgate (1 for none).
    rails : bool
        Roof rails.
    """

    name: str
    share: float
    cabin_front_f: float
    roof_front_f: float
    roof_rear_f: float
    cabin_rear_f: float
    belt_h: float
    cabin_w: float
    roof_w: float
    front_r: float
    rear_r: float
    bed_f: float = 1.0
    rails: bool = False


#: The body styles and their shares of a North American urban car park (sedans and
#: hatchbacks are most of it, SUVs a large share, vans and pickups a few each).
CAR_MODELS: tuple[CarModel, ...] = (
    CarModel("sedan", 0.32, 0.30, 0.45, 0.73, 0.83, 0.62, 0.80, 0.68, 0.50, 0.40),
    CarModel("hatchback", 0.22, 0.28, 0.44, 0.84, 0.95, 0.62, 0.82, 0.70, 0.55, 0.35),
    CarModel("suv", 0.26, 0.24, 0.36, 0.90, 0.97, 0.60, 0.86, 0.78, 0.42, 0.30, rails=True),
    CarModel("van", 0.10, 0.12, 0.26, 0.975, 0.99, 0.55, 0.90, 0.84, 0.40, 0.20),
    CarModel("pickup", 0.10, 0.24, 0.36, 0.52, 0.56, 0.62, 0.84, 0.74, 0.40, 0.20, bed_f=0.59),
)
CAR_MODEL_ID: dict[str, int] = {m.name: i for i, m in enumerate(CAR_MODELS)}

#: The body is this share of the width; the mirrors reach the full width.
_BODY_W = 0.92
_GLASS_RGB = np.array([20.0, 23.0, 28.0], dtype=np.float32)
_SKY_RGB = np.array([120.0, 128.0, 140.0], dtype=np.float32)
_HEADLIGHT_RGB = np.array([215.0, 215.0, 205.0], dtype=np.float32)
_TAILLIGHT_RGB = np.array([120.0, 28.0, 30.0], dtype=np.float32)
_BED_RGB = np.array([48.0, 48.0, 50.0], dtype=np.float32)
_RAIL_RGB = np.array([40.0, 40.0, 42.0], dtype=np.float32)


def _rounded_box_sdf(
    a: Float32Array, b: Float32Array, half_l: float, half_w: float, r_front: float, r_rear: float
) -> Float32Array:
    """Signed distance (m, negative inside) to a box with different front and rear radii."""
    r = np.where(a > 0, r_front, r_rear)
    qa = np.abs(a) - (half_l - r)
    qb = np.abs(b) - (half_w - r)
    outside = np.hypot(np.maximum(qa, 0.0), np.maximum(qb, 0.0))
    return np.asarray(outside + np.minimum(np.maximum(qa, qb), 0.0) - r, dtype=np.float32)


def _smoothstep(x: Float32Array) -> Float32Array:
    t = np.clip(x, 0.0, 1.0)
    return np.asarray(t * t * (3.0 - 2.0 * t), dtype=np.float32)


def car_sprite(
    model: CarModel,
    length_m: float,
    width_m: float,
    height_m: float,
    rgb: tuple[float, float, float],
    heading_rad: float,
    m_per_px: float,
    shadows: bool = True,
) -> SpriteLayers:
    """Draw one car of ``model`` with the object's size and body colour.

    Parameters
    ----------
    model : CarModel
        The body style.
    length_m, width_m, height_m : float
        The object's extent; the painted footprint (bumpers, mirrors) is exactly this.
    rgb : (float, float, float)
        Paint colour, 0-255.
    heading_rad : float
        The car's heading in the world, which fixes where the sun is on the canvas.
    m_per_px : float
        The canvas resolution.
    shadows : bool
        Draw the cast and contact shadows (the car's own shading stays).
    """
    hl, hw = length_m / 2, width_m / 2
    cv = Canvas.around(hl, hw, height_m, heading_rad, m_per_px, shadows)
    # The body is drawn on the footprint's window only; the shadow needs the whole canvas.
    win = cv.window(hl, hw)
    a, b = cv.coords(win)
    f = (hl - a) / length_m  # 0 at the front bumper, 1 at the tailgate
    bw = hw * _BODY_W
    sdf = _rounded_box_sdf(a, b, hl, bw, model.front_r * bw, model.rear_r * bw)
    alpha = np.clip(0.5 - sdf / m_per_px, 0.0, 1.0)

    # The body: rolled-off sides up to the beltline, the bonnet dropping towards the front.
    belt = model.belt_h * height_m
    inside = -sdf
    z = belt * (0.35 + 0.65 * _smoothstep(inside / 0.30))
    z += 0.05 * height_m * np.clip(1.0 - (b / bw) ** 2, 0.0, 1.0)  # the panels' crown
    z -= 0.12 * height_m * np.clip((model.cabin_front_f - f) / model.cabin_front_f, 0.0, 1.0)
    z -= 0.05 * height_m * np.clip((f - model.cabin_rear_f) / (1.0 - model.cabin_rear_f), 0, 1)
    # The greenhouse: ramps from the beltline to the roof on all four sides.
    cw, rw = model.cabin_w * bw, model.roof_w * bw
    ramp_f = (f - model.cabin_front_f) / (model.roof_front_f - model.cabin_front_f)
    ramp_r = (model.cabin_rear_f - f) / (model.cabin_rear_f - model.roof_rear_f)
    ramp_s = (cw - np.abs(b)) / (cw - rw)
    # A soft minimum rounds the greenhouse's corners where the panes meet.
    k = 0.2
    lo = np.minimum(np.minimum(ramp_f, ramp_r), ramp_s)
    soft = np.exp((lo - ramp_f) / k) + np.exp((lo - ramp_r) / k) + np.exp((lo - ramp_s) / k)
    ramp = lo - k * np.log(soft)
    cabin = ramp > 0
    t = np.clip(ramp, 0.0, 1.0)
    dome = 0.025 * height_m * np.clip(1.0 - (b / max(rw, 1e-6)) ** 2, 0.0, 1.0)
    z_cab = belt + (height_m - belt) * np.sqrt(t) + dome * (t >= 1)
    z = np.where(cabin, np.maximum(z, z_cab), z)
    glass = cabin & (t < 1.0) & (t > 0.08)
    # Pillars between the glass panes stay body colour (A: windscreen/side; C: rear/side;
    # B: the middle of the side windows).
    pillar = 0.10
    glass &= ~((np.abs(ramp_f - ramp_s) < pillar) & (ramp_f < 1.0) & (ramp_s < 1.0))
    glass &= ~((np.abs(ramp_r - ramp_s) < pillar) & (ramp_r < 1.0) & (ramp_s < 1.0))
    b_pillar = (model.roof_front_f + model.roof_rear_f) / 2
    glass &= ~((np.abs(f - b_pillar) < 0.02) & (ramp_s < ramp_f) & (ramp_s < ramp_r))
    bed = np.zeros_like(cabin)
    if model.bed_f < 1.0:
        rim = 0.07
        bed = (f > model.bed_f) & (f < 1.0 - rim / length_m) & (np.abs(b) < bw - rim)
        z = np.where(bed, belt * 0.55, z)
    rails = np.zeros_like(cabin)
    if model.rails:
        ff = (f > model.roof_front_f + 0.04) & (f < model.roof_rear_f - 0.02)
        rails = ff & (np.abs(np.abs(b) - rw * 0.82) < 0.025)
        z = np.where(rails, z + 0.04, z)
    # Mirrors: small wings at the windscreen's base that reach the full width.
    mirror_a = hl - (model.cabin_front_f + 0.03) * length_m
    mirror = (np.abs(a - mirror_a) < 0.06) & (np.abs(b) > bw - 0.05) & (np.abs(b) < hw)
    alpha = np.maximum(alpha, np.clip(0.5 + (hw - np.abs(b)) / m_per_px, 0, 1) * mirror)
    z = np.where(mirror, belt * 0.95, z)
    z *= alpha > 0

    z_all = np.zeros((cv.height_px, cv.width_px), dtype=np.float32)
    z_all[win] = z
    light, spec, n_z = shade(m_per_px, z.astype(np.float32), heading_rad)
    shadow_all = cast_shadow(cv, z_all, heading_rad) if shadows else np.zeros_like(z_all)
    shadow = shadow_all[win]
    # In its own shadow a face keeps only the sky's light.
    lit = light - (light - SKY_SHARE) * shadow
    paint = np.asarray(rgb, dtype=np.float32)[None, None, :] * lit[..., None].astype(np.float32)
    paint += (235.0 * 0.30 * spec)[..., None].astype(np.float32)
    # Tilted glass reflects more of the sky; all glass keeps a sharp sun glint.
    refl = np.clip((1.0 - n_z) * 1.2, 0.0, 0.4)[..., None]
    glass_rgb = _GLASS_RGB * (0.7 + 0.3 * lit[..., None]) + _SKY_RGB * refl
    glass_rgb += (255.0 * 0.5 * spec)[..., None]
    colour = np.where(glass[..., None], glass_rgb, paint)
    colour = np.where(bed[..., None], _BED_RGB * lit[..., None], colour)
    colour = np.where(rails[..., None], _RAIL_RGB * lit[..., None], colour)
    # Lights at the corners and a dark seam around the body's edge (the bumpers' shadow line).
    side = np.abs(b) / bw
    head = (f < 0.025) & (side > 0.55) & (side < 0.88)
    tail = (f > 0.975) & (side > 0.60) & (side < 0.92)
    colour = np.where(head[..., None], _HEADLIGHT_RGB, colour)
    colour = np.where(tail[..., None], _TAILLIGHT_RGB, colour)
    seam = np.clip(1.0 - inside / 0.05, 0.0, 1.0) * (alpha > 0)
    colour *= (1.0 - 0.35 * seam)[..., None]
    colour_all = np.zeros((cv.height_px, cv.width_px, 3), dtype=np.float32)
    colour_all[win] = colour
    alpha_all = np.zeros_like(z_all)
    alpha_all[win] = alpha
    return finish(cv, colour_all, alpha_all, shadow_all, shadows, contact=0.3)


def car_model_index(u: float, length_m: float) -> int:
    """The body style for a uniform draw ``u`` and the car's length.

    Short cars lean to hatchbacks, long ones to SUVs, vans and pickups, so that the style
    suits the size the agents gave the car; the table's shares hold on average.
    """
    lean = float(np.clip((length_m - 4.55) / 0.35, -1.0, 1.0))
    w = np.array([m.share for m in CAR_MODELS], dtype=np.float64)
    long_ = np.array([0.0, -1.0, 0.6, 0.8, 0.8])
    w = w * np.exp(0.8 * lean * long_)
    cum = np.cumsum(w / w.sum())
    return min(int(np.searchsorted(cum, u, side="right")), len(CAR_MODELS) - 1)


def paint_variation(rgb: tuple[int, int, int], u: Float32Array) -> tuple[float, float, float]:
    """The object's colour with a per-car brightness and tint jitter (clear coat, fading).

    ``u`` is four uniform draws; the brightness varies by +-6 %, each channel by +-3 %.
    """
    base = np.asarray(rgb, dtype=np.float64)
    gain = 1.0 + 0.12 * (float(u[0]) - 0.5)
    tint = 1.0 + 0.06 * (np.asarray(u[1:4], dtype=np.float64) - 0.5)
    out = np.clip(base * gain * tint, 0.0, 255.0)
    return (float(out[0]), float(out[1]), float(out[2]))
