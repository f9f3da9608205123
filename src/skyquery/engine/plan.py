"""The planner: type-check a whole project and build its operator DAG, before any data.

For every call it looks the operator up in the registry, normalises positional and keyword
arguments against the declared signature (``ToMatrix(x, Count, 64)`` is
``ToMatrix(x, func=Count, cell=64)``), checks each operand's dataframe type and each
parameter's kind (number, string, registered model, aggregator or model name from a table,
predicate over known columns), fills in the project's default cell size, and turns matrix
expressions (``roads * (1 - crosswalks)``) into ``Arithmetic`` nodes. Identical calls become
one node (common sub-expressions are shared), across the programs of a project.

Every fault is a :class:`~skyquery.errors.ProgramError` with ``file:line:col``, the line, a
caret and, for near-miss names, a suggestion:

* :class:`~skyquery.errors.ProgramNameError`: unknown operator, aggregator, model name,
  forecasting model or predicate column;
* :class:`~skyquery.errors.ProgramTypeError`: wrong operand type, wrong number of arguments
  or targets, a bad parameter value, matrices on different grids;
* :class:`~skyquery.errors.ProgramFileError`: an ``Import`` file that does not exist (only
  when ``check_files`` is on).

An ``Import`` path that is not absolute is looked up in the program's folder, then in each
of the ``search_dirs`` given to :func:`plan_project` (the flights' ``layers/`` folders, the
store's layers of the region), the first folder that has it winning.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any, NoReturn

from skyquery.engine import ast
from skyquery.engine.dataframes import Matrix
from skyquery.engine.diagnostics import did_you_mean, source_line
from skyquery.engine.format import format_expr
from skyquery.engine.operators import operators
from skyquery.engine.ops.detection import GROUNDTRUTH
from skyquery.engine.project import Project
from skyquery.engine.registry import TYPE_NAMES, Operator, Slot, Video
from skyquery.engine.tables import FLIPPED, Comparison, Logical, Negation, Predicate
from skyquery.errors import (
    ParamError,
    ProgramError,
    ProgramFileError,
    ProgramNameError,
    ProgramTypeError,
)


@dataclass(frozen=True)
class PlanParams:
    """Project-wide settings of the planner.

    Parameters
    ----------
    default_cell_m : float
        The grid cell side, in metres, of a ``ToMatrix``, ``Import`` or ``ConstRates`` that
        gives none.
    """

    default_cell_m: float = 5.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.default_cell_m) and self.default_cell_m >= MIN_CELL_M):
            raise ParamError(
                f"expected a default cell of at least {MIN_CELL_M} m (a finite number), "
                f"got {self.default_cell_m!r}"
            )


#: The smallest grid cell a program may ask for, in metres: below a decimetre no detector
#: resolves anything, and a city-sized grid of such cells does not fit in memory.
MIN_CELL_M = 0.1


@dataclass(frozen=True)
class SearchDir:
    """A folder where relative ``Import`` paths are looked up, and how to name it to a user."""

    path: Path
    what: str


@dataclass(frozen=True)
class FrameType:
    """The static type of a dataframe: its kind, and for a matrix its cell and time axis."""

    kind: type
    cell_m: float | None = None
    static: bool = False

    def __str__(self) -> str:
        return TYPE_NAMES.get(self.kind, self.kind.__name__)


@dataclass(frozen=True)
class Ref:
    """Output ``port`` of node ``node``; ``node == -1`` is ``Video``."""

    node: int
    port: int = 0


#: The reference that stands for ``Video``.
VIDEO = Ref(-1)


@dataclass(frozen=True)
class Node:
    """One operator application in the DAG.

    Attributes
    ----------
    id : int
        Position in :attr:`Plan.nodes` (inputs always come earlier).
    op : str
        The registered operator name.
    params : dataclass
        The operator's ``*Params`` instance.
    inputs : tuple of Ref
        The operand dataframes.
    types : tuple of FrameType
        The result types (one per port).
    key : str
        A digest of ``op``, ``params`` and the inputs' keys: stable across runs, so that
        operator state persisted under it is found again.
    label : str
        The DSL text of the expression that first made this node.
    """

    id: int
    op: str
    params: Any
    inputs: tuple[Ref, ...]
    types: tuple[FrameType, ...]
    key: str
    label: str


@dataclass(frozen=True)
class Plan:
    """A type-checked project: the DAG and the node behind every dataframe name."""

    nodes: tuple[Node, ...]
    names: Mapping[str, Ref]
    project: Project
    params: PlanParams

    def type_of(self, ref: Ref) -> FrameType:
        """The type of a reference."""
        return FrameType(Video) if ref.node < 0 else self.nodes[ref.node].types[ref.port]

    def describe(self) -> str:
        """One line per node and per name: a stable text form for golden files."""
        lines = []
        for n in self.nodes:
            ins = ", ".join("Video" if r.node < 0 else f"#{r.node}.{r.port}" for r in n.inputs)
            fields = {f.name: getattr(n.params, f.name) for f in dataclasses.fields(n.params)}
            fields.pop("base_dir", None)
            ps = ", ".join(f"{k}={_show(v)}" for k, v in fields.items())
            outs = ", ".join(_type_text(t) for t in n.types)
            lines.append(f"#{n.id} {n.op}({ins}{'; ' if ins and ps else ''}{ps}) -> {outs}")
        for name, ref in self.names.items():
            lines.append(f"{name} = #{ref.node}.{ref.port}")
        return "\n".join(lines) + "\n"


def _show(v: Any) -> str:
    if isinstance(v, Comparison | Logical | Negation):
        from skyquery.engine.tables import format_predicate

        return format_predicate(v)
    if isinstance(v, float) and v.is_integer():
        return str(int(v))
    return repr(v)


def _type_text(t: FrameType) -> str:
    if t.kind is Matrix:
        return f"Matrix[{_show(t.cell_m)} m{', static' if t.static else ''}]"
    return str(t)


def plan_project(
    project: Project,
    params: PlanParams | None = None,
    *,
    models: Collection[str] | None = None,
    check_files: bool = False,
    search_dirs: Sequence[SearchDir] = (),
    model_hint: str | None = None,
) -> Plan:
    """Type-check ``project`` and build its DAG.

    Parameters
    ----------
    project
        From :func:`~skyquery.engine.project.load_project` or ``parse_project``.
    params
        Project settings (the default cell size).
    models
        The registered detection model names; ``'groundtruth'`` is always known. None skips
        the model check (no store to ask).
    check_files
        Check that every ``Import`` file exists (relative paths are relative to the
        program's folder, then to each of ``search_dirs``).
    search_dirs
        More folders for relative ``Import`` paths, in order, after the program's folder.
    model_hint
        The hint of an unregistered-model error, with ``{model}`` for the model's name
        (``skyquery run`` names its ``--model`` option); default: the nearest names.

    Returns
    -------
    Plan

    Raises
    ------
    ProgramNameError, ProgramTypeError, ProgramFileError
        The first fault, located in its program.

    Examples
    --------
    >>> from skyquery.engine import parse_project
    >>> p = parse_project([("a.sky", "t = ObjectTracking(ObjectDetection(Video, 'm'))")])
    >>> [n.op for n in plan_project(p).nodes]
    ['ObjectDetection', 'ObjectTracking']
    """
    planner = _Planner(project, params or PlanParams(), models, check_files)
    planner.search_dirs = tuple(search_dirs)
    planner.model_hint = model_hint
    return planner.run()


@dataclass
class _Value:
    """What an expression evaluates to: a dataframe reference, or a number."""

    ref: Ref | None
    type: FrameType | None
    number: float | None = None


class _Planner:
    def __init__(
        self,
        project: Project,
        params: PlanParams,
        models: Collection[str] | None,
        check_files: bool,
    ) -> None:
        self.project = project
        self.params = params
        self.models = None if models is None else {*models, GROUNDTRUTH}
        self.check_files = check_files
        self.nodes: list[Node] = []
        self.by_key: dict[tuple[Any, ...], int] = {}
        self.env: dict[str, Ref] = {}
        self.pi = 0
        self.search_dirs: tuple[SearchDir, ...] = ()
        self.model_hint: str | None = None

    # ---------------------------------------------------------------- errors

    def fail(
        self, cls: type[ProgramError], message: str, span: ast.Span, hint: str | None = None
    ) -> NoReturn:
        prog = self.project.programs[self.pi]
        raise cls(
            message,
            source_name=prog.source_name,
            line=span.line,
            col=span.col,
            source_line=source_line(self.project.sources[self.pi], span.line),
            hint=hint,
        )

    # ------------------------------------------------------------------ walk

    def run(self) -> Plan:
        for pi, prog in enumerate(self.project.programs):
            self.pi = pi
            for stmt in prog.statements:
                self.statement(stmt)
        return Plan(tuple(self.nodes), MappingProxyType(dict(self.env)), self.project, self.params)

    def statement(self, stmt: ast.Assign) -> None:
        value = stmt.value
        if isinstance(value, ast.Call):
            refs = self.call(value)
        else:
            v = self.expr(value)
            if v.ref is None:
                self.fail(
                    ProgramTypeError,
                    f"expected a dataframe expression, got the number {format_expr(value)}",
                    value.span,
                )
            refs = (v.ref,)
        if len(refs) != len(stmt.targets):
            what = value.func if isinstance(value, ast.Call) else "this expression"
            span = stmt.target_spans[0] if stmt.target_spans else stmt.span
            self.fail(
                ProgramTypeError,
                f"expected {len(refs)} target{'s' * (len(refs) != 1)} for the "
                f"{len(refs)} result{'s' * (len(refs) != 1)} of {what}, "
                f"got {len(stmt.targets)}",
                span,
            )
        for target, ref in zip(stmt.targets, refs, strict=True):
            self.env[target] = ref

    def expr(self, e: ast.Expr) -> _Value:
        if isinstance(e, ast.Name):
            if e.id in self.env and e.id[0].islower():
                ref = self.env[e.id]
                return _Value(ref, self.type_of(ref))
            if e.id == "Video":
                return _Value(VIDEO, FrameType(Video))
            self.fail(
                ProgramTypeError,
                f"expected a dataframe, got the name '{e.id}' where no dataframe is",
                e.span,
                did_you_mean(e.id, self.env),
            )
        if isinstance(e, ast.Number):
            return _Value(None, None, float(e.value))
        if isinstance(e, ast.String):
            self.fail(ProgramTypeError, f"expected a dataframe, got the string {e.value!r}", e.span)
        if isinstance(e, ast.Call):
            refs = self.call(e)
            if len(refs) != 1:
                self.fail(
                    ProgramTypeError,
                    f"expected one result inside an expression, got {len(refs)} from {e.func} "
                    "(assign them to names first)",
                    e.span,
                )
            return _Value(refs[0], self.type_of(refs[0]))
        if isinstance(e, ast.Unary):
            inner = self.expr(e.operand)
            if e.op == "-":
                if inner.ref is None and inner.number is not None:
                    return _Value(None, None, -inner.number)
                return self.arith("-", _Value(None, None, 0.0), inner, e)
            return self.arith("==", inner, _Value(None, None, 0.0), e)
        if isinstance(e, ast.BinOp | ast.Compare):
            return self.arith(e.op, self.expr(e.left), self.expr(e.right), e)
        if isinstance(e, ast.BoolOp):
            self.fail(
                ProgramTypeError,
                f"expected '{e.op}' only inside a Select predicate, got it between dataframes",
                e.span,
            )
        self.fail(ProgramTypeError, "expected an expression", getattr(e, "span", ast.NO_SPAN))

    def type_of(self, ref: Ref) -> FrameType:
        return FrameType(Video) if ref.node < 0 else self.nodes[ref.node].types[ref.port]

    # -------------------------------------------------------------- matrices

    def arith(self, op: str, left: _Value, right: _Value, e: ast.Expr) -> _Value:
        sides = []
        for v, sub in ((left, getattr(e, "left", None)), (right, getattr(e, "right", None))):
            if v.ref is not None and v.type is not None and v.type.kind is not Matrix:
                where = sub.span if sub is not None else e.span
                self.fail(
                    ProgramTypeError,
                    f"'{op}' expects matrices or numbers, got {v.type}"
                    f"{self.origin(sub) if sub is not None else ''}",
                    where,
                )
            sides.append(v)
        if left.ref is None and right.ref is None:
            if left.number is None or right.number is None:  # pragma: no cover - by grammar
                self.fail(ProgramTypeError, "expected numbers", e.span)
            self.fail(
                ProgramTypeError,
                f"expected a matrix on at least one side of '{op}', got two numbers",
                e.span,
            )
        mats = [v for v in sides if v.ref is not None]
        cells = {v.type.cell_m for v in mats if v.type is not None}
        if len(cells) > 1:
            a, b = (_show(c) for c in sorted(c for c in cells if c is not None))
            self.fail(
                ProgramTypeError,
                f"'{op}' expects matrices on one grid, got cells of {a} m and {b} m",
                e.span,
                "give both the same cell size, e.g. Import(..., cell=64)",
            )
        from skyquery.engine.ops.arith import ArithmeticParams

        params = ArithmeticParams(op, left.number, right.number)
        static = all(v.type is not None and v.type.static for v in mats)
        out = FrameType(Matrix, mats[0].type.cell_m if mats[0].type else None, static)
        refs = tuple(v.ref for v in mats if v.ref is not None)
        ref = self.node("Arithmetic", params, refs, (out,), format_expr(e))[0]
        return _Value(ref, out)

    # ----------------------------------------------------------------- calls

    def origin(self, e: ast.Expr | None) -> str:
        if isinstance(e, ast.Name):
            return f" from '{e.id}'"
        if e is None:
            return ""
        return f" from {format_expr(e)}"

    def call(self, c: ast.Call) -> tuple[Ref, ...]:
        ops = operators()
        cls = ops.get(c.func)
        if cls is None:
            self.fail(
                ProgramNameError,
                f"expected a registered operator, got unknown operator '{c.func}'",
                c.span,
                did_you_mean(c.func, ops),
            )
        n_in = len(cls.inputs)
        fields = cls.param_fields()
        if len(c.args) > n_in + len(fields):
            extra = c.args[n_in + len(fields)]
            self.fail(
                ProgramTypeError,
                f"{c.func} takes at most {n_in + len(fields)} argument"
                f"{'s' * (n_in + len(fields) != 1)} ({cls.signature()}), got {len(c.args)}",
                extra.span,
            )
        operands = list(c.args[:n_in])
        given: dict[str, tuple[ast.Expr, ast.Span]] = {}
        for f, a in zip(fields, c.args[n_in:], strict=False):
            given[f.name] = (a, a.span)
        names = [f.name for f in fields]
        for (k, kv), kspan in zip(
            c.kwargs, c.keyword_spans or [x.span for _, x in c.kwargs], strict=False
        ):
            if k not in names:
                self.fail(
                    ProgramTypeError,
                    f"{c.func} has no argument '{k}' ({cls.signature()})",
                    kspan,
                    did_you_mean(k, names),
                )
            if k in given:
                self.fail(ProgramTypeError, f"{c.func} got argument '{k}' twice", kspan)
            given[k] = (kv, kspan)
        if len(operands) < n_in:
            want = ", ".join(TYPE_NAMES.get(t, t.__name__) for t in cls.inputs)
            self.fail(
                ProgramTypeError,
                f"{c.func} expects {n_in} operand{'s' * (n_in != 1)} ({want}), got {len(operands)}",
                c.span,
            )
        refs: list[Ref] = []
        in_types: list[FrameType] = []
        for want_t, a in zip(cls.inputs, operands, strict=True):
            v = self.expr(a)
            got = "a number" if v.ref is None else str(v.type)
            if v.type is None or v.type.kind is not want_t:
                self.fail(
                    ProgramTypeError,
                    f"{c.func} expects {TYPE_NAMES.get(want_t, want_t.__name__)}, "
                    f"got {got}{self.origin(a)}",
                    a.span,
                )
            if v.ref is not None:
                refs.append(v.ref)
                in_types.append(v.type)
        values: dict[str, Any] = {}
        for f in fields:
            if f.name in given:
                values[f.name] = self.param_value(cls, f, *given[f.name])
            elif f.required:
                self.fail(
                    ProgramTypeError,
                    f"{c.func} needs argument '{f.name}' ({cls.signature()}), got none",
                    c.span,
                )
        if "cell" in names and values.get("cell") is None:
            values["cell"] = float(self.params.default_cell_m)
        elif "cell" in names and values["cell"] < MIN_CELL_M:
            self.fail(
                ProgramTypeError,
                f"{c.func} expects a cell of at least {MIN_CELL_M} m, "
                f"got {_show(values['cell'])} m",
                given["cell"][0].span,
                "cells are metres on the ground: 5 to 64 m suit cars and pedestrians",
            )
        if c.func == "Import":
            values["base_dir"] = self.import_dir(values["path"], given["path"][1])
        try:
            params = cls.params_type(**values)
        except ParamError as err:
            self.fail(ProgramTypeError, f"{c.func}: {err}", c.span)
        out_types = self.output_types(cls, params, in_types)
        return self.node(c.func, params, tuple(refs), out_types, format_expr(c))

    def output_types(
        self, cls: type[Operator[Any]], params: Any, in_types: list[FrameType]
    ) -> tuple[FrameType, ...]:
        cell = getattr(params, "cell", None)
        mats = [t for t in in_types if t.kind is Matrix]
        if cell is None and mats:
            cell = mats[0].cell_m
        out = []
        for kind in cls.outputs():
            if kind is Matrix:
                out.append(
                    FrameType(Matrix, None if cell is None else float(cell), cls.static_output)
                )
            else:
                out.append(FrameType(kind))
        return tuple(out)

    def import_dir(self, path: str, span: ast.Span) -> str:
        """The folder an Import path resolves against: the program's, else a search dir."""
        src = Path(self.project.programs[self.pi].source_name)
        base = str(src.parent) if src.parent != Path() or src.exists() else ""
        p = Path(path)
        full = p if p.is_absolute() else (Path(base) / p if base else p)
        if full.is_file() or p.is_absolute():
            found = full.is_file()
        else:
            for d in self.search_dirs:
                if (d.path / p).is_file():
                    return str(d.path)
            found = False
        if self.check_files and not found:
            places = [f"the program's folder ({full.parent})"] if not p.is_absolute() else []
            places += [d.what for d in self.search_dirs] if not p.is_absolute() else []
            where = f"in {', '.join(places)}" if places else f"at {full}"
            names = [q.name for q in full.parent.glob("*")] if full.parent.is_dir() else []
            for d in self.search_dirs:
                names += [q.name for q in d.path.glob("*")] if d.path.is_dir() else []
            self.fail(
                ProgramFileError,
                f"expected an Import file {path!r} {where}, found it in none"
                if places
                else f"expected an Import file {where}, found no such file",
                span,
                did_you_mean(p.name, names),
            )
        return base

    def param_value(self, cls: type[Operator[Any]], f: Slot, e: ast.Expr, span: ast.Span) -> Any:
        kind = f.spec.kind
        op = cls.name
        if kind in ("number", "int"):
            num = self.literal_number(e)
            if num is None:
                self.fail(
                    ProgramTypeError,
                    f"{op} expects a number for '{f.name}', got {format_expr(e)}",
                    e.span,
                )
            if kind == "int":
                if not float(num).is_integer():
                    self.fail(
                        ProgramTypeError,
                        f"{op} expects a whole number for '{f.name}', got {format_expr(e)}",
                        e.span,
                    )
                return int(num)
            return float(num)
        if kind in ("string", "model"):
            if not isinstance(e, ast.String):
                self.fail(
                    ProgramTypeError,
                    f"{op} expects a string for '{f.name}', got {format_expr(e)}",
                    e.span,
                    f"quote it: '{format_expr(e)}'" if isinstance(e, ast.Name) else None,
                )
            if kind == "model" and self.models is not None and e.value not in self.models:
                hint = did_you_mean(e.value, self.models)
                if self.model_hint is not None:
                    fix = self.model_hint.format(model=e.value)
                    hint = fix if hint is None else f"{hint} or {fix}"
                self.fail(
                    ProgramNameError,
                    f"expected a registered detection model, got unregistered model {e.value!r}",
                    e.span,
                    hint,
                )
            return e.value
        if kind == "symbol":
            table = f.spec.table
            if table is None:  # pragma: no cover - checked at registration
                self.fail(ProgramTypeError, f"{op}.{f.name} has no table", span)
            if not isinstance(e, ast.Name) or not e.id[0].isupper():
                self.fail(
                    ProgramTypeError,
                    f"{op} expects {table.what} name for '{f.name}' (one of "
                    f"{', '.join(table)}), got {format_expr(e)}",
                    e.span,
                )
            canon = table.canonical(e.id)
            if canon is None:
                self.fail(
                    ProgramNameError,
                    f"expected a {table.what} (one of {', '.join(table)}), "
                    f"got unknown name '{e.id}'",
                    e.span,
                    did_you_mean(e.id, table),
                )
            return canon
        if kind == "predicate":
            return self.predicate(op, f.spec.columns or {}, e)
        self.fail(ProgramTypeError, f"{op} cannot take '{f.name}' from a program", span)

    @staticmethod
    def literal_number(e: ast.Expr) -> float | None:
        if isinstance(e, ast.Number):
            return float(e.value)
        if isinstance(e, ast.Unary) and e.op == "-" and isinstance(e.operand, ast.Number):
            return -float(e.operand.value)
        return None

    def predicate(self, op: str, columns: Mapping[str, str], e: ast.Expr) -> Predicate:
        if isinstance(e, ast.BoolOp):
            return Logical(
                e.op, self.predicate(op, columns, e.left), self.predicate(op, columns, e.right)
            )
        if isinstance(e, ast.Unary) and e.op == "not":
            return Negation(self.predicate(op, columns, e.operand))
        if isinstance(e, ast.Compare):
            left, right = e.left, e.right
            cmp = e.op
            if isinstance(right, ast.Name) and self.literal_number(left) is not None:
                left, right, cmp = right, left, FLIPPED[cmp]
            if not isinstance(left, ast.Name):
                self.fail(
                    ProgramTypeError,
                    f"{op} expects a comparison of a column with a number, got {format_expr(e)}",
                    e.span,
                )
            if left.id not in columns:
                self.fail(
                    ProgramNameError,
                    f"expected a {op} column ({', '.join(columns)}), got unknown column "
                    f"'{left.id}'",
                    left.span,
                    did_you_mean(left.id, columns),
                )
            num = self.literal_number(right)
            if num is None:
                self.fail(
                    ProgramTypeError,
                    f"{op} expects a number after '{cmp}', got {format_expr(right)}",
                    right.span,
                )
            return Comparison(left.id, cmp, num)
        self.fail(
            ProgramTypeError,
            f"{op} expects a predicate such as 'duration > 5', got {format_expr(e)}",
            e.span,
            f"columns: {', '.join(columns)}",
        )

    # ------------------------------------------------------------------ DAG

    def node(
        self,
        op: str,
        params: Any,
        inputs: tuple[Ref, ...],
        types: tuple[FrameType, ...],
        label: str,
    ) -> tuple[Ref, ...]:
        k = (op, params, inputs)
        if k not in self.by_key:
            in_keys = ",".join(
                "video" if r.node < 0 else f"{self.nodes[r.node].key}.{r.port}" for r in inputs
            )
            # Where an Import file was found is not part of the key: the state of a project
            # must be found again when its layers are exported to a new folder next run.
            keyed = (
                dataclasses.replace(params, base_dir="") if hasattr(params, "base_dir") else params
            )
            digest = hashlib.sha1(f"{op}|{keyed!r}|{in_keys}".encode()).hexdigest()[:16]
            nid = len(self.nodes)
            self.nodes.append(Node(nid, op, params, inputs, types, f"{op}-{digest}", label))
            self.by_key[k] = nid
        nid = self.by_key[k]
        return tuple(Ref(nid, p) for p in range(len(types)))
