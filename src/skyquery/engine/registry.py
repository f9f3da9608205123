"""The operator registry: ``@operator("Name")`` and the declared signatures the planner reads.

An operator is a class with its signature as data::

    @operator("Select")
    class Select(Operator[SelectParams]):
        '''Keep the sequences whose metric satisfies the predicate.'''

        inputs = (Sequences,)
        output = Sequences

        def run(self, ctx: RunContext, seqs: Sequences) -> Sequences: ...

``inputs`` are the dataframe operands (positional first), ``output`` the result type (a tuple
for operators that return several dataframes), and ``params`` the frozen ``*Params``
dataclass of everything else; each field's :func:`param` metadata says what kind of DSL value
it takes (a number, a string, an aggregator name from a table, a predicate, ...). The planner
normalises positional and keyword arguments against this signature and type-checks a whole
project before any data is read.

How an operator runs between batches is its ``mode``:

``"pure"``
    ``run(ctx, *inputs)`` maps the full inputs to the full output (cheap, vectorised ops);
``"append"``
    ``run(ctx, *new_inputs)`` maps the new rows of each input to new output rows, which are
    appended (ObjectDetection, ObjectTracking: their rows depend only on one flight;
    Select: each of its rows depends only on one input row);
``"stateful"``
    ``update(ctx, previous_output, *new_inputs)`` folds new input rows into the previous output
    (Merge: new sequences merge into old ones).

Plug-ins register operators the same way, from a module named by an entry point in the group
``skyquery.operators`` (:func:`load_plugins`). A duplicate name fails at import. This module
only declares; :func:`skyquery.engine.operators.operators` is the full table (the built-ins of
:mod:`skyquery.engine.ops`, imported there, and the plug-ins).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from importlib.metadata import entry_points
from types import MappingProxyType
from typing import Any, ClassVar, Generic, Literal, TypeVar, get_type_hints

from skyquery.engine.dataframes import Detections, Matrix, Sequences
from skyquery.engine.tables import SymbolTable
from skyquery.errors import ParamError

#: The entry-point group that plug-in operator modules register under.
ENTRY_POINT_GROUP = "skyquery.operators"

ParamKind = Literal["number", "int", "string", "model", "symbol", "predicate", "numbers"]
Mode = Literal["pure", "append", "stateful"]


class Video:
    """The region's video stream (the DSL's ``Video``): ObjectDetection's operand."""


#: Display names of the dataframe types, as error messages say them.
TYPE_NAMES: Mapping[type, str] = MappingProxyType(
    {Video: "Video", Detections: "Detections", Sequences: "Sequences", Matrix: "Matrix"}
)


@dataclasses.dataclass(frozen=True)
class ParamSpec:
    """What a program may pass for one ``*Params`` field (attached with ``Annotated``).

    Attributes
    ----------
    kind
        ``"number"`` / ``"int"`` (a numeric literal), ``"string"`` (a string literal),
        ``"model"`` (a string naming a registered detection model), ``"symbol"`` (a
        capitalised name looked up in ``table``), ``"predicate"`` (a comparison over
        ``columns``).
    doc
        One line for the docs and ``--help``.
    table
        For ``"symbol"``: the names it accepts.
    columns
        For ``"predicate"``: column name → meaning and unit.
    dsl
        False for a parameter that only code (not a program) sets.
    """

    kind: ParamKind
    doc: str = ""
    table: SymbolTable | None = None
    columns: Mapping[str, str] | None = None
    dsl: bool = True


def param(
    kind: ParamKind,
    *,
    doc: str = "",
    table: SymbolTable | None = None,
    columns: Mapping[str, str] | None = None,
    dsl: bool = True,
) -> ParamSpec:
    """The DSL side of a ``*Params`` field: ``x: Annotated[float, param("number")] = 1.0``.

    A ``"symbol"`` parameter without a ``doc`` is documented by its table's names
    (``"Count, CountNew or CountSum"``), so that the help and the table never disagree.
    """
    if kind == "symbol" and not doc and table is not None:
        doc = table.choices()
    return ParamSpec(kind, doc, table, columns, dsl)


@dataclasses.dataclass(frozen=True)
class Slot:
    """One parameter of an operator's signature: its dataclass field and its spec."""

    name: str
    spec: ParamSpec
    default: Any
    required: bool


def slots_of(params_type: type) -> tuple[Slot, ...]:
    """The parameters of a ``*Params`` class that programs may pass, in positional order."""
    hints = get_type_hints(params_type, include_extras=True)
    out = []
    for f in dataclasses.fields(params_type):
        meta = getattr(hints.get(f.name), "__metadata__", ())
        spec = next((m for m in meta if isinstance(m, ParamSpec)), None)
        if spec is None:
            raise ParamError(
                f"{params_type.__name__}.{f.name} needs Annotated[..., param(...)], got none"
            )
        if not spec.dsl:
            continue
        required = f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
        out.append(Slot(f.name, spec, None if required else f.default, required))
    return tuple(out)


@dataclasses.dataclass(frozen=True)
class NoParams:
    """The parameters of an operator that takes none."""


P = TypeVar("P")


class Operator(Generic[P]):
    """Base class of every operator; subclasses declare their signature as class data."""

    #: The DSL name (set by :func:`operator`).
    name: ClassVar[str] = ""
    #: Operand types, in order.
    inputs: ClassVar[tuple[type, ...]] = ()
    #: Result type, or a tuple of them for several results.
    output: ClassVar[type | tuple[type, ...]] = Matrix
    #: The ``*Params`` dataclass.
    params_type: ClassVar[type] = NoParams
    #: How the executor runs it between batches (see the module docstring).
    mode: ClassVar[Mode] = "pure"
    #: Whether a Matrix result has no time axis (holds at all times).
    static_output: ClassVar[bool] = False

    def __init__(self, params: P) -> None:
        self.params = params

    @classmethod
    def outputs(cls) -> tuple[type, ...]:
        """The result types as a tuple."""
        return cls.output if isinstance(cls.output, tuple) else (cls.output,)

    @classmethod
    def param_fields(cls) -> tuple[Slot, ...]:
        """The parameters a program may pass, in positional order."""
        return slots_of(cls.params_type)

    @classmethod
    def signature(cls) -> str:
        """``Name(Type, Type, param=default, ...) -> Type``, for docs and messages."""
        args = [TYPE_NAMES.get(t, t.__name__) for t in cls.inputs]
        for f in cls.param_fields():
            args.append(f.name if f.required else f"{f.name}={f.default!r}")
        outs = ", ".join(TYPE_NAMES.get(t, t.__name__) for t in cls.outputs())
        return f"{cls.name}({', '.join(args)}) -> {outs}"

    def run(self, ctx: Any, *inputs: Any) -> Any:
        """Compute the output (``pure``) or the new output rows (``append``)."""
        raise NotImplementedError(f"{self.name} does not implement run()")

    def update(self, ctx: Any, previous: Any, *new_inputs: Any) -> Any:
        """Fold new input rows into the previous output (``stateful`` operators)."""
        raise NotImplementedError(f"{self.name} does not implement update()")


_REGISTRY: dict[str, type[Operator[Any]]] = {}
#: Every registered operator by name (read-only view).
REGISTRY: Mapping[str, type[Operator[Any]]] = MappingProxyType(_REGISTRY)

OpT = TypeVar("OpT", bound=type[Operator[Any]])


def operator(name: str) -> Any:
    """Class decorator: register an :class:`Operator` subclass under ``name``.

    Raises
    ------
    ParamError
        ``name`` is already registered, or the class's declarations are malformed.
    """

    def deco(cls: OpT) -> OpT:
        if name in _REGISTRY and _REGISTRY[name] is not cls:
            other = _REGISTRY[name]
            raise ParamError(
                f"expected one operator named {name!r}, found {other.__module__}."
                f"{other.__qualname__} and {cls.__module__}.{cls.__qualname__}"
            )
        if not (isinstance(cls, type) and issubclass(cls, Operator)):
            raise ParamError(f"@operator({name!r}) expects an Operator subclass, got {cls!r}")
        if not dataclasses.is_dataclass(cls.params_type):
            raise ParamError(f"{name}.params_type must be a dataclass, got {cls.params_type!r}")
        slots_of(cls.params_type)  # every field declares its DSL kind
        if cls.mode not in ("pure", "append", "stateful"):
            raise ParamError(f"{name}.mode must be pure, append or stateful, got {cls.mode!r}")
        cls.name = name
        _REGISTRY[name] = cls
        return cls

    return deco


_plugins_loaded = [False]


def load_plugins() -> list[str]:
    """Import every module named in the ``skyquery.operators`` entry-point group (once)."""
    if _plugins_loaded[0]:
        return []
    _plugins_loaded[0] = True
    names = []
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        ep.load()
        names.append(ep.name)
    return names
