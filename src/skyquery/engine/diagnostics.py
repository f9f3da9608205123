"""Error messages that point into a program: ``file:line:col``, the line, a caret, a hint.

The parser uses these for syntax and name errors; the planner uses the same two functions for
type, arity and unknown-operator errors, so every DSL error looks alike.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable

from skyquery.errors import ProgramError


def source_line(source_text: str, line: int) -> str:
    """Line ``line`` (1-based) of ``source_text``, without its line break; ``""`` if absent.

    Examples
    --------
    >>> source_line("a = F()\\nb = G(a)\\n", 2)
    'b = G(a)'
    """
    lines = source_text.split("\n")
    if 1 <= line <= len(lines):
        return lines[line - 1].rstrip("\r")
    return ""


def format_diagnostic(
    source_name: str,
    source_text: str,
    line: int,
    col: int,
    message: str,
    hint: str | None = None,
) -> str:
    """Render a message about ``source_name:line:col`` with the line and a caret under ``col``.

    Parameters
    ----------
    source_name
        The file name shown in front of the position.
    source_text
        The whole program text the position refers to.
    line, col
        1-based position of the fault.
    message
        One sentence: what was expected and what was found.
    hint
        An optional extra line, such as ``did you mean 'car_traj'?``.

    Returns
    -------
    str
        The same text that ``str()`` of a :class:`~skyquery.errors.ProgramError` gives.

    Examples
    --------
    >>> print(format_diagnostic("a.sky", "x = F(y\\n", 1, 8, "expected ')'", "unclosed '('"))
    a.sky:1:8: expected ')'
      x = F(y
             ^
    hint: unclosed '('
    """
    return str(
        ProgramError(
            message,
            source_name=source_name,
            line=line,
            col=col,
            source_line=source_line(source_text, line),
            hint=hint,
        )
    )


def suggest(name: str, candidates: Iterable[str], n: int = 3) -> list[str]:
    """The candidates closest to ``name`` (difflib ratio >= 0.6), best first.

    Case-insensitive equality counts as the closest match, so ``sum`` suggests ``Sum``.

    Parameters
    ----------
    name
        The name that was not found.
    candidates
        The valid names.
    n
        At most this many suggestions.

    Returns
    -------
    list of str
        Possibly empty.

    Examples
    --------
    >>> suggest("parkd", ["parked", "parking", "raw"])
    ['parked', 'parking']
    """
    pool = sorted(set(candidates))
    exact = [c for c in pool if c.lower() == name.lower() and c != name]
    close = difflib.get_close_matches(name, pool, n=n, cutoff=0.6)
    return list(dict.fromkeys([*exact, *close]))[:n]


def did_you_mean(name: str, candidates: Iterable[str]) -> str | None:
    """A hint line like ``did you mean 'car_traj'?``, or None when nothing is close.

    Examples
    --------
    >>> did_you_mean("car_trj", ["car_traj", "cars"])
    "did you mean 'car_traj'?"
    """
    found = suggest(name, candidates)
    if not found:
        return None
    quoted = [f"'{s}'" for s in found]
    body = quoted[0] if len(quoted) == 1 else ", ".join(quoted[:-1]) + " or " + quoted[-1]
    return f"did you mean {body}?"
