"""Select (S → S): keep the sequences whose metrics satisfy a predicate."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Annotated, Any

import numpy as np
import numpy.typing as npt

from skyquery.engine.frames import Sequences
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
