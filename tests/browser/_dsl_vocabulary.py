"""The DSL vocabulary the web UI's highlighter reads, built from the grammar and the registry.

``src/skyquery/server/static/dsl_vocabulary.json`` is this file's output, kept beside the UI
so that the page highlights without a round trip; ``test_dsl_vocabulary.py`` checks that the
two agree. After adding an operator or a table row, rewrite it with::

    .venv/bin/python tests/browser/_dsl_vocabulary.py --write
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

from lark import Lark

ROOT = Path(__file__).resolve().parents[2]
GRAMMAR = ROOT / "src" / "skyquery" / "engine" / "grammar.lark"
VOCAB_FILE = ROOT / "src" / "skyquery" / "server" / "static" / "dsl_vocabulary.json"


def keywords() -> list[str]:
    """The grammar's word terminals (``or``, ``and``, ``not``), in the grammar's order."""
    parser = Lark(GRAMMAR.read_text(encoding="utf-8"), parser="lalr")
    return [
        t.pattern.value
        for t in parser.terminals
        if t.pattern.type == "str" and t.pattern.value.isalpha()
    ]


def vocabulary() -> dict[str, Any]:
    """Keywords, operators (signature and one-line doc), symbols and predicate columns."""
    from skyquery.engine.operators import operators

    ops: dict[str, dict[str, str]] = {}
    symbols: set[str] = set()
    columns: set[str] = set()
    for name, op in sorted(operators().items()):
        doc = (op.__doc__ or "").strip().splitlines()[0]
        ops[name] = {"signature": op.signature(), "doc": doc}
        for slot in op.param_fields():
            if slot.spec.table is not None:
                symbols.update(slot.spec.table.entries)
            columns.update(slot.spec.columns or ())
    return {
        "keywords": keywords(),
        "operators": ops,
        "symbols": sorted(symbols),
        "columns": sorted(columns),
    }


def render() -> str:
    """The vocabulary file's text."""
    return json.dumps(vocabulary(), indent=1, sort_keys=True) + "\n"


if __name__ == "__main__":
    if sys.argv[1:] != ["--write"]:
        sys.exit("usage: python tests/browser/_dsl_vocabulary.py --write")
    VOCAB_FILE.write_text(render(), encoding="utf-8")
    print(f"wrote {VOCAB_FILE}")
