"""Reading the small JSON or TOML files that describe worlds and routes."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path
from typing import Any

from skyquery.errors import ParamError


def read_table_file(path: str | Path, what: str = "world") -> dict[str, Any]:
    """The top-level table of a ``.json`` or ``.toml`` file (chosen by suffix).

    ``what`` names the kind of file in error messages ("world", "route").
    """
    p = Path(path)
    try:
        raw = p.read_bytes()
    except FileNotFoundError as e:
        raise ParamError(f"expected a {what} file at {p}, found none") from e
    except IsADirectoryError as e:
        raise ParamError(f"expected a {what} file at {p}, got a folder") from e
    except OSError as e:
        raise ParamError(f"expected a readable {what} file at {p}, got: {e.strerror}") from e
    if p.suffix.lower() == ".toml":
        try:
            d: Any = tomllib.loads(raw.decode("utf-8"))
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
            raise ParamError(f"{p}: expected TOML, found an error: {e}") from e
    else:
        try:
            d = json.loads(raw.decode("utf-8"))
        except json.JSONDecodeError as e:
            raise ParamError(f"{p}: expected JSON, found an error at line {e.lineno}") from e
        except UnicodeDecodeError as e:
            raise ParamError(f"{p}: expected UTF-8 JSON, found undecodable bytes") from e
    if not isinstance(d, dict):
        raise ParamError(f"{p}: expected a JSON object or TOML table, found {type(d).__name__}")
    return d
