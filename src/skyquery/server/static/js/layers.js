// One map layer per dataframe: a Matrix as a heatmap of its cells (with a legend and a time
// slider that moves the map's "as of" time, matrix.js), Sequences as polylines, Detections as
// points, each feature with a popup of its columns.

import L from "./leaflet.js";
import { CATEGORICAL, gradientCss, ramp } from "./colors.js";
import { escapeHtml } from "./dsl.js";
import { formatValue, utcTime } from "./format.js";
import { MatrixFrames } from "./matrix.js";

/** A popup's table of a feature's properties. */
function propertiesHtml(title, props) {
  const rows = Object.entries(props)
    .map(([k, v]) => `<tr><th>${escapeHtml(k)}</th><td>${escapeHtml(cellText(k, v))}</td></tr>`)
    .join("");
  return `<div class="popup"><b>${escapeHtml(title)}</b><table>${rows}</table></div>`;
}

function cellText(key, v) {
  if (typeof v === "number" && /(^t$|_t$)/.test(key)) return utcTime(v);
  if (typeof v === "number") return formatValue(v);
  return String(v);
}

/** The legend and time slider of one heatmap, as a Leaflet control. */
const HeatmapPanel = L.Control.extend({
  options: { position: "bottomright" },

  initialize(df, frames, onTime, options) {
    L.setOptions(this, options);
    this.df = df;
    this.frames = frames;
    this.onTime = onTime;
  },

  onAdd() {
    const div = L.DomUtil.create("div", "heatmap-panel leaflet-bar");
    div.dataset.dataframe = `${this.df.program}/${this.df.name}`;
    const { min, max } = this.frames.scale;
    const n = this.frames.times.length;
    div.innerHTML =
      `<div class="title">${escapeHtml(this.df.name)} <span class="muted">(${escapeHtml(this.df.program)}, value)</span></div>` +
      `<div class="ramp" style="background: ${gradientCss()}"></div>` +
      `<div class="ramp-labels"><span class="min">${formatValue(min)}</span>` +
      `<span class="max">${formatValue(max)}</span></div>` +
      `<label class="time">as of <output></output>` +
      `<input type="range" min="0" max="${Math.max(0, n - 1)}" value="${Math.max(0, n - 1)}" step="1"` +
      `${n <= 1 ? " disabled" : ""} aria-label="time of ${escapeHtml(this.df.name)}"></label>`;
    const slider = div.querySelector("input");
    const label = div.querySelector("output");
    const show = () => {
      const t = this.frames.times[Number(slider.value)];
      label.textContent = t === undefined ? "no rows" : utcTime(t);
      if (t !== undefined) this.onTime(t);
    };
    slider.addEventListener("input", show);
    L.DomEvent.disableClickPropagation(div);
    L.DomEvent.disableScrollPropagation(div);
    this.show = show;
    show();
    return div;
  },
});

/**
 * Build the map layer (and, for a matrix, its panel) of dataframe `df` from its GeoJSON,
 * drawn by `renderer` (a canvas: a matrix can have tens of thousands of cells).
 */
export function dataframeLayer(df, geojson, colourIndex, renderer) {
  const colour = CATEGORICAL[colourIndex % CATEGORICAL.length];
  const title = `${df.program}/${df.name}`;
  const popup = (f, layer) => layer.bindPopup(propertiesHtml(title, f.properties));
  if (df.type === "Matrix") {
    const frames = new MatrixFrames(geojson.features);
    const group = L.geoJSON(null, {
      renderer,
      onEachFeature: popup,
      style: (f) => ({
          stroke: false,
        fillOpacity: 0.7,
        fillColor: ramp(frames.scale.fraction(f.properties.value)),
      }),
    });
    const draw = (t_s) => {
      group.clearLayers();
      group.addData(frames.asOf(t_s));
    };
    const panel = new HeatmapPanel(df, frames, draw);
    return { layer: group, panel, frames };
  }
  if (df.type === "Sequences") {
    // A line per path and a dot where it ends (the object's last position), so that a
    // stationary object, whose path has no length, still shows.
    const ends = geojson.features
      .filter((f) => f.geometry && f.geometry.type === "LineString")
      .map((f) => ({
        type: "Feature",
        properties: f.properties,
        geometry: { type: "Point", coordinates: f.geometry.coordinates.at(-1) },
      }));
    const dot = (f, latlng) =>
      L.circleMarker(latlng, { renderer, radius: 3, weight: 1, color: colour, fillOpacity: 0.9 });
    const layer = L.featureGroup([
      L.geoJSON(geojson, {
        renderer,
        onEachFeature: popup,
        style: () => ({ color: colour, weight: 3, opacity: 0.9 }),
        pointToLayer: dot,
      }),
      L.geoJSON({ type: "FeatureCollection", features: ends }, {
        renderer,
        onEachFeature: popup,
        pointToLayer: dot,
      }),
    ]);
    return { layer, panel: null, frames: null };
  }
  // Detections (and any other frame): a point at each box's centre.
  const points = geojson.features.map((f) => ({
    type: "Feature",
    properties: f.properties,
    geometry: { type: "Point", coordinates: centre(f.geometry) },
  }));
  const layer = L.geoJSON(
    { type: "FeatureCollection", features: points },
    {
      onEachFeature: popup,
      pointToLayer: (f, latlng) =>
        L.circleMarker(latlng, {
          renderer,
          radius: 4,
          weight: 1,
          color: "#222",
          fillColor: colour,
          fillOpacity: 0.9,
        }),
    },
  );
  return { layer, panel: null, frames: null };
}

/** The centre of a GeoJSON geometry's bounding box, as [lon, lat]. */
export function centre(geometry) {
  if (geometry.type === "Point") return geometry.coordinates;
  let w = Infinity;
  let s = Infinity;
  let e = -Infinity;
  let n = -Infinity;
  const walk = (c) => {
    if (typeof c[0] === "number") {
      w = Math.min(w, c[0]);
      e = Math.max(e, c[0]);
      s = Math.min(s, c[1]);
      n = Math.max(n, c[1]);
    } else {
      c.forEach(walk);
    }
  };
  walk(geometry.coordinates);
  return [(w + e) / 2, (s + n) / 2];
}
