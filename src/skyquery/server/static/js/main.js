// The page: wires the editor, the map, the outputs, the status panel and the live events to
// the server's API. The paper's workflow (§7): write a program, check it as you type, run it
// on the captured flights, look at its dataframes on the map, watch the drones fly.

import { api, ApiError, firstRead, getToken, initialToken, setToken } from "./api.js";
import { DroneLayer } from "./drones.js";
import { ProgramEditor } from "./editor.js";
import { LiveEvents } from "./live.js";
import { SkyMap } from "./map.js";
import { OutputsPanel } from "./outputs.js";
import { StatusPanel } from "./status.js";

/** Seconds between refreshes of the flight list (new flights arrive without an event). */
const FLIGHTS_REFRESH_S = 15;
/** Milliseconds to gather `rows` events before one refresh of the outputs. */
const ROWS_DEBOUNCE_MS = 500;
/** Seconds between reads of the drones and jobs while the WebSocket is down. */
const POLL_S = 1;

const $ = (sel) => document.querySelector(sel);

/** "a=b, c=d" as {a: "b", c: "d"}; throws on a part without "=". */
export function parseModels(text) {
  const out = {};
  for (const part of text.split(",")) {
    const p = part.trim();
    if (!p) continue;
    const eq = p.indexOf("=");
    if (eq <= 0 || eq === p.length - 1) {
      throw new Error(`expected NAME=MODEL pairs such as car_model=groundtruth, got '${p}'`);
    }
    out[p.slice(0, eq).trim()] = p.slice(eq + 1).trim();
  }
  return out;
}

class App {
  constructor(vocab) {
    this.vocab = vocab;
    this.notice = $("#notice");
    this.skymap = new SkyMap($("#map"), api);
    this.drones = new DroneLayer(this.skymap.map);
    this.status = new StatusPanel(
      { flights: $("#flights"), jobs: $("#jobs"), drones: $("#drones") },
      {
        zoomToFlight: (id) => this.skymap.zoomToFlight(id),
        followDrone: (id) => this.drones.follow(id),
        cancelJob: (id) => this.cancelJob(id),
        droneLog: (id) => api.droneLog(id),
      },
    );
    this.outputs = new OutputsPanel(
      $("#dataframes"),
      {
        show: (df) => this.skymap.showDataframe(df),
        hide: (key) => this.skymap.removeDataframe(key),
        shown: (key) => this.skymap.hasDataframe(key),
        zoom: (key) => this.skymap.zoomToDataframe(key),
      },
      (m) => this.say(m),
    );
    this.editor = new ProgramEditor(
      $("#editor"),
      vocab,
      (source, signal) => api.check(source, this.programName(), this.modelsOrEmpty(), signal),
      { errors: $("#check-errors"), status: $("#check-status"), hint: $("#signature") },
    );
    this.editor.onChecked(() => this.updateButtons());
    this.dataframes = [];
    this.rowsTimer = null;
    this.flightsTimer = null;
    this.pendingRun = null; // the job id of the run this page started
    this.liveState = "connecting";
    this.polling = false;
  }

  say(message, kind = "error") {
    this.notice.textContent = message;
    this.notice.dataset.kind = kind;
    this.notice.hidden = !message;
  }

  programName() {
    return $("#program-name").value.trim() || "draft";
  }

  modelsOrEmpty() {
    try {
      return parseModels($("#models").value);
    } catch {
      return {};
    }
  }

  updateButtons() {
    const valid = this.editor.lastCheck?.valid === true;
    $("#run").disabled = !valid;
    $("#run").title = valid ? "" : "the program must check before it runs";
  }

  async start() {
    this.wireControls();
    const live = new LiveEvents(
      (e) => this.onEvent(e),
      (state) => {
        this.liveState = state;
        const shown = { open: "live", connecting: "connecting", closed: "polling" }[state];
        $("#live").dataset.state = shown;
        $("#live").textContent = shown === "connecting" ? "connecting…" : shown;
        $("#live").title =
          state === "open"
            ? "live events over the WebSocket"
            : "no WebSocket: drones and jobs are read every second";
        if (state === "closed") this.poll();
      },
    );
    live.connect();
    // The lists first (the page is usable once they are in), then the flights' drawings.
    let flights = [];
    const tasks = [
      api.regions().then((r) => this.skymap.fitRegions(r)),
      api.flights().then((f) => {
        flights = f;
        this.showFlightList(f);
      }),
      this.loadPrograms(),
      this.refreshDataframes(),
      api.jobs().then((jobs) => jobs.forEach((j) => this.status.updateJob(j))),
      api.drones().then((ds) => {
        ds.forEach((d) => this.onDrone(d));
        this.status.noDrones();
      }),
    ];
    const results = await Promise.allSettled(tasks);
    const failed = results.find((r) => r.status === "rejected");
    if (failed) this.say(failed.reason.message);
    document.body.dataset.ready = "true";
    try {
      await this.skymap.showFlights(flights);
    } catch (err) {
      this.say(err.message);
    }
    document.body.dataset.drawn = "true";
    setInterval(() => this.refreshFlights().catch(() => {}), FLIGHTS_REFRESH_S * 1000);
  }

  wireControls() {
    const tokenInput = $("#token");
    tokenInput.value = getToken();
    tokenInput.addEventListener("change", () => setToken(tokenInput.value));
    $("#token-form").addEventListener("submit", (e) => {
      e.preventDefault();
      setToken(tokenInput.value);
    });
    $("#program-select").addEventListener("change", (e) => this.openProgram(e.target.value));
    $("#program-name").addEventListener("change", () => this.editor.changed(0));
    $("#models").addEventListener("change", () => {
      try {
        parseModels($("#models").value);
        this.say("");
      } catch (err) {
        this.say(err.message);
      }
      this.editor.changed(0);
    });
    $("#save").addEventListener("click", () => this.guard(() => this.save()));
    $("#run").addEventListener("click", () => this.guard(() => this.run()));
    this.updateButtons();
  }

  /** Run `fn`, showing its error (a missing token gets its own advice). */
  async guard(fn) {
    try {
      await fn();
    } catch (err) {
      if (err instanceof ApiError && err.status === 401) {
        this.say(`${err.message}: paste the token that 'skyquery serve' printed above`);
        $("#token").focus();
      } else {
        this.say(err.message);
      }
    }
  }

  async loadPrograms(select = null) {
    const programs = await api.programs();
    const sel = $("#program-select");
    sel.replaceChildren(new Option("new program…", ""));
    for (const p of programs) sel.append(new Option(p.name, p.name));
    if (select !== null) sel.value = select;
  }

  async openProgram(name) {
    if (!name) {
      $("#program-name").value = "";
      this.editor.value = "";
      return;
    }
    await this.guard(async () => {
      const p = await api.program(name);
      $("#program-name").value = p.name;
      this.editor.value = p.source;
      this.outputs.set(this.dataframes, p.name);
    });
  }

  async save() {
    const name = $("#program-name").value.trim();
    if (!$("#program-name").checkValidity() || !name) {
      throw new Error(
        "expected a program name of letters, digits, '_', '.' or '-' (starting with a letter " +
          `or digit), got '${name}'`,
      );
    }
    const p = await api.saveProgram(name, this.editor.value);
    await this.loadPrograms(p.name);
    this.say(`saved ${p.name}`, "info");
    return p;
  }

  async run() {
    const models = parseModels($("#models").value);
    const p = await this.save();
    const options = { models };
    const cell = Number($("#cell").value);
    if ($("#cell").value !== "") options.cell_m = cell;
    const job = await api.runProgram(p.name, options);
    this.pendingRun = job.id;
    this.status.updateJob(job);
    this.say(`running ${p.name} on the captured flights (job ${job.id})`, "info");
  }

  /**
   * While the WebSocket is down (a proxy that refuses upgrades, a server restarting), read
   * the drones and jobs from the REST routes every POLL_S seconds instead.
   */
  async poll() {
    if (this.polling) return;
    this.polling = true;
    try {
      while (this.liveState !== "open") {
        try {
          const [drones, jobs] = await Promise.all([api.drones(), api.jobs()]);
          drones.forEach((d) => this.onDrone(d));
          jobs.forEach((j) => this.onJob(j));
        } catch {
          // The server is away as well: the next round tries again.
        }
        await new Promise((r) => setTimeout(r, POLL_S * 1000));
      }
    } finally {
      this.polling = false;
    }
  }

  async cancelJob(id) {
    await this.guard(async () => this.status.updateJob(await api.cancelJob(id)));
  }

  showFlightList(flights) {
    this.status.setFlights(flights);
    $("#flight-count").textContent = String(flights.length);
  }

  async refreshFlights() {
    const flights = await api.flights();
    this.showFlightList(flights);
    await this.skymap.showFlights(flights);
  }

  async refreshDataframes() {
    this.dataframes = await api.dataframes();
    this.outputs.set(this.dataframes, this.programName());
    return this.dataframes;
  }

  onEvent(e) {
    if (e.type === "drone" && e.drone) this.onDrone(e.drone);
    else if (e.type === "job" && e.job) this.onJob(e.job);
    else if (e.type === "rows") this.onRows();
    else if (e.type === "flight") this.onFlight();
  }

  onDrone(drone) {
    this.drones.update(drone);
    this.status.updateDrone(drone);
  }

  onJob(job) {
    const before = this.status.jobs.get(job.id);
    if (before && JSON.stringify(before) === JSON.stringify(job)) return;
    this.status.updateJob(job);
    const finishedNow = job.state === "done" && (!before || before.state !== "done");
    if (finishedNow && job.kind === "run") this.afterRun(job).catch((err) => this.say(err.message));
    if (job.state === "failed" && job.id === this.pendingRun) this.say(`run failed: ${job.error}`);
  }

  /**
   * A run finished: list its dataframes, redraw those on the map, and, when none of the
   * program's are shown, put its last matrix (in program order) on the map.
   */
  async afterRun(job) {
    const frames = await this.refreshDataframes();
    const mine = frames.filter((d) => d.program === job.program);
    const shown = mine.filter((d) => this.skymap.hasDataframe(`${d.program}/${d.name}`));
    for (const d of shown) await this.skymap.showDataframe(d);
    if (!shown.length && job.id === this.pendingRun) {
      const order = (this.editor.lastCheck?.dataframes || []).map((d) => d.name);
      const matrices = mine
        .filter((d) => d.type === "Matrix" && d.rows > 0)
        .sort((a, b) => order.indexOf(a.name) - order.indexOf(b.name));
      const pick = matrices[matrices.length - 1];
      if (pick) {
        await this.skymap.showDataframe(pick);
        this.outputs.markShown(`${pick.program}/${pick.name}`);
      }
    }
    if (job.id === this.pendingRun) {
      // As the CLI says it: a rerun over flights it has seen reads "0 new flights (1 in all)".
      const n = job.result?.new_flights ?? 0;
      const all = job.result?.flights ?? n;
      this.say(`${job.program}: ran on ${n} new flight${n === 1 ? "" : "s"} (${all} in all)`, "info");
    }
  }

  /** A flight landed (the demo's loop): list it and draw it, gathering a round's landings. */
  onFlight() {
    clearTimeout(this.flightsTimer);
    this.flightsTimer = setTimeout(() => {
      this.refreshFlights().catch((err) => this.say(err.message));
    }, ROWS_DEBOUNCE_MS);
  }

  onRows() {
    clearTimeout(this.rowsTimer);
    this.rowsTimer = setTimeout(async () => {
      try {
        const frames = await this.refreshDataframes();
        for (const d of frames) {
          const key = `${d.program}/${d.name}`;
          if (this.skymap.hasDataframe(key)) await this.skymap.showDataframe(d);
        }
      } catch (err) {
        this.say(err.message);
      }
    }, ROWS_DEBOUNCE_MS);
  }
}

async function main() {
  setToken(initialToken());
  const vocab = await firstRead("vocabulary", async () => {
    const resp = await fetch("/static/dsl_vocabulary.json");
    if (!resp.ok) throw new Error(`expected the DSL vocabulary, got HTTP ${resp.status}`);
    return resp.json();
  });
  await new App(vocab).start();
}

main().catch((err) => {
  const n = document.querySelector("#notice");
  n.textContent = `the page failed to start: ${err.message}`;
  n.hidden = false;
});
