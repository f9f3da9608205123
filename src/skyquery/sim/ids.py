"""Flight ids for simulated flights: checked when given, derived from the inputs when not.

A derived id is ``<prefix>-<10 hex digits>``, the head of a SHA-256 over everything that
makes the run what it is: the world's parameters, the route, the scenario's parameters and
the absolute output folder. So the same call into the same folder gives the same id (a
re-simulation replaces its flight, and tests can predict the id), while two runs into two
folders, or two runs with any input changed, never share one, and can join one store.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np

from skyquery.errors import ParamError

#: What a flight id (or a fleet's id prefix) may look like: it names folders and store rows.
FLIGHT_ID_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$")
#: Hex digits of the hash in a derived id (40 bits: a collision needs about 10^6 runs).
ID_HASH_DIGITS = 10


def check_flight_id(flight_id: str, what: str = "flight id") -> str:
    """Return ``flight_id`` when it is 1-64 letters, digits, ``.``, ``_`` or ``-``; else raise.

    Raises
    ------
    ParamError
        The id is empty, too long, starts with a dot or dash, or has another character.
    """
    if not isinstance(flight_id, str) or not FLIGHT_ID_RE.match(flight_id):
        raise ParamError(
            f"expected {what} of 1-64 letters, digits, '.', '_' or '-' (starting with a letter "
            f"or digit), got {flight_id!r}"
        )
    return flight_id


def derived_id(prefix: str, *inputs: object) -> str:
    """``<prefix>-<hash>``: a stable id from ``inputs`` (dataclasses, arrays, paths, numbers).

    Examples
    --------
    >>> derived_id("sim", {"seed": 1}) == derived_id("sim", {"seed": 1})
    True
    >>> derived_id("sim", {"seed": 1}) != derived_id("sim", {"seed": 2})
    True
    """
    text = json.dumps([_canonical(v) for v in inputs], sort_keys=True, separators=(",", ":"))
    return f"{prefix}-{hashlib.sha256(text.encode()).hexdigest()[:ID_HASH_DIGITS]}"


def _canonical(v: Any) -> Any:
    """A JSON-able form of ``v`` that does not depend on reprs (arrays in full, floats exact)."""
    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        return {
            "__type__": type(v).__name__,
            **{f.name: _canonical(getattr(v, f.name)) for f in dataclasses.fields(v)},
        }
    if isinstance(v, np.ndarray):
        return [_canonical(x) for x in v.tolist()]
    if isinstance(v, dict):
        return {str(k): _canonical(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_canonical(x) for x in v]
    if isinstance(v, Path):
        return str(v)
    if isinstance(v, np.generic):
        return _canonical(v.item())
    if isinstance(v, float):
        return v.hex() if math.isfinite(v) else str(v)
    if v is None or isinstance(v, bool | int | str):
        return v
    return f"{type(v).__name__}:{v!r}"
