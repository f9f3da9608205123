"""Running a saved program on the captured flights, as a job.

A run is ``skyquery run --store`` on the server's store (:func:`skyquery.pipeline.context.
run_store`, the same function): every stored flight not processed before is one batch, the
operator state is kept in the store, and the outputs (Parquet, GeoJSON and CSV) replace
``outputs/<program>/`` together with the state, or not at all. Afterwards the server writes
the run's index and publishes a ``rows`` event per dataframe.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from skyquery.engine.dataframes import Frame
from skyquery.engine.ops.detection import GroundTruthParams
from skyquery.engine.outputs import OUTPUT_FORMATS
from skyquery.engine.plan import Plan
from skyquery.engine.project import parse_project
from skyquery.engine.runner import RunParams
from skyquery.errors import NotFoundError
from skyquery.pipeline.context import run_store
from skyquery.server.context import ServerContext
from skyquery.server.dataframes import t_range
from skyquery.server.errors import ConflictError
from skyquery.server.jobs import Report, Work
from skyquery.server.programs import SUFFIX, plan_source


def priority_names(plan: Plan) -> set[str]:
    """The dataframe names a program computes with ``Aggregate(..., Priority)``."""
    nodes = {
        n.id
        for n in plan.nodes
        if n.op == "Aggregate" and getattr(n.params, "func", None) == "Priority"
    }
    return {name for name, ref in plan.names.items() if ref.node in nodes}


def run_work(ctx: ServerContext, program: str, models: Mapping[str, str], cell_m: float) -> Work:
    """Check ``program`` now (ProgramError: refused before queuing) and return its job's work."""
    prog = ctx.programs.get(program)
    if ctx.dataframes.attached(program):
        raise ConflictError(
            f"expected a program that the demo's loop does not run, got {program!r}, whose "
            "outputs the loop updates after every round; save it under another name to run it"
        )
    _, plan = plan_source(ctx.catalog, prog.source, f"{program}{SUFFIX}", models)
    priorities = priority_names(plan)
    params = RunParams(cell_m=cell_m, formats=OUTPUT_FORMATS, models=dict(models))

    def work(report: Report) -> dict[str, Any]:
        # Parsed under the file's own path, so that Import looks in the programs folder.
        project = parse_project([(str(prog.path), prog.source)])
        out = ctx.dataframes.out_dir(program)
        before = _row_counts(ctx, program)
        frames, new, total = run_store(
            project, ctx.store_path, out, params, GroundTruthParams(), report
        )
        index = {name: {"type": type(f).__name__, "rows": len(f), "priority": name in priorities}
                 for name, f in frames.items()}  # fmt: skip
        ctx.dataframes.write_index(program, index)
        ctx.bump()
        for name, f in frames.items():
            ctx.hub.publish_rows(program, name, len(f), len(f) - before.get(name, 0), _last_t(f))
        return {
            "new_flights": new,
            "flights": total,
            "dataframes": [
                {"name": k, "type": v["type"], "rows": v["rows"]} for k, v in index.items()
            ],
        }

    return work


def _row_counts(ctx: ServerContext, program: str) -> dict[str, int]:
    try:
        frames = ctx.dataframes.index(program)["dataframes"]
    except NotFoundError:
        return {}
    return {k: int(v["rows"]) for k, v in frames.items()}


def _last_t(frame: Frame) -> float | None:
    r = t_range(frame.to_arrow())
    return None if r is None else r[1]
