"""The table of forecasting models that ``ForecastRates(m, Name)`` may name.

One row per model: the class (a :class:`~skyquery.engine.forecast.base.ForecastModel`, one
module each) and a one-line doc; the DSL name is the class's ``name``. Adding a model is one
new module plus one row here; the planner, ``ForecastRates``, saved state and
``docs/operators.md`` all read this table.
"""

from __future__ import annotations

from typing import Any

from skyquery.engine.forecast.arima import ARIMA
from skyquery.engine.forecast.base import ForecastModel
from skyquery.engine.forecast.gaussian import SimpleGaussian
from skyquery.engine.forecast.gp import GP
from skyquery.engine.forecast.revert import MeanRevert, TwoState
from skyquery.engine.tables import Entry, SymbolTable


def _row(cls: type[ForecastModel], doc: str) -> Entry[type[ForecastModel]]:
    return Entry(cls.name, cls, doc)


#: The forecasting models of ForecastRates, by their DSL name (any case).
FORECAST_MODELS: SymbolTable[type[ForecastModel]] = SymbolTable(
    "forecasting model",
    (
        _row(SimpleGaussian, "a per-cell, per-time-of-day Gaussian of the differences"),
        _row(GP, "a Gaussian process on the differences (scikit-learn)"),
        _row(ARIMA, "an ARIMA model of the differences (statsforecast)"),
        _row(MeanRevert, "a per-cell time-of-day profile; deviations from it decay"),
        _row(TwoState, "MeanRevert for 0/1 matrices: P(1) relaxes to the cell's profile"),
    ),
)


def model_class(name: str) -> type[ForecastModel]:
    """The model class named ``name`` (case-insensitive).

    Raises
    ------
    ParamError
        No model of that name.
    """
    return FORECAST_MODELS.get(name)


def model_from_state(state: dict[str, Any]) -> ForecastModel:
    """Rebuild whichever model wrote ``state`` (its ``"model"`` entry names it)."""
    return model_class(str(state.get("model", ""))).from_state(state)
