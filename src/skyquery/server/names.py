"""Safe names: the only user input the server ever turns into a path.

A program, dataframe, flight, drone, layer or region name in a URL or a field must match
:data:`NAME_RE` and may not contain ``..``; :func:`child` joins checked names under one of
the server's folders and checks again that the result stays below it. ``../../etc/passwd``
in any parameter is refused with 422 before any file is touched.
"""

from __future__ import annotations

import re
from pathlib import Path

from skyquery.server.errors import BadNameError

#: What a name may look like: letters, digits, ``_ . -``, at most 128, not starting with a dot.
NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,127}$")


def check_name(value: str, what: str) -> str:
    """``value`` when it is a safe name, else a :class:`BadNameError` (422) naming ``what``.

    Examples
    --------
    >>> check_name("parking", "program")
    'parking'
    """
    if not NAME_RE.match(value) or ".." in value:
        shown = value if len(value) <= 60 else value[:57] + "..."
        raise BadNameError(
            f"expected a {what} name of letters, digits, '_', '.' and '-' (no '..', at most "
            f"128, not starting with '.' or '-'), got {shown!r}"
        )
    return value


def child(root: Path, *names: str) -> Path:
    """``root / name / ...`` for checked names, guaranteed to lie below ``root``."""
    p = root.joinpath(*names).resolve()
    base = root.resolve()
    if p != base and base not in p.parents:
        raise BadNameError(f"expected a path below {base.name}/, got one outside it")
    return p
