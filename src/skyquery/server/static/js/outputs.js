// The outputs panel: the dataframes of the program's latest run, each with a switch that puts
// it on the map and its exports (GeoJSON, CSV) as downloads.

import { escapeHtml } from "./dsl.js";

export class OutputsPanel {
  /**
   * @param {HTMLElement} list the <ul> of dataframes
   * @param {{show, hide, shown, zoom}} map put a dataframe on the map, take it off, whether
   *   it is on, fit the view to it (the last three by "program/name")
   * @param {(message: string) => void} notify shows an error line
   */
  constructor(list, map, notify) {
    this.list = list;
    this.map = map;
    this.notify = notify;
    this.frames = [];
  }

  /** List `dataframes` (all programs'), those of `program` first. */
  set(dataframes, program) {
    this.frames = dataframes;
    const ul = this.list;
    ul.replaceChildren();
    const mine = dataframes.filter((d) => d.program === program);
    const others = dataframes.filter((d) => d.program !== program);
    if (!dataframes.length) {
      const li = document.createElement("li");
      li.className = "empty";
      li.textContent = "no outputs yet: run a program on the captured flights";
      ul.append(li);
    }
    for (const df of [...mine, ...others]) ul.append(this.row(df));
  }

  row(df) {
    const key = `${df.program}/${df.name}`;
    const li = document.createElement("li");
    li.className = "dataframe";
    li.dataset.dataframe = key;
    li.dataset.type = df.type;
    li.innerHTML =
      `<label><input type="checkbox" class="on-map"${this.map.shown(key) ? " checked" : ""}> ` +
      `<b>${escapeHtml(df.name)}</b></label> ` +
      `<span class="badge type-${escapeHtml(df.type)}">${escapeHtml(df.type)}</span> ` +
      `<span class="muted">${escapeHtml(df.program)} · ${df.rows} rows</span> ` +
      `<a class="export" href="${escapeHtml(df.geojson_url)}" download="${escapeHtml(`${df.program}-${df.name}`)}.geojson">GeoJSON</a> ` +
      `<a class="export" href="${escapeHtml(df.csv_url)}" download="${escapeHtml(`${df.program}-${df.name}`)}.csv">CSV</a>` +
      ` <button type="button" class="zoom" title="zoom the map to ${escapeHtml(df.name)}"${this.map.shown(key) ? "" : " hidden"}>zoom</button>`;
    const zoom = li.querySelector(".zoom");
    zoom.addEventListener("click", () => this.map.zoom(key));
    const box = li.querySelector(".on-map");
    box.addEventListener("change", async () => {
      if (!box.checked) {
        this.map.hide(key);
        zoom.hidden = true;
        return;
      }
      box.disabled = true;
      try {
        await this.map.show(df);
        zoom.hidden = false;
      } catch (err) {
        box.checked = false;
        this.notify(`could not show ${key}: ${err.message}`);
      } finally {
        box.disabled = false;
      }
    });
    return li;
  }

  /** Tick the dataframe's switch (it was put on the map by the page, not the user). */
  markShown(key) {
    const li = this.list.querySelector(`li[data-dataframe="${CSS.escape(key)}"]`);
    if (!li) return;
    li.querySelector(".on-map").checked = true;
    li.querySelector(".zoom").hidden = false;
  }
}
