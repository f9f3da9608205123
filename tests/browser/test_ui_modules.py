"""The page's pure modules, run in Chromium: the DSL tokenizer and highlighter, the legend's
number format, and the heatmap's "as of" rows, each against a reference."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from _ui import ROOT, LiveServer, utc_label, value_label

PROGRAMS = sorted((ROOT / "examples" / "programs").glob("*.sky"))


@pytest.fixture(scope="module")
def page(browser: Any, server: LiveServer) -> Iterator[Any]:
    """A page on the server's origin (so the modules import), without the app running."""
    context = browser.new_context()
    p = context.new_page()
    errors: list[str] = []
    p.on("pageerror", lambda e: errors.append(str(e)))
    p.goto(server.url + "/api/health")
    yield p
    context.close()
    assert errors == []


def run(page: Any, module: str, body: str, arg: Any = None) -> Any:
    """Evaluate ``body`` (an expression over the module's exports as ``m`` and ``arg``)."""
    return page.evaluate(
        f"async (arg) => {{ const m = await import('/static/js/{module}'); return {body}; }}",
        arg,
    )


def vocabulary(page: Any) -> Any:
    return run(page, "dsl.js", "fetch('/static/dsl_vocabulary.json').then((r) => r.json())")


@pytest.mark.parametrize("program", PROGRAMS, ids=[p.name for p in PROGRAMS])
def test_tokens_cover_every_character(page: Any, program: Path) -> None:
    """Tokenizing each example program and joining the tokens gives the program back, with
    no token the grammar rejects."""
    text = program.read_text(encoding="utf-8")
    got = run(page, "dsl.js", "m.tokenize(arg).map((t) => [t.kind, t.text])", text)
    assert "".join(t for _, t in got) == text
    assert [t for k, t in got if k == "bad"] == []


def test_roles_of_the_parking_program(page: Any) -> None:
    """parking.sky's names get the roles a reader gives them: targets, operators, the video,
    strings, symbols (Count, SimpleGaussian), predicate columns, numbers, keyword arguments."""
    vocab = vocabulary(page)
    text = (ROOT / "examples" / "programs" / "parking.sky").read_text(encoding="utf-8")
    text += "\nx = ToMatrix(parked, func=CountNew) and not Oops(x)\n"
    got = run(
        page,
        "dsl.js",
        "(() => { const t = m.tokenize(arg.text); const r = m.classify(t, arg.vocab);"
        " return t.map((k, n) => [k.text, r[n]]).filter(([, r]) => r !== 'ws'); })()",
        {"text": text, "vocab": vocab},
    )
    roles: dict[str, set[str]] = {}
    for tok, role in got:
        roles.setdefault(tok, set()).add(role)
    assert roles["cars"] == {"target", "name"}
    assert roles["ObjectDetection"] == {"operator"}
    assert roles["Video"] == {"video"}
    assert roles["'car_model'"] == {"string"}
    assert roles["displacement"] == {"column"}
    assert roles["Count"] == {"symbol"} and roles["SimpleGaussian"] == {"symbol"}
    assert roles["3"] == {"number"} and roles["120"] == {"number"}
    assert roles["func"] == {"param"} and roles["CountNew"] == {"symbol"}
    assert roles["and"] == {"keyword"} and roles["not"] == {"keyword"}
    assert roles["Oops"] == {"unknown-operator"}
    assert roles["rates"] == {"target", "name"} and roles["counts"] == {"target"}


def test_highlight_marks_the_error_position(page: Any) -> None:
    """The check's line:col wraps the token there in a mark; a column past the line's end
    marks its end; HTML in the program is escaped."""
    vocab = vocabulary(page)
    src = "a = F(x)\nb = G(a, '<b>')\nc = H(b"
    marks = run(
        page,
        "dsl.js",
        "arg.errs.map((e) => { const d = document.createElement('pre');"
        " d.innerHTML = m.highlight(arg.src, arg.vocab, e);"
        " const k = d.querySelector('mark');"
        " return [k.textContent, k.classList.contains('dsl-error-eol'), d.textContent]; })",
        {"src": src, "vocab": vocab, "errs": [{"line": 2, "col": 10}, {"line": 3, "col": 8}]},
    )
    assert marks[0] == ["'<b>'", False, src]
    assert marks[1][0:2] == [" ", True] and marks[1][2] == src + " "


def test_signature_of_the_call_at_the_caret(page: Any) -> None:
    """The caret inside ToMatrix's second argument names ToMatrix; past its ')' names none."""
    src = "raw = ToMatrix(Select(t, duration > 1), Count, 64)"
    got = run(
        page,
        "dsl.js",
        "arg.at.map((k) => m.callAt(arg.src, k))",
        {"src": src, "at": [src.index("Count"), src.index("duration"), len(src)]},
    )
    assert got == [{"name": "ToMatrix", "argIndex": 1}, {"name": "Select", "argIndex": 1}, None]


def test_number_and_time_labels_match_the_tests_reference(page: Any) -> None:
    """formatValue and utcTime write what _ui.value_label and _ui.utc_label expect."""
    values = [0, 2, 3.0, 0.5, 120.4, 99.99, -2.25, 0.0123, 1234.5, 0.001, 1e9]
    times = [0.0, 1715695201.1, 1715695205.99]
    got = run(page, "format.js", "[arg.v.map(m.formatValue), arg.t.map(m.utcTime)]",
              {"v": values, "t": times})  # fmt: skip
    assert got == [[value_label(v) for v in values], [utc_label(t) for t in times]]
    assert got[0][:6] == ["0", "2", "3", "0.5", "120", "100"]
    assert got[1][1] == "2024-05-14 14:00:01 UTC"


def test_matrix_as_of_time_matches_numpy(page: Any) -> None:
    """The heatmap's "as of t" (each cell's latest row at or before t) agrees with NumPy on a
    matrix whose cells were seen at different times; the scale spans all rows."""
    rows = [(0, 0, 10.0, 1.0), (0, 0, 20.0, 5.0), (0, 1, 15.0, 2.0), (1, 1, 30.0, 0.0)]
    probe = [9.0, 10.0, 16.0, 25.0, 30.0]
    got = run(
        page,
        "matrix.js",
        "(() => { const f = new m.MatrixFrames(arg.rows.map(([i, j, t, value]) =>"
        " ({ properties: { i, j, t, value } })));"
        " return { times: f.times, min: f.scale.min, max: f.scale.max,"
        " at: arg.probe.map((t) => f.asOf(t).map((x) => [x.properties.i, x.properties.j,"
        " x.properties.value])) }; })()",
        {"rows": rows, "probe": probe},
    )
    arr = np.array(rows)
    want = []
    for t in probe:
        cells = []
        for i, j in sorted({(r[0], r[1]) for r in rows}):
            seen = arr[(arr[:, 0] == i) & (arr[:, 1] == j) & (arr[:, 2] <= t)]
            if len(seen):
                cells.append([i, j, seen[np.argmax(seen[:, 2]), 3]])
        want.append(cells)
    got["at"] = [sorted(c) for c in got["at"]]
    assert got == {"times": [10, 15, 20, 30], "min": 0, "max": 5, "at": want}
