"""A project: several programs parsed in order, with every name use resolved.

A program may use a dataframe that an earlier program of the same project defines (the
pedestrian program uses ``car_traj`` from the parking program). A name may be assigned again;
each use refers to the latest definition before it, and the right-hand side of a statement is
resolved before its targets take effect, so ``stopped = Select(stopped, ...)`` refers to the
previous ``stopped``.

Each :class:`~skyquery.engine.ast.Name` gets one of four kinds:

``dataframe``
    a lowercase name that an earlier statement defines (``definition`` says which);
``builtin``
    ``Video``, the region's video stream;
``symbol``
    any other capitalised name (an aggregator such as ``Count``, a forecasting model such as
    ``SimpleGaussian``); the planner's signature table checks it;
``column``
    a lowercase name that no statement defines, used inside a comparison or ``and``/``or``/``not``
    within a call argument (``displacement`` in ``Select(t, displacement < 3)``); the planner
    checks it against the operator's columns.

Any other lowercase name is undefined: a :class:`~skyquery.errors.ProgramNameError`.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Literal

from skyquery.engine import ast
from skyquery.engine.diagnostics import did_you_mean, source_line
from skyquery.engine.parse import parse_program
from skyquery.errors import NotFoundError, ProgramNameError, ProgramSyntaxError

#: Names that every program can use without defining them.
BUILTINS: Mapping[str, str] = MappingProxyType({"Video": "the region's video stream"})

NameKind = Literal["dataframe", "builtin", "symbol", "column"]


@dataclass(frozen=True)
class Definition:
    """Where a dataframe is defined: program index, statement index, target index."""

    program: int
    statement: int
    target: int


@dataclass(frozen=True)
class NameUse:
    """One :class:`~skyquery.engine.ast.Name` in a project and what it refers to."""

    program: int
    statement: int
    name: str
    span: ast.Span
    kind: NameKind
    definition: Definition | None = None


@dataclass(frozen=True)
class Project:
    """Programs in project order, their source texts, and every resolved name use.

    Examples
    --------
    >>> p = parse_project([("a.sky", "x = F(Video)"), ("b.sky", "y = G(x)")])
    >>> p.uses[-1].definition
    Definition(program=0, statement=0, target=0)
    """

    programs: tuple[ast.Program, ...]
    sources: tuple[str, ...]
    uses: tuple[NameUse, ...]

    @property
    def n_statements(self) -> int:
        """Statements over all programs."""
        return sum(len(p.statements) for p in self.programs)

    def statement(self, definition: Definition) -> ast.Assign:
        """The statement that ``definition`` points at."""
        return self.programs[definition.program].statements[definition.statement]

    def definitions(self) -> dict[str, Definition]:
        """The final definition of every dataframe name, in order of first definition."""
        out: dict[str, Definition] = {}
        for pi, prog in enumerate(self.programs):
            for si, stmt in enumerate(prog.statements):
                for ti, target in enumerate(stmt.targets):
                    out[target] = Definition(pi, si, ti)
        return out


def redefinitions(project: Project) -> list[str]:
    """One ``file:line:col: ...`` line per name that a statement defines again.

    Re-binding is allowed (``stopped = Select(stopped, ...)``), but it is easy to do by
    mistake, so ``skyquery check`` and ``run`` print these as warnings.

    Examples
    --------
    >>> p = parse_project([("a.sky", "x = F(Video)\nx = G(x)\n")])
    >>> redefinitions(p)
    ["a.sky:2:1: 'x' is defined again (first at a.sky:1:1); later uses see this one"]
    """
    first: dict[str, str] = {}
    out: list[str] = []
    for prog in project.programs:
        for stmt in prog.statements:
            spans = stmt.target_spans or tuple(stmt.span for _ in stmt.targets)
            for target, span in zip(stmt.targets, spans, strict=True):
                here = f"{prog.source_name}:{span.line}:{span.col}"
                if target in first:
                    out.append(
                        f"{here}: '{target}' is defined again (first at {first[target]}); "
                        "later uses see this one"
                    )
                else:
                    first[target] = here
    return out


def parse_project(sources: Iterable[tuple[str, str]]) -> Project:
    """Parse ``(source_name, text)`` pairs in order and resolve names across them.

    Parameters
    ----------
    sources
        The programs, in project order.

    Returns
    -------
    Project

    Raises
    ------
    ProgramSyntaxError
        A program does not follow the grammar.
    ProgramNameError
        A name is used before any statement defines it.
    """
    pairs = list(sources)
    programs = tuple(parse_program(text, name) for name, text in pairs)
    texts = tuple(text for _, text in pairs)
    return Project(programs, texts, _resolve(programs, texts))


def load_project(paths: Iterable[str | Path]) -> Project:
    """Read program files (UTF-8) in order and parse them as one project.

    Raises
    ------
    NotFoundError
        A file does not exist or cannot be read.
    ProgramSyntaxError
        A file is not UTF-8 text, or does not follow the grammar.
    ProgramNameError
        A name is used before any statement defines it.
    """
    pairs: list[tuple[str, str]] = []
    for path in map(Path, paths):
        if path.is_dir():
            raise NotFoundError(f"expected a program file (.sky), got the folder {path}")
        if not path.exists():
            raise NotFoundError(
                f"expected a program file (.sky), got {path} (missing: no such file)"
            )
        try:
            data = path.read_bytes()
        except OSError as e:
            raise NotFoundError(
                f"expected a readable program file, found {path} ({e.strerror})"
            ) from None
        try:
            text = data.decode("utf-8")
        except UnicodeDecodeError as e:
            line = data[: e.start].count(b"\n") + 1
            raise ProgramSyntaxError(
                f"expected UTF-8 text, found byte 0x{data[e.start]:02x}",
                source_name=str(path),
                line=line,
                col=e.start - (data.rfind(b"\n", 0, e.start) + 1) + 1,
            ) from None
        pairs.append((str(path), text))
    return parse_project(pairs)


def _resolve(programs: tuple[ast.Program, ...], texts: tuple[str, ...]) -> tuple[NameUse, ...]:
    visible: dict[str, Definition] = {}
    uses: list[NameUse] = []
    for pi, prog in enumerate(programs):
        for si, stmt in enumerate(prog.statements):
            for name, in_pred in _names(stmt.value, in_arg=False, in_pred=False):
                uses.append(_classify(name, in_pred, pi, si, visible, programs, texts))
            for ti, target in enumerate(stmt.targets):
                visible[target] = Definition(pi, si, ti)
    return tuple(uses)


def _names(node: ast.Expr, *, in_arg: bool, in_pred: bool) -> Iterable[tuple[ast.Name, bool]]:
    """Every Name under ``node`` in source order, with whether it sits in a predicate."""
    if isinstance(node, ast.Name):
        yield node, in_pred
    elif isinstance(node, ast.Call):
        # A call argument starts a fresh context: `Thin(x) > 0` inside an argument is a
        # comparison, but `x` is Thin's operand, not a column.
        for arg in (*node.args, *(v for _, v in node.kwargs)):
            yield from _names(arg, in_arg=True, in_pred=False)
    else:
        logical = isinstance(node, ast.Compare | ast.BoolOp) or (
            isinstance(node, ast.Unary) and node.op == "not"
        )
        for child in ast.children(node):
            yield from _names(child, in_arg=in_arg, in_pred=in_pred or (in_arg and logical))


def _classify(
    name: ast.Name,
    in_pred: bool,
    pi: int,
    si: int,
    visible: dict[str, Definition],
    programs: tuple[ast.Program, ...],
    texts: tuple[str, ...],
) -> NameUse:
    n = name.id
    if n in visible:
        return NameUse(pi, si, n, name.span, "dataframe", visible[n])
    if n in BUILTINS:
        return NameUse(pi, si, n, name.span, "builtin")
    if n[0].isupper():
        return NameUse(pi, si, n, name.span, "symbol")
    if in_pred:
        return NameUse(pi, si, n, name.span, "column")
    later = _first_definition_after(n, pi, si, programs)
    if later is not None:
        lp, ls = later
        where = programs[lp].statements[ls].span
        hint: str | None = (
            f"'{n}' is defined later, at {programs[lp].source_name}:{where.line}:{where.col}; "
            "define it before this use"
        )
    else:
        hint = did_you_mean(n, [*visible, *BUILTINS])
    raise ProgramNameError(
        f"expected a dataframe defined earlier in the project, found undefined name '{n}'",
        source_name=programs[pi].source_name,
        line=name.span.line,
        col=name.span.col,
        source_line=source_line(texts[pi], name.span.line),
        hint=hint,
    )


def _first_definition_after(
    name: str, pi: int, si: int, programs: tuple[ast.Program, ...]
) -> tuple[int, int] | None:
    for p in range(pi, len(programs)):
        first = si if p == pi else 0
        for s in range(first, len(programs[p].statements)):
            if name in programs[p].statements[s].targets:
                return p, s
    return None
