// The DSL's tokens and their highlighting: the terminals of src/skyquery/engine/grammar.lark.
//
// tokenize() splits a program into tokens that cover every character (whitespace and
// characters the grammar rejects included), so the highlighted text lines up with the
// textarea under it character for character. classify() names each token's role with the
// vocabulary of the operator table (dsl_vocabulary.json, which a test keeps equal to the
// engine's registry), and highlight() renders one program as HTML, marking an error at
// line:col when the check route reported one.

// One regex per terminal, tried in this order at each position (the grammar's lexer
// prefers the longest match; these patterns never overlap at their first character except
// for the two-character comparison operators, listed before the one-character ones).
const TERMINALS = [
  ["ws", /[ \t\f]+/y],
  ["newline", /\r?\n/y],
  ["comment", /#[^\n]*/y],
  ["string", /'(?:[^'\\\n\r]|\\[^\n\r])*'|"(?:[^"\\\n\r]|\\[^\n\r])*"/y],
  ["open_string", /'[^\n]*|"[^\n]*/y],
  ["number", /(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?/y],
  ["name", /[A-Za-z_][A-Za-z0-9_]*/y],
  ["compare", /<=|>=|==|<|>/y],
  ["equal", /=/y],
  ["arith", /[+\-*/]/y],
  ["punct", /[(),]/y],
];

/**
 * Split `source` into tokens {kind, text, start, line, col} (line and col 1-based).
 * Every character belongs to exactly one token; a character no terminal matches is a
 * one-character token of kind "bad".
 */
export function tokenize(source) {
  const tokens = [];
  let pos = 0;
  let line = 1;
  let col = 1;
  while (pos < source.length) {
    let kind = "bad";
    let text = source[pos];
    for (const [k, re] of TERMINALS) {
      re.lastIndex = pos;
      const m = re.exec(source);
      if (m && m[0].length > 0) {
        kind = k;
        text = m[0];
        break;
      }
    }
    tokens.push({ kind, text, start: pos, line, col });
    pos += text.length;
    if (kind === "newline") {
      line += 1;
      col = 1;
    } else {
      col += text.length;
    }
  }
  return tokens;
}

/**
 * The role of each name token, as highlighting shows it: "keyword" (and/or/not),
 * "operator" (a known operator called), "unknown-operator" (a capitalised call the table
 * lacks), "symbol" (Count, SimpleGaussian), "video", "column" (a predicate column),
 * "param" (a keyword argument's name), "target" (a dataframe a statement defines),
 * "name" (any other dataframe name). Other tokens keep their kind.
 */
export function classify(tokens, vocab) {
  const operators = new Set(Object.keys(vocab.operators));
  const keywords = new Set(vocab.keywords);
  const symbols = new Set(vocab.symbols.map((s) => s.toLowerCase()));
  const columns = new Set(vocab.columns);
  const roles = [];
  // Indices of the meaningful tokens (no whitespace or comments) to look around a name.
  const solid = [];
  tokens.forEach((t, i) => {
    if (t.kind !== "ws" && t.kind !== "comment") solid.push(i);
  });
  const next = new Map();
  const prev = new Map();
  solid.forEach((ti, k) => {
    next.set(ti, k + 1 < solid.length ? tokens[solid[k + 1]] : null);
    prev.set(ti, k > 0 ? tokens[solid[k - 1]] : null);
  });
  let depth = 0;
  let beforeEqual = true; // on a line, the names before the statement's "=" are targets
  tokens.forEach((t, i) => {
    let role = t.kind;
    if (t.kind === "newline") {
      depth = 0;
      beforeEqual = true;
    } else if (t.kind === "punct" && t.text === "(") {
      depth += 1;
    } else if (t.kind === "punct" && t.text === ")") {
      depth = Math.max(0, depth - 1);
    } else if (t.kind === "equal" && depth === 0) {
      beforeEqual = false;
    } else if (t.kind === "name") {
      const after = next.get(i);
      const called = after !== null && after.kind === "punct" && after.text === "(";
      if (keywords.has(t.text)) role = "keyword";
      else if (called) role = operators.has(t.text) ? "operator" : "unknown-operator";
      else if (depth === 0 && beforeEqual) role = "target";
      else if (depth > 0 && after !== null && after.kind === "equal") role = "param";
      else if (t.text === "Video") role = "video";
      else if (symbols.has(t.text.toLowerCase())) role = "symbol";
      else if (columns.has(t.text)) role = "column";
      else role = "name";
    }
    roles.push(role);
  });
  return roles;
}

const ESCAPES = { "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;" };

/** `text` with the HTML special characters escaped. */
export function escapeHtml(text) {
  return text.replace(/[&<>"']/g, (c) => ESCAPES[c]);
}

/**
 * The program as HTML: one <span class="tok-ROLE"> per token, and, when `error` is
 * {line, col}, the token covering that position (or a marker at the end of the line)
 * wrapped in <mark class="dsl-error">. A trailing newline gets a space after it so that
 * the highlighted block is as tall as the textarea.
 */
export function highlight(source, vocab, error = null) {
  const tokens = tokenize(source);
  const roles = classify(tokens, vocab);
  let marked = false;
  const parts = [];
  tokens.forEach((t, i) => {
    const span =
      t.kind === "newline" || t.kind === "ws"
        ? escapeHtml(t.text)
        : `<span class="tok-${roles[i]}">${escapeHtml(t.text)}</span>`;
    const hit =
      error !== null &&
      !marked &&
      t.line === error.line &&
      (t.kind === "newline"
        ? error.col >= t.col
        : error.col >= t.col && error.col < t.col + t.text.length);
    if (hit) {
      marked = true;
      parts.push(
        t.kind === "newline"
          ? `<mark class="dsl-error dsl-error-eol"> </mark>${t.text}`
          : `<mark class="dsl-error">${span}</mark>`,
      );
    } else {
      parts.push(span);
    }
  });
  if (error !== null && !marked) parts.push('<mark class="dsl-error dsl-error-eol"> </mark>');
  if (source.endsWith("\n") || source === "") parts.push(" ");
  return parts.join("");
}

/**
 * The operator call that encloses position `offset` of `source` (the innermost one whose
 * "(" comes before it on its line), as {name, argIndex}, or null outside any call.
 */
export function callAt(source, offset) {
  const tokens = tokenize(source.slice(0, offset));
  const stack = [];
  let lastName = null;
  for (const t of tokens) {
    if (t.kind === "newline") {
      stack.length = 0;
    } else if (t.kind === "punct" && t.text === "(") {
      stack.push({ name: lastName, argIndex: 0 });
    } else if (t.kind === "punct" && t.text === ")") {
      stack.pop();
    } else if (t.kind === "punct" && t.text === "," && stack.length) {
      stack[stack.length - 1].argIndex += 1;
    }
    if (t.kind !== "ws" && t.kind !== "comment") lastName = t.kind === "name" ? t.text : null;
  }
  for (let k = stack.length - 1; k >= 0; k -= 1) if (stack[k].name) return stack[k];
  return null;
}
