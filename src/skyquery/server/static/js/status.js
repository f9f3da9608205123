// The status panel: the captured flights, the jobs with their progress, and the drones with
// their mission states, kept current from the REST routes and the live events.

import { escapeHtml } from "./dsl.js";
import { utcTime } from "./format.js";

const FINISHED = new Set(["done", "failed", "cancelled"]);
/** Mission-log entries a drone's row shows. */
const LOG_SHOWN = 8;

function el(html) {
  const t = document.createElement("template");
  t.innerHTML = html.trim();
  return t.content.firstElementChild;
}

function duration(s) {
  if (!Number.isFinite(s)) return "";
  if (s < 60) return `${s.toFixed(1)} s`;
  return `${Math.floor(s / 60)} min ${Math.round(s % 60)} s`;
}

/** What a job's done/total counts: a run's flights, or the stage a loop round is in. */
export function jobUnit(job) {
  const stages = { fly: "drones landed", engine: "flights processed" };
  if (job.kind !== "loop") return "flights";
  return stages[job.stage] || job.stage || "steps";
}

export class StatusPanel {
  /**
   * @param {{flights: HTMLElement, jobs: HTMLElement, drones: HTMLElement}} lists the <ul>s
   * @param {{zoomToFlight, followDrone, cancelJob, droneLog}} actions what the buttons do
   *   (droneLog(id) resolves to the drone's mission log, oldest first)
   */
  constructor(lists, actions) {
    this.lists = lists;
    this.actions = actions;
    this.jobs = new Map();
    this.drones = new Map();
  }

  setFlights(flights) {
    const ul = this.lists.flights;
    ul.replaceChildren();
    if (!flights.length) ul.append(el('<li class="empty">no flights captured yet</li>'));
    for (const f of flights) {
      // A flight flown with the video off (the demo's loop) has no thumbnail and shows the
      // simulator's true footprints.
      const video = f.media_kind !== "none" && f.thumbnail_url;
      const frames = video
        ? `${f.frame_count} frames · ${f.aligned_frames} aligned`
        : `no video · ${f.frame_count} true footprints`;
      const li = el(
        `<li class="flight" data-flight="${escapeHtml(f.id)}">` +
          (video
            ? `<img alt="" loading="lazy" width="64" src="${escapeHtml(f.thumbnail_url)}">`
            : "") +
          `<div><button type="button" class="link">${escapeHtml(f.id)}</button>` +
          `<div class="muted">${escapeHtml(f.drone || "")} · ${escapeHtml(utcTime(f.start_t))}</div>` +
          `<div class="muted">${duration(f.duration_s)} · ${frames}</div></div></li>`,
      );
      // A video that cannot be read has no thumbnail: drop the broken image, keep the row.
      li.querySelector("img")?.addEventListener("error", (e) => e.target.remove());
      li.querySelector("button").addEventListener("click", () => this.actions.zoomToFlight(f.id));
      ul.append(li);
    }
    this.lists.flights.dataset.count = String(flights.length);
  }

  /** Show one job's state (from the REST list or a `job` event; a `loop` job is a round of
   * the demo's closed loop, which runs on its own and has no cancel button). */
  updateJob(job) {
    this.jobs.set(job.id, job);
    this.renderJobs();
  }

  renderJobs() {
    const ul = this.lists.jobs;
    ul.replaceChildren();
    const jobs = [...this.jobs.values()].sort((a, b) => b.created_t - a.created_t);
    if (!jobs.length) ul.append(el('<li class="empty">no jobs</li>'));
    for (const j of jobs.slice(0, 20)) {
      const pct = Math.round(100 * (j.progress || 0));
      const li = el(
        `<li class="job" data-job="${escapeHtml(j.id)}" data-state="${escapeHtml(j.state)}">` +
          `<div><b>${escapeHtml(j.kind)}</b> ${escapeHtml(j.program || "")} ` +
          `<span class="badge state-${escapeHtml(j.state)}">${escapeHtml(j.state)}</span></div>` +
          `<progress max="100" value="${pct}"></progress> ` +
          `<span class="muted">${j.done}/${j.total} ${escapeHtml(jobUnit(j))}</span>` +
          (j.error ? `<div class="error-text">${escapeHtml(j.error)}</div>` : "") +
          (FINISHED.has(j.state) || j.kind === "loop"
            ? ""
            : '<button type="button" class="cancel">cancel</button>') +
          `</li>`,
      );
      li.querySelector(".cancel")?.addEventListener("click", () => this.actions.cancelJob(j.id));
      ul.append(li);
    }
  }

  /** Show one drone's state (from the REST list or a `drone` event). */
  updateDrone(drone) {
    this.drones.set(drone.id, drone);
    const ul = this.lists.drones;
    ul.querySelector(".empty")?.remove();
    let li = ul.querySelector(`li[data-drone="${CSS.escape(drone.id)}"]`);
    if (!li) {
      li = el(
        `<li class="drone" data-drone="${escapeHtml(drone.id)}"><div class="now"></div>` +
          `<ol class="mission-log" hidden></ol></li>`,
      );
      li.querySelector(".now").addEventListener("click", () => this.toggleLog(drone.id, li));
      ul.append(li);
    }
    const battery = Number.isFinite(drone.battery_frac) ? Math.round(100 * drone.battery_frac) : 0;
    li.dataset.state = drone.state;
    li.querySelector(".now").innerHTML =
      `<div><b>${escapeHtml(drone.id)}</b> <span class="badge state-${escapeHtml(drone.state)}">` +
      `${escapeHtml(drone.state)}</span></div>` +
      `<meter min="0" max="100" low="25" high="60" optimum="100" value="${battery}"></meter> ` +
      `<span class="muted">${battery} % · ${Number.isFinite(drone.alt_m) ? drone.alt_m.toFixed(0) : "?"} m</span>`;
    if (!li.querySelector(".mission-log").hidden) this.showLog(drone.id, li);
  }

  /** A click on a drone: centre the map on it and show (or hide) its mission log. */
  toggleLog(id, li) {
    this.actions.followDrone(id);
    const ol = li.querySelector(".mission-log");
    ol.hidden = !ol.hidden;
    if (!ol.hidden) this.showLog(id, li);
  }

  async showLog(id, li) {
    const ol = li.querySelector(".mission-log");
    let log;
    try {
      log = await this.actions.droneLog(id);
    } catch (err) {
      ol.replaceChildren(el(`<li class="error-text">${escapeHtml(err.message)}</li>`));
      return;
    }
    ol.replaceChildren();
    if (!log.length) ol.append(el('<li class="muted">no mission log yet</li>'));
    // The latest entries, newest first: what an operator looks for.
    for (const e of log.slice(-LOG_SHOWN).reverse()) {
      ol.append(
        el(
          `<li><span class="muted">${escapeHtml(utcTime(e.t).slice(11, 19))}</span> ` +
            `<span class="badge state-${escapeHtml(e.state)}">${escapeHtml(e.state)}</span> ` +
            `${escapeHtml(e.message)}</li>`,
        ),
      );
    }
  }

  noDrones() {
    if (!this.drones.size) {
      this.lists.drones.replaceChildren(el('<li class="empty">no drones reporting</li>'));
    }
  }
}
