// The drones on the map: a marker per drone that points where it heads, its planned route,
// and the trail it has flown since the page opened, all moved by the WebSocket's drone events.

import L from "./leaflet.js";
import { CATEGORICAL } from "./colors.js";
import { escapeHtml } from "./dsl.js";

/** Positions kept in a drone's trail. */
const TRAIL_POINTS = 500;

function iconHtml(drone, colour) {
  const yaw = Number.isFinite(drone.yaw_deg) ? drone.yaw_deg : 0;
  // The arrow is drawn pointing north; yaw_deg is clockwise from north, as CSS rotates.
  return (
    `<div class="drone-arrow" style="transform: rotate(${yaw}deg)">` +
    `<svg viewBox="0 0 24 24" width="24" height="24"><path d="M12 2 L20 21 L12 16 L4 21 Z" ` +
    `fill="${colour}" stroke="#111" stroke-width="1.5"/></svg></div>` +
    `<div class="drone-label">${escapeHtml(drone.id)}</div>`
  );
}

export class DroneLayer {
  constructor(map) {
    this.map = map;
    this.group = L.layerGroup().addTo(map);
    this.drones = new Map();
  }

  /** Move (or add) the drone of one `drone` event. */
  update(drone) {
    if (!Number.isFinite(drone.lat) || !Number.isFinite(drone.lon)) return;
    let d = this.drones.get(drone.id);
    const at = L.latLng(drone.lat, drone.lon);
    if (!d) {
      const colour = CATEGORICAL[this.drones.size % CATEGORICAL.length];
      d = {
        colour,
        route: L.polyline([], { color: colour, weight: 2, dashArray: "6 6", opacity: 0.9 }),
        trail: L.polyline([], { color: colour, weight: 3, opacity: 0.5 }),
        marker: L.marker(at, { icon: L.divIcon({ className: "drone-icon", iconSize: [24, 24] }) }),
      };
      d.route.addTo(this.group);
      d.trail.addTo(this.group);
      d.marker.addTo(this.group);
      d.marker.bindPopup("");
      this.drones.set(drone.id, d);
    }
    d.state = drone;
    d.marker.setLatLng(at);
    d.marker.setIcon(
      L.divIcon({
        className: `drone-icon drone-${drone.state}`,
        html: iconHtml(drone, d.colour),
        iconSize: [24, 24],
        iconAnchor: [12, 12],
      }),
    );
    d.marker.getElement()?.setAttribute("data-drone", drone.id);
    d.marker.setPopupContent(popupHtml(drone));
    const route = Array.isArray(drone.route) ? drone.route : [];
    d.route.setLatLngs(route.map(([lon, lat]) => [lat, lon]));
    const trail = d.trail.getLatLngs();
    trail.push(at);
    if (trail.length > TRAIL_POINTS) trail.splice(0, trail.length - TRAIL_POINTS);
    d.trail.setLatLngs(trail);
  }

  /** The drone's marker position as [lat, lon], or null (for the status panel and tests). */
  position(id) {
    const d = this.drones.get(id);
    if (!d) return null;
    const p = d.marker.getLatLng();
    return [p.lat, p.lng];
  }

  /** Centre the map on a drone. */
  follow(id) {
    const d = this.drones.get(id);
    if (d) this.map.panTo(d.marker.getLatLng());
  }
}

function popupHtml(drone) {
  const battery = Number.isFinite(drone.battery_frac)
    ? `${Math.round(drone.battery_frac * 100)} %`
    : "unknown";
  const alt = Number.isFinite(drone.alt_m) ? `${drone.alt_m.toFixed(1)} m` : "unknown";
  return (
    `<div class="popup"><b>drone ${escapeHtml(drone.id)}</b><table>` +
    `<tr><th>state</th><td>${escapeHtml(String(drone.state))}</td></tr>` +
    `<tr><th>altitude</th><td>${alt}</td></tr>` +
    `<tr><th>battery</th><td>${battery}</td></tr></table></div>`
  );
}
