// The map: the server's basemap and orthomosaic tiles, the flights' tracks and footprints,
// and the dataframe layers the user turns on.
//
// Everything on it comes from the SkyQuery server (tiles at /tiles/{z}/{x}/{y}.png, GeoJSON
// from the API); nothing is fetched from the internet, so the page works offline.

import L from "./leaflet.js";
import { dataframeLayer } from "./layers.js";

/** The deepest zoom the map offers (the server renders tiles to z 24). */
const MAX_ZOOM = 22;
/** The flights' tracks and footprints. */
const FLIGHT_COLOUR = "#3d4656";

export class SkyMap {
  constructor(element, api) {
    this.api = api;
    this.map = L.map(element, {
      zoomControl: true,
      maxZoom: MAX_ZOOM,
      attributionControl: true,
    });
    this.map.attributionControl.setPrefix("Leaflet");
    // No view yet: the tile layers wait for fitRegions() (a world view first would ask the
    // server for tiles nobody looks at).
    // Dataframes can have many thousands of features: they go on one canvas. The few
    // flight tracks, footprints and drone routes stay SVG paths.
    this.canvas = L.canvas({ padding: 0.5 });
    this.basemap = L.tileLayer("/tiles/{z}/{x}/{y}.png?layers=basemap", {
      maxZoom: MAX_ZOOM,
      maxNativeZoom: MAX_ZOOM,
      attribution: "SkyQuery region layers",
    }).addTo(this.map);
    // On the map once a flight has aligned frames (before, its tiles are all transparent).
    this.ortho = L.tileLayer("/tiles/{z}/{x}/{y}.png?layers=ortho", {
      maxZoom: MAX_ZOOM,
      attribution: "SkyQuery orthomosaic",
    });
    this.tracks = L.featureGroup().addTo(this.map);
    this.footprints = L.featureGroup().addTo(this.map);
    this.control = L.control
      .layers(
        {},
        {
          "Region layers": this.basemap,
          Orthomosaic: this.ortho,
          "Flight tracks": this.tracks,
          "Flight footprints": this.footprints,
        },
        { collapsed: false, position: "topright" },
      )
      .addTo(this.map);
    this.flightLayers = new Map();
    this.dfLayers = new Map();
    this.colourCount = 0;
    this.fitted = false;
    this.orthoShown = false;
  }

  /** Centre the map on the first region with bounds (once, at start); the world without one. */
  fitRegions(regions) {
    const r = regions.find((x) => x.bounds_lonlat);
    if (!r) {
      if (regions.length) this.map.setView([regions[0].anchor_lat, regions[0].anchor_lon], 17);
      else this.map.setView([0, 0], 2);
      return;
    }
    const [w, s, e, n] = r.bounds_lonlat;
    this.map.fitBounds([
      [s, w],
      [n, e],
    ]);
    this.fitted = true;
  }

  /** Draw each flight's track and footprints (new flights only). */
  async showFlights(flights) {
    if (flights.some((f) => f.aligned_frames > 0) && !this.orthoShown) {
      this.orthoShown = true;
      this.ortho.addTo(this.map);
    }
    await Promise.all(
      flights
        .filter((f) => !this.flightLayers.has(f.id))
        .map(async (f) => {
          // Flights are drawn in one neutral colour: the palette's colours are the dataframes'.
          const colour = FLIGHT_COLOUR;
          this.flightLayers.set(f.id, null);
          const [track, prints] = await Promise.all([
            this.api.geojson(f.track_url),
            this.api.geojson(f.footprints_url),
          ]);
          const t = L.geoJSON(track, { style: { color: colour, weight: 2, dashArray: "4 4" } });
          const p = L.geoJSON(prints, {
            style: { color: colour, weight: 1, fillOpacity: 0.05, opacity: 0.6 },
          });
          t.bindTooltip(`flight ${f.id}`);
          p.bindTooltip(`flight ${f.id} (footprints)`);
          this.tracks.addLayer(t);
          this.footprints.addLayer(p);
          this.flightLayers.set(f.id, { track: t, footprints: p });
        }),
    );
    if (!this.fitted && this.footprints.getLayers().length) {
      const b = this.footprints.getBounds();
      if (b.isValid()) {
        this.map.fitBounds(b);
        this.fitted = true;
      }
    }
  }

  /** Zoom to one flight's footprints (or track). */
  zoomToFlight(id) {
    const l = this.flightLayers.get(id);
    if (!l) return;
    const b = l.footprints.getBounds().isValid() ? l.footprints.getBounds() : l.track.getBounds();
    if (b.isValid()) this.map.fitBounds(b);
  }

  /** Whether dataframe `key` ("program/name") is on the map. */
  hasDataframe(key) {
    return this.dfLayers.has(key);
  }

  /** Put dataframe `df` on the map (fetching its GeoJSON), or redraw it when it is there. */
  async showDataframe(df) {
    const key = `${df.program}/${df.name}`;
    const old = this.dfLayers.get(key);
    const colour = old ? old.colour : this.colourCount++;
    const geojson = await this.api.geojson(df.geojson_url);
    if (old) this.removeDataframe(key);
    const built = dataframeLayer(df, geojson, colour, this.canvas);
    built.colour = colour;
    built.layer.addTo(this.map);
    if (built.panel) {
      // The legend and slider go with the layer when the layers control hides or shows it.
      built.panel.addTo(this.map);
      built.layer.on("add", () => built.panel.addTo(this.map));
      built.layer.on("remove", () => built.panel.remove());
    }
    this.control.addOverlay(built.layer, `${df.name} <span class="muted">${df.type}</span>`);
    this.dfLayers.set(key, built);
    const b = built.layer.getBounds();
    if (!this.fitted && b.isValid()) {
      this.map.fitBounds(b);
      this.fitted = true;
    }
    return built;
  }

  /** Fit the view to dataframe `key`'s features. */
  zoomToDataframe(key) {
    const l = this.dfLayers.get(key);
    const b = l && l.layer.getBounds();
    if (b && b.isValid()) this.map.fitBounds(b, { maxZoom: 20 });
  }

  /** Take dataframe `key` off the map. */
  removeDataframe(key) {
    const l = this.dfLayers.get(key);
    if (!l) return;
    l.layer.off("add remove");
    this.map.removeLayer(l.layer);
    if (l.panel) l.panel.remove();
    this.control.removeLayer(l.layer);
    this.dfLayers.delete(key);
  }
}
