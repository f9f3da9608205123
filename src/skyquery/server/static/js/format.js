// How the page writes numbers and times: legends, popups, the status panel. The browser
// tests hold the same rules (tests/browser/_ui.py) to compare the page with the data.

/** A number for a legend: integers as they are, others with three significant digits. */
export function formatValue(v) {
  if (!Number.isFinite(v)) return String(v);
  if (Number.isInteger(v)) return String(v);
  const a = Math.abs(v);
  if (a >= 1000 || a < 0.01) return v.toExponential(2);
  // Trailing zeros go only after a decimal point: 0.500 is 0.5, but 120 stays 120.
  return v.toPrecision(3).replace(/(\.\d*?)0+$/, "$1").replace(/\.$/, "");
}

/** Seconds since the epoch as "YYYY-MM-DD HH:MM:SS UTC". */
export function utcTime(t_s) {
  return `${new Date(t_s * 1000).toISOString().slice(0, 19).replace("T", " ")} UTC`;
}
