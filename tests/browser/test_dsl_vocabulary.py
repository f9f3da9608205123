"""The highlighter's vocabulary file agrees with the grammar and the operator registry."""

from __future__ import annotations

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _dsl_vocabulary import VOCAB_FILE, keywords, render


def test_vocabulary_file_matches_registry() -> None:
    """dsl_vocabulary.json is what the grammar and the registry give (rewrite it if not)."""
    assert VOCAB_FILE.read_text(encoding="utf-8") == render(), (
        "the UI's DSL vocabulary is stale: "
        "run .venv/bin/python tests/browser/_dsl_vocabulary.py --write"
    )


def test_vocabulary_names_the_paper_words() -> None:
    """The grammar's keywords are and/or/not; ToMatrix, Count and SimpleGaussian are listed."""
    vocab = json.loads(VOCAB_FILE.read_text(encoding="utf-8"))
    assert sorted(keywords()) == ["and", "not", "or"]
    assert vocab["operators"]["ToMatrix"]["signature"] == (
        "ToMatrix(Sequences, func, cell=None) -> Matrix"
    )
    assert {"Count", "Sum", "Priority", "SimpleGaussian"} <= set(vocab["symbols"])
    assert vocab["columns"] == ["displacement", "duration", "length"]
