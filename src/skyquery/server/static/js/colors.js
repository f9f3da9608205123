// The heatmap's colour ramp (viridis, sampled at ten stops) and the scale it maps through.
//
// Viridis reads in order from dark to light, stays legible for colour-blind readers and
// prints in grey; the legend draws the same ramp, so a cell's colour and the legend agree.

const VIRIDIS = [
  [68, 1, 84],
  [72, 40, 120],
  [62, 74, 137],
  [49, 104, 142],
  [38, 130, 142],
  [31, 158, 137],
  [53, 183, 121],
  [109, 205, 89],
  [180, 222, 44],
  [253, 231, 37],
];

/** The ramp's colour at `f` in [0, 1] (clamped), as "rgb(r, g, b)". */
export function ramp(f) {
  const x = Math.min(1, Math.max(0, Number.isFinite(f) ? f : 0)) * (VIRIDIS.length - 1);
  const k = Math.min(VIRIDIS.length - 2, Math.floor(x));
  const u = x - k;
  const c = VIRIDIS[k].map((v, n) => Math.round(v + (VIRIDIS[k + 1][n] - v) * u));
  return `rgb(${c[0]}, ${c[1]}, ${c[2]})`;
}

/** The CSS linear-gradient of the ramp, left (low) to right (high). */
export function gradientCss() {
  const stops = VIRIDIS.map((c, k) => `rgb(${c.join(", ")}) ${(100 * k) / (VIRIDIS.length - 1)}%`);
  return `linear-gradient(to right, ${stops.join(", ")})`;
}

/**
 * A linear scale over [min, max] of `values` (finite ones); a constant matrix maps to the
 * ramp's middle. Returns {min, max, fraction(v)}.
 */
export function linearScale(values) {
  let min = Infinity;
  let max = -Infinity;
  for (const v of values) {
    if (Number.isFinite(v)) {
      if (v < min) min = v;
      if (v > max) max = v;
    }
  }
  if (min === Infinity) {
    min = 0;
    max = 0;
  }
  const span = max - min;
  return { min, max, fraction: (v) => (span > 0 ? (v - min) / span : 0.5) };
}

/** Distinct colours for drones and flights (Okabe–Ito, colour-blind safe), by index. */
export const CATEGORICAL = [
  "#E69F00",
  "#56B4E9",
  "#009E73",
  "#F0E442",
  "#0072B2",
  "#D55E00",
  "#CC79A7",
  "#000000",
];
