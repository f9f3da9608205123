"""Select (S → S): keep the sequences whose metrics satisfy a predicate."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Annotated, Any

import numpy as np
import numpy.typing as npt

from skyquery.engine.dataframes import Sequences, share_rows
from skyquery.engine.ops._common import take_rows
from skyquery.engine.registry import Operator, operator, param
from skyquery.engine.tables import Comparison, Logical, Negation, Predicate, evaluate
from skyquery.errors import ParamError

#: The columns a Select predicate may use, and what they measure.
METRIC_DOCS: Mapping[str, str] = MappingProxyType(
    {
        "length": "the number of detections",
        "displacement": "metres between the first and last box centres",
        "duration": "seconds from the first to the last detection",
    }
)

#: How each metric is computed from a Sequences frame.
METRICS: Mapping[str, Callable[[Sequences], npt.NDArray[Any]]] = MappingProxyType(
    {
        "length": lambda s: s.length.astype(np.float64),
        "displacement": lambda s: s.displacement_m,
        "duration": lambda s: s.duration_s,
    }
)


@dataclass(frozen=True)
class SelectParams:
    """A predicate over :data:`METRICS`, e.g. ``displacement < 3 and duration > 5``."""

    predicate: Annotated[
        Predicate, param("predicate", columns=METRIC_DOCS, doc="the condition to keep")
    ]

    def __post_init__(self) -> None:
        if not isinstance(self.predicate, Comparison | Logical | Negation):
            raise ParamError(f"expected a predicate, got {self.predicate!r}")


@operator("Select")
class Select(Operator[SelectParams]):
    """Keep the sequences whose metrics satisfy the predicate.

    Metrics: ``length`` (detections), ``displacement`` (metres), ``duration`` (seconds);
    comparisons ``< <= > >= ==`` joined with ``and``, ``or``, ``not`` and parentheses.

    Example: ``stopped = Select(car_traj, displacement < 3)``.
    """

    inputs = (Sequences,)
    output = Sequences
    params_type = SelectParams
    #: Each row is kept or not on its own: new input rows give the new output rows.
    mode = "append"

    def run(self, ctx: Any, seqs: Sequences) -> Sequences:
        """The rows of ``seqs`` that satisfy the predicate (over the same pool when they
        hold most of it, see :func:`~skyquery.engine.ops._common.take_rows`)."""
        cols = {name: f(seqs) for name, f in METRICS.items()}
        keep = np.flatnonzero(evaluate(self.params.predicate, cols))
        return take_rows(seqs, keep)

    def update_delta(
        self, ctx: Any, previous: Sequences, seqs: Sequences, removed: Sequences | None,
        added: Sequences,
    ) -> Sequences | None:  # fmt: skip
        """The output after the input changed, from the previous output.

        Rows are kept or not each on its own, so the output is the previous output less the
        rows that left or changed in ``seqs`` (``removed``), plus the rows of ``added`` that
        satisfy the predicate; they are taken from ``seqs`` over its pool (sorted by id).
        Returns None (recompute) when ``seqs`` is not sorted by unique ids.
        """
        ids = seqs.id
        if len(ids) > 1 and not bool(np.all(ids[1:] > ids[:-1])):
            return None
        keep = previous.id
        if removed is not None and len(removed):
            keep = keep[~np.isin(keep, removed.id)]
        cols = {name: f(added) for name, f in METRICS.items()}
        chosen = added.id[evaluate(self.params.predicate, cols)]
        want = np.union1d(keep, chosen)
        pos = np.searchsorted(ids, want)
        if len(want) and (pos.max() >= len(ids) or not np.array_equal(ids[pos], want)):
            return None
        return share_rows(seqs, pos)
