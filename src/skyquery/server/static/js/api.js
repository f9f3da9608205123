// The UI's client of the server's REST API (docs/api.md): one fetch wrapper, the token, and
// one function per route the page uses.
//
// Every error response has one shape ({"ok": false, "error", "status"}); request() turns it
// (or a network failure) into an ApiError whose message is the server's one sentence, so
// each caller shows it as it is.

const TOKEN_KEY = "skyquery.token";

/** An error answer of the API (or no answer at all: status 0). */
export class ApiError extends Error {
  constructor(message, status) {
    super(message);
    this.name = "ApiError";
    this.status = status;
  }
}

/**
 * The token for mutating routes: a `#token=...` in the page's address (what `skyquery
 * serve` can print as a link; the fragment never reaches the server's logs) wins and is
 * remembered, otherwise the one remembered in this browser, otherwise "".
 */
export function initialToken(location = window.location, storage = window.localStorage) {
  const m = /(?:^#|&)token=([^&]+)/.exec(location.hash || "");
  if (m) {
    const token = decodeURIComponent(m[1]);
    storage.setItem(TOKEN_KEY, token);
    // Keep the token out of the address bar (and so out of bookmarks and screenshots).
    window.history.replaceState(null, "", location.pathname + location.search);
    return token;
  }
  return storage.getItem(TOKEN_KEY) || "";
}

let token = "";

/** Set (and remember) the token that mutating requests send. */
export function setToken(value) {
  token = value.trim();
  window.localStorage.setItem(TOKEN_KEY, token);
}

/** The token mutating requests send now. */
export function getToken() {
  return token;
}

/**
 * Send one request to the API and return its JSON body (or the Response for `raw`).
 * `body` is sent as JSON; `auth` adds the bearer token. Throws ApiError.
 */
export async function request(method, path, { body, auth = false, raw = false, signal } = {}) {
  const headers = {};
  if (body !== undefined) headers["Content-Type"] = "application/json";
  if (auth) headers.Authorization = `Bearer ${token}`;
  let resp;
  try {
    resp = await fetch(path, {
      method,
      headers,
      body: body === undefined ? undefined : JSON.stringify(body),
      signal,
    });
  } catch (err) {
    if (err.name === "AbortError") throw err;
    throw new ApiError(`expected an answer from the server for ${method} ${path}, got none`, 0);
  }
  if (raw && resp.ok) return resp;
  let data = null;
  try {
    data = await resp.json();
  } catch {
    data = null;
  }
  if (!resp.ok || data === null || data.ok === false) {
    const message =
      data && typeof data.error === "string"
        ? data.error
        : `expected a JSON answer from ${method} ${path}, got HTTP ${resp.status}`;
    throw new ApiError(message, resp.status);
  }
  return data;
}

const enc = encodeURIComponent;

/**
 * The first screen's reads that the server inlined in the page (skyquery.server.page): the
 * vocabulary and the lists of /api/regions, flights, programs, dataframes, jobs, drones.
 */
const bootstrap = (() => {
  const el = document.getElementById("skyquery-bootstrap");
  try {
    return el ? JSON.parse(el.textContent) : {};
  } catch {
    return {};
  }
})();

/** The inlined `key` the first time it is asked for, `load()` every later time. */
export function firstRead(key, load) {
  if (Object.prototype.hasOwnProperty.call(bootstrap, key)) {
    const value = bootstrap[key];
    delete bootstrap[key];
    return Promise.resolve(value);
  }
  return load();
}

export const api = {
  health: () => request("GET", "/api/health"),
  regions: () => firstRead("regions", () => request("GET", "/api/regions").then((d) => d.regions)),
  flights: () => firstRead("flights", () => request("GET", "/api/flights").then((d) => d.flights)),
  geojson: (url) => request("GET", url),
  programs: () =>
    firstRead("programs", () => request("GET", "/api/programs").then((d) => d.programs)),
  program: (name) => request("GET", `/api/programs/${enc(name)}`).then((d) => d.program),
  saveProgram: (name, source) =>
    request("POST", "/api/programs", { body: { name, source }, auth: true }).then(
      (d) => d.program,
    ),
  check: (source, name, models, signal) =>
    request("POST", "/api/check", { body: { source, name, models }, signal }),
  runProgram: (name, options) =>
    request("POST", `/api/programs/${enc(name)}/run`, { body: options, auth: true }).then(
      (d) => d.job,
    ),
  jobs: () => firstRead("jobs", () => request("GET", "/api/jobs").then((d) => d.jobs)),
  cancelJob: (id) =>
    request("POST", `/api/jobs/${enc(id)}/cancel`, { auth: true }).then((d) => d.job),
  dataframes: () =>
    firstRead("dataframes", () => request("GET", "/api/dataframes").then((d) => d.dataframes)),
  times: (df) =>
    request("GET", `/api/dataframes/${enc(df.program)}/${enc(df.name)}/times`).then(
      (d) => d.times,
    ),
  drones: () => firstRead("drones", () => request("GET", "/api/drones").then((d) => d.drones)),
  droneLog: (id) => request("GET", `/api/drones/${enc(id)}/log`).then((d) => d.log),
};
