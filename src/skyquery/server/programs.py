"""Programs the server keeps (``programs/<name>.sky``) and checking a program's source.

A program is saved even when it does not check (an editor saves drafts); every answer about
it carries the result of :func:`check_source`, the engine's own check (``skyquery check
--store``): syntax, names, types, operator arguments, and the detection models against the
store. DSL errors come back as data with their line and column, never as HTTP errors.
"""

from __future__ import annotations

import os
import time
import uuid
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from skyquery.engine.context import AliasedDetections
from skyquery.engine.dataframes import Detections
from skyquery.engine.plan import Plan, plan_project
from skyquery.engine.project import Project, parse_project
from skyquery.engine.runner import MODEL_HINT, kinds
from skyquery.errors import NotFoundError, ProgramError
from skyquery.pipeline.context import StoreDetections
from skyquery.server.names import check_name, child
from skyquery.store.catalog import Catalog

#: A program file's suffix.
SUFFIX = ".sky"
#: The longest program source accepted, in characters.
MAX_SOURCE_CHARS = 200_000


@dataclass(frozen=True)
class Program:
    """A saved program: its name, source and when it was last saved."""

    name: str
    source: str
    updated_t: float
    path: Path


class ProgramStore:
    """The programs under one folder, one ``<name>.sky`` file each."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        folder.mkdir(parents=True, exist_ok=True)

    def path(self, name: str) -> Path:
        """The file of program ``name`` (a checked name)."""
        return child(self.folder, check_name(name, "program") + SUFFIX)

    def list(self) -> list[Program]:
        """Every saved program, by name."""
        out = []
        for p in sorted(self.folder.glob(f"*{SUFFIX}")):
            name = p.name[: -len(SUFFIX)]
            if not name.startswith("."):
                out.append(self.get(name))
        return out

    def get(self, name: str) -> Program:
        """Program ``name``; NotFoundError when it is not saved."""
        p = self.path(name)
        try:
            text = p.read_text(encoding="utf-8")
            mtime = p.stat().st_mtime
        except FileNotFoundError:
            raise NotFoundError(f"expected a program {name!r}, found none") from None
        return Program(name, text, mtime, p)

    def save(self, name: str, source: str) -> tuple[Program, bool]:
        """Write program ``name`` atomically; returns it and whether it is new."""
        p = self.path(name)
        created = not p.exists()
        tmp = p.with_name(f".{p.name}.{uuid.uuid4().hex[:8]}.tmp")
        try:
            tmp.write_text(source, encoding="utf-8")
            os.replace(tmp, p)
        finally:
            tmp.unlink(missing_ok=True)
        return Program(name, source, time.time(), p), created

    def delete(self, name: str) -> None:
        """Remove program ``name``; NotFoundError when it is not saved."""
        p = self.path(name)
        try:
            p.unlink()
        except FileNotFoundError:
            raise NotFoundError(f"expected a program {name!r}, found none") from None


@dataclass(frozen=True)
class _KnownModels:
    """A detection source that only names its models: a check reads no rows."""

    names: tuple[str, ...]

    def models(self) -> Collection[str]:
        return self.names

    def detections(self, model: str, flight_ids: Sequence[str]) -> Detections:
        raise NotFoundError(f"expected no detection reads while checking, got one of {model!r}")


def plan_source(
    catalog: Catalog,
    source: str,
    source_name: str,
    models: Mapping[str, str] | None = None,
    known_models: Collection[str] | None = None,
) -> tuple[Project, Plan]:
    """Parse and plan one program against the store's models (raises ProgramError).

    ``known_models`` is the store's model list when the caller has it at hand (cached);
    else the store is asked.
    """
    project = parse_project([(source_name, source)])
    base = StoreDetections(catalog) if known_models is None else _KnownModels(tuple(known_models))
    detections = AliasedDetections(base, dict(models or {}))
    plan = plan_project(project, models=detections.models(), model_hint=MODEL_HINT)
    return project, plan


def error_json(e: ProgramError) -> dict[str, Any]:
    """A DSL error as the API shows it: message, line, col, the line, the hint, the text."""
    return {
        "message": e.message,
        "line": e.line,
        "col": e.col,
        "source_line": e.source_line.rstrip("\r\n"),
        "hint": e.hint,
        "text": str(e),
    }


def check_source(
    catalog: Catalog,
    source: str,
    name: str,
    models: Mapping[str, str] | None = None,
    known_models: Collection[str] | None = None,
) -> dict[str, Any]:
    """The ``Check`` object of ``docs/api.md`` for ``source`` (named ``name`` in messages)."""
    try:
        project, plan = plan_source(catalog, source, f"{name}{SUFFIX}", models, known_models)
    except ProgramError as e:
        return {"ok": True, "valid": False, "statements": 0, "dataframes": [],
                "errors": [error_json(e)]}  # fmt: skip
    frames = [{"name": k, "type": v.__name__} for k, v in kinds(plan).items()]
    return {"ok": True, "valid": True, "statements": project.n_statements,
            "dataframes": frames, "errors": []}  # fmt: skip


def program_json(p: Program, check: dict[str, Any]) -> dict[str, Any]:
    """``Program`` in ``docs/api.md``."""
    return {"name": p.name, "source": p.source, "updated_t": p.updated_t, "check": check}
