"""The paper's scheduling program as data: ``scheduling.sky``, parsed, planned and run on the
tables a simulation binds to the program's names.

The program is the project ``parking.sky`` + ``scheduling.sky`` of ``examples/programs/``
(``scheduling.sky`` takes ``stopped`` from ``parking.sky``), planned by
:func:`~skyquery.engine.plan.plan_project` at the city grid's cell. A simulation flies no
video: it binds what its drones observe to program names (:data:`BOUND`: ``counts`` and
``new``), and :class:`BoundProgram` runs the planned nodes below those names, each as the
engine's own operator (built from the registry with the planner's parameters), exactly as
the executor's full recomputation of a ``pure`` node does.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from skyquery.engine.context import BatchContext
from skyquery.engine.dataframes import Frame, Matrix
from skyquery.engine.operators import operators
from skyquery.engine.plan import Plan, PlanParams, Ref, plan_project
from skyquery.engine.project import load_project
from skyquery.engine.registry import Operator
from skyquery.errors import ParamError

#: The paper's programs (a source checkout's ``examples/programs``).
PROGRAM_DIR = Path(__file__).resolve().parents[4] / "examples" / "programs"
#: The scheduling project, in order: ``scheduling.sky`` builds on ``parking.sky``'s names.
PROGRAM_FILES: tuple[str, ...] = ("parking.sky", "scheduling.sky")
#: The names a simulation binds: each visit of a cell is one row of each (what a drone sees).
BOUND: tuple[str, ...] = ("counts", "new")


@functools.lru_cache(maxsize=8)
def scheduling_plan(cell_m: float) -> Plan:
    """The planned scheduling project with ``cell_m`` as the default cell (the city grid's)."""
    project = load_project([PROGRAM_DIR / name for name in PROGRAM_FILES])
    return plan_project(project, PlanParams(default_cell_m=float(cell_m)))


class BoundProgram:
    """A plan run on tables bound to some of its names, for the names below them.

    Parameters
    ----------
    plan : Plan
        From :func:`scheduling_plan` (or any plan).
    bound : sequence of str
        The names every :meth:`run` binds.
    outputs : sequence of str
        The names :meth:`run` may be asked for; each must be computable from ``bound``
        (no node on its way reads the video, and every one is a ``pure`` operator).
    """

    def __init__(self, plan: Plan, bound: Sequence[str], outputs: Sequence[str]) -> None:
        self.plan = plan
        missing = [n for n in (*bound, *outputs) if n not in plan.names]
        if missing:
            raise ParamError(
                f"expected the program to define {missing!r}, got names {sorted(plan.names)}"
            )
        self.bound = tuple(bound)
        self._registry = operators()
        self._ops: dict[int, Operator[Any]] = {}
        refs = {plan.names[n] for n in self.bound}
        for name in outputs:
            self._check(plan.names[name], refs, name)

    def _check(self, ref: Ref, bound: set[Ref], name: str) -> None:
        """Refuse an output that needs the video or a non-pure operator above the bindings."""
        if ref in bound:
            return
        if ref.node < 0:
            raise ParamError(
                f"expected {name!r} to be computable from the bound names {list(self.bound)}, "
                "got one that reads the video"
            )
        node = self.plan.nodes[ref.node]
        if self._registry[node.op].mode != "pure":
            raise ParamError(
                f"expected {name!r} to be computable from the bound names {list(self.bound)} "
                f"by pure operators, got {node.op} ({node.label})"
            )
        for r in node.inputs:
            self._check(r, bound, name)

    def _op(self, node_id: int) -> Operator[Any]:
        op = self._ops.get(node_id)
        if op is None:
            node = self.plan.nodes[node_id]
            op = self._ops[node_id] = self._registry[node.op](node.params)
        return op

    def run(
        self, ctx: BatchContext, bindings: Mapping[str, Frame], names: Sequence[str]
    ) -> dict[str, Frame]:
        """The frames behind ``names``, with ``bindings`` standing for their program names.

        ``bindings`` holds at least :attr:`bound`; any other name of the program may be
        bound as well (its node then does not run).
        """
        values: dict[Ref, Frame] = {}
        for name, frame in bindings.items():
            ref = self.plan.names.get(name)
            if ref is None:
                raise ParamError(f"expected a program name to bind, got {name!r}")
            want = self.plan.type_of(ref)
            if not isinstance(frame, want.kind) or (
                isinstance(frame, Matrix) and frame.grid.cell_m != want.cell_m
            ):
                got = f"{type(frame).__name__}"
                if isinstance(frame, Matrix):
                    got += f" of {frame.grid.cell_m:g} m cells"
                raise ParamError(f"expected {name!r} to be bound to a {want}, got a {got}")
            values[ref] = frame
        unbound = [n for n in self.bound if n not in bindings]
        if unbound:
            raise ParamError(f"expected tables bound to {unbound!r}, got none")

        def value(ref: Ref) -> Frame:
            if ref not in values:
                if ref.node < 0:
                    raise ParamError(
                        f"expected names computable from {sorted(bindings)}, got {list(names)} "
                        "(one reads the video)"
                    )
                node = self.plan.nodes[ref.node]
                out = self._op(node.id).run(ctx, *(value(r) for r in node.inputs))
                for port, frame in enumerate(out if isinstance(out, tuple) else (out,)):
                    values[Ref(node.id, port)] = frame
            return values[ref]

        unknown = [n for n in names if n not in self.plan.names]
        if unknown:
            raise ParamError(f"expected program names, got {unknown!r}")
        return {name: value(self.plan.names[name]) for name in names}
