"""``Frame``: any dataframe an operator produces (Detections, Sequences or Matrix)."""

from __future__ import annotations

from skyquery.engine.dataframes.detections import Detections
from skyquery.engine.dataframes.matrix import Matrix
from skyquery.engine.dataframes.sequences import Sequences

#: Any dataframe an operator produces.
Frame = Detections | Sequences | Matrix
