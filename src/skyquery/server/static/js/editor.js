// The program editor: a textarea with the DSL highlighted under it, line numbers, the
// signature of the operator under the caret, and the check route's errors shown inline as
// the user types.
//
// The textarea keeps the text (so selection, undo, paste and accessibility are the
// browser's own); its glyphs are transparent and a <pre> of identical metrics behind it
// shows the highlighted copy. Checks are debounced and a newer keystroke aborts the check
// in flight, so the errors shown are always those of the text on screen.

import { callAt, escapeHtml, highlight } from "./dsl.js";

/** Milliseconds of typing pause before the program is checked. */
export const CHECK_DELAY_MS = 250;

export class ProgramEditor {
  /**
   * @param {HTMLElement} root the .editor element (holds .gutter, pre.hl and textarea)
   * @param {object} vocab the DSL vocabulary (dsl_vocabulary.json)
   * @param {(source: string, signal: AbortSignal) => Promise<object>} check the check call
   * @param {{errors: HTMLElement, status: HTMLElement, hint: HTMLElement}} out where results go
   */
  constructor(root, vocab, check, out) {
    this.root = root;
    this.vocab = vocab;
    this.check = check;
    this.out = out;
    this.textarea = root.querySelector("textarea");
    this.pre = root.querySelector("pre.hl");
    this.gutter = root.querySelector(".gutter");
    this.errors = [];
    this.stale = false;
    this.lastCheck = null;
    this.timer = null;
    this.inflight = null;
    this.listeners = new Set();
    this.textarea.addEventListener("input", () => this.changed());
    this.textarea.addEventListener("scroll", () => this.syncScroll());
    for (const ev of ["keyup", "click", "focus"]) {
      this.textarea.addEventListener(ev, () => this.showSignature());
    }
    this.render();
  }

  /** The program text. */
  get value() {
    return this.textarea.value;
  }

  /** Replace the program text (a loaded program) and check it at once. */
  set value(source) {
    this.textarea.value = source;
    this.changed(0);
  }

  /** Call `fn(result)` after every completed check (the Check object of the API). */
  onChecked(fn) {
    this.listeners.add(fn);
  }

  changed(delayMs = CHECK_DELAY_MS) {
    // The old mark points at text that may have moved: it goes until the new check; the
    // old errors stay listed, dimmed, so the panel does not jump on every keystroke.
    this.stale = true;
    this.render();
    this.out.errors.classList.add("stale");
    this.out.status.dataset.state = "checking";
    clearTimeout(this.timer);
    this.timer = setTimeout(() => this.runCheck(), delayMs);
  }

  async runCheck() {
    if (this.inflight) this.inflight.abort();
    const ctl = new AbortController();
    this.inflight = ctl;
    const source = this.textarea.value;
    let result;
    try {
      result = await this.check(source, ctl.signal);
    } catch (err) {
      if (err.name === "AbortError") return;
      this.errors = [];
      this.stale = false;
      this.out.errors.classList.remove("stale");
      this.render();
      this.setStatus("failed", `could not check: ${err.message}`);
      return;
    } finally {
      if (this.inflight === ctl) this.inflight = null;
    }
    if (ctl.signal.aborted || source !== this.textarea.value) return;
    this.lastCheck = result;
    this.errors = result.errors || [];
    this.stale = false;
    this.out.errors.classList.remove("stale");
    this.render();
    if (result.valid) {
      const names = result.dataframes.map((d) => `${d.name} (${d.type})`).join(", ");
      this.setStatus("valid", `ok: ${result.statements} statements: ${names}`);
    } else {
      const n = this.errors.length;
      this.setStatus("invalid", `${n} error${n === 1 ? "" : "s"}`);
    }
    for (const fn of this.listeners) fn(result);
  }

  setStatus(kind, text) {
    this.out.status.dataset.state = kind;
    this.out.status.textContent = text;
  }

  render() {
    const source = this.textarea.value;
    const first = this.stale ? null : this.errors.find((e) => e.line > 0) || null;
    this.pre.innerHTML = highlight(source, this.vocab, first);
    const lines = source.split("\n").length;
    const bad = new Set(this.errors.map((e) => e.line));
    const nums = [];
    for (let k = 1; k <= lines; k += 1) {
      nums.push(`<span${bad.has(k) ? ' class="bad"' : ""}>${k}</span>`);
    }
    this.gutter.innerHTML = nums.join("\n");
    this.renderErrors();
    this.syncScroll();
  }

  renderErrors() {
    const list = this.out.errors;
    list.replaceChildren();
    for (const e of this.errors) {
      const li = document.createElement("li");
      li.className = "dsl-error-item";
      const where = e.line > 0 ? `${e.line}:${e.col}` : "program";
      li.innerHTML =
        `<button type="button" class="where">${where}</button> ` +
        `<span class="message">${escapeHtml(e.message)}</span>` +
        (e.hint ? `<div class="hint">${escapeHtml(e.hint)}</div>` : "");
      li.querySelector(".where").addEventListener("click", () => this.focusAt(e.line, e.col));
      list.append(li);
    }
  }

  /** Put the caret at line:col (1-based). */
  focusAt(line, col) {
    if (line < 1) return;
    const lines = this.textarea.value.split("\n");
    let offset = 0;
    for (let k = 0; k < Math.min(line - 1, lines.length); k += 1) offset += lines[k].length + 1;
    offset += Math.max(0, col - 1);
    this.textarea.focus();
    this.textarea.setSelectionRange(offset, offset);
    this.showSignature();
  }

  showSignature() {
    const call = callAt(this.textarea.value, this.textarea.selectionStart);
    const op = call && this.vocab.operators[call.name];
    const text = op ? `${op.signature}: ${op.doc.replaceAll("``", "")}` : "";
    this.out.hint.textContent = text;
    this.out.hint.title = text;
  }

  syncScroll() {
    this.pre.scrollTop = this.textarea.scrollTop;
    this.pre.scrollLeft = this.textarea.scrollLeft;
    this.gutter.scrollTop = this.textarea.scrollTop;
  }
}
