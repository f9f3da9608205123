"""The extension points' tables: one row per variant, checked when built, read by everything."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from skyquery.engine.dataframes import Matrix
from skyquery.engine.forecast import FORECAST_MODELS, model_class
from skyquery.engine.operators import operators
from skyquery.engine.ops.aggregate import AGGREGATE_FUNCS, AggregateParams
from skyquery.engine.ops.rates import ForecastRatesParams
from skyquery.engine.ops.to_matrix import TOMATRIX_AGGREGATORS, ToMatrixParams
from skyquery.engine.tables import Entry, SymbolTable
from skyquery.errors import ParamError
from skyquery.geo.grid import Grid

PARAMS: list[tuple[Any, str, SymbolTable[Any]]] = [
    (ToMatrixParams, "func", TOMATRIX_AGGREGATORS),
    (AggregateParams, "func", AGGREGATE_FUNCS),
    (ForecastRatesParams, "model", FORECAST_MODELS),
]


def test_rows_whose_names_differ_only_in_case_fail_when_the_table_is_built() -> None:
    """A second row named 'SUM' beside 'Sum' is refused, naming both."""
    with pytest.raises(ParamError, match=r"expected one Aggregate function named 'SUM' .*'Sum'"):
        SymbolTable("Aggregate function", (Entry("Sum", 1, "add"), Entry("SUM", 2, "add too")))


def test_a_row_without_a_doc_fails_when_the_table_is_built() -> None:
    """Every row needs its one-line doc (the reference and --help print it)."""
    with pytest.raises(ParamError, match="expected a one-line doc for forecasting model 'X'"):
        SymbolTable("forecasting model", (Entry("X", 1, ""),))


@pytest.mark.parametrize(("params", "field", "table"), PARAMS)
def test_params_take_every_row_in_any_case_and_nothing_else(
    params: Any, field: str, table: SymbolTable[Any]
) -> None:
    """Each *Params resolves every row of its table, in upper case, to the row's spelling."""
    for name in table:
        assert getattr(params(name.upper()), field) == name
    with pytest.raises(ParamError, match=rf"{field} must be one of \[.*\], got 'Nope'"):
        params("Nope")


def test_symbol_arguments_are_documented_from_their_table() -> None:
    """ToMatrix's and Aggregate's argument help is their table's names, in table order."""
    ops = operators()
    (to_matrix_func, _cell) = ops["ToMatrix"].param_fields()
    (aggregate_func,) = ops["Aggregate"].param_fields()
    assert to_matrix_func.spec.doc == "Count, CountNew or CountSum"
    assert aggregate_func.spec.doc == "Sum, Max, Min, Mean, Count, Last or Priority"


def test_forecast_rows_are_named_by_their_model_class() -> None:
    """Each forecasting model's row name is its class's name, and model_class finds it."""
    assert list(FORECAST_MODELS) == ["SimpleGaussian", "GP", "ARIMA", "MeanRevert", "TwoState"]
    for row in FORECAST_MODELS.rows:
        assert row.value.name == row.name
        assert model_class(row.name.lower()) is row.value


@pytest.mark.parametrize(
    ("func", "expected"),
    [
        ("Sum", [5.0, 6.0]),
        ("Max", [5.0, 4.0]),
        ("Min", [5.0, 0.0]),
        ("Mean", [5.0, 2.0]),
        ("Count", [1.0, 3.0]),
        ("Last", [5.0, 2.0]),
    ],
)
def test_each_reducing_row_reduces_every_cell(func: str, expected: list[float]) -> None:
    """Cell 3 sees 0, 4, 2 in time order and cell 0 sees 5, rows shuffled: per-cell answers."""
    m = Matrix(
        Grid((0.0, 0.0), 10.0, (2, 2)), [1, 0, 1, 1], [1, 0, 1, 1], [9.0, 3.0, 1.0, 5.0],
        [2.0, 5.0, 0.0, 4.0],
    )  # fmt: skip
    cells, values = AGGREGATE_FUNCS.get(func)(None, m)  # type: ignore[arg-type]
    assert cells.tolist() == [0, 3]
    np.testing.assert_allclose(values, expected)
