"""Forecast models for ``ForecastRates``: fitted on each cell's differences (paper §5.3).

``SimpleGaussian`` (per-cell, per-time-of-day Gaussian random walk), ``GP`` (scikit-learn
Gaussian process), ``ARIMA`` (statsforecast), ``MeanRevert`` (a decaying deviation from a
per-cell time-of-day profile) and ``TwoState`` (its binary version, for 0/1 matrices).
Each has ``fit``, ``update`` (one flight at a time),
``predict(cell_ids, t_s, last_obs_t_s, last_value) -> (mean, variance)`` and
``state_dict`` / ``from_state``. :func:`forecast_rates` gives ``(rates, predictions)``.
The table of models that programs may name is :data:`FORECAST_MODELS` (``models.py``).

``Arrivals`` is not a ``ForecastRates`` model: it reads two matrices (the visits' counts and
new cars) and estimates how many cars came, including those hidden by a lot that turned
over between two visits (the scheduling program's total).
"""

from skyquery.engine.forecast.arima import ARIMA as ARIMA
from skyquery.engine.forecast.arima import ARIMAParams as ARIMAParams
from skyquery.engine.forecast.arrivals import Arrivals as Arrivals
from skyquery.engine.forecast.arrivals import ArrivalsParams as ArrivalsParams
from skyquery.engine.forecast.base import ForecastModel as ForecastModel
from skyquery.engine.forecast.base import forecast_rates as forecast_rates
from skyquery.engine.forecast.gaussian import SimpleGaussian as SimpleGaussian
from skyquery.engine.forecast.gaussian import SimpleGaussianParams as SimpleGaussianParams
from skyquery.engine.forecast.gp import GP as GP
from skyquery.engine.forecast.gp import GPParams as GPParams
from skyquery.engine.forecast.models import FORECAST_MODELS as FORECAST_MODELS
from skyquery.engine.forecast.models import model_class as model_class
from skyquery.engine.forecast.models import model_from_state as model_from_state
from skyquery.engine.forecast.revert import MeanRevert as MeanRevert
from skyquery.engine.forecast.revert import MeanRevertParams as MeanRevertParams
from skyquery.engine.forecast.revert import TwoState as TwoState
