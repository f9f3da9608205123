"""Which city a scheduling run flies over: the real parking replay, or the synthetic one."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

from skyquery.engine.forecast import ArrivalsParams, MeanRevertParams, SimpleGaussianParams
from skyquery.errors import NotFoundError, ParamError
from skyquery.experiments.scheduling.program import ARRIVALS, RATE_POWER, ForecastSetting
from skyquery.experiments.scheduling.split import Split
from skyquery.experiments.scheduling.truth import (
    GroundTruth,
    SeriesTruth,
    SyntheticCityParams,
    from_parking_city,
    synthetic_city,
)
from skyquery.sim.worldfile import SHARED_DATA_ENV, shared_data_dir

#: The parking data folder inside the shared data folder.
PARKING_DATA = "parking/germany_2021"
#: City names :func:`load_city` accepts.
CITIES: tuple[str, ...] = ("auto", "parking", "synthetic")
#: The local time zone of each city's data (the synthetic city's profiles are in UTC).
CITY_TZ: dict[str, str | None] = {"parking": "Europe/Berlin", "synthetic": None}


def default_data_dir() -> Path:
    """The parking data folder: ``parking/germany_2021`` in the shared data folder.

    The shared data folder is ``$SKYQUERY_SHARED_DATA``, or ``../shared/data`` beside the
    project when it is unset (:func:`~skyquery.sim.worldfile.shared_data_dir`).
    """
    return shared_data_dir() / PARKING_DATA


def parking_available(data_dir: str | Path | None = None) -> bool:
    """True when the parking data folder is there."""
    return Path(data_dir if data_dir is not None else default_data_dir()).is_dir()


def _missing_data(root: Path, data_dir: str | Path | None) -> NotFoundError:
    """The one-line error for an absent parking data folder."""
    how = (
        "given"
        if data_dir is not None
        else f"${SHARED_DATA_ENV}/{PARKING_DATA}, ${SHARED_DATA_ENV} unset means ../shared/data"
    )
    return NotFoundError(
        f"expected the parking data folder at {root} ({how}), found nothing; use --city synthetic"
    )


def _parking_city(
    data_dir: str | Path | None, seed: int, deal: str = "bands", split: Split | None = None
) -> Any:
    from skyquery.experiments.scheduling.parking import load_occupancy
    from skyquery.experiments.scheduling.parking_city import ParkingCity, ParkingCityParams

    root = Path(data_dir) if data_dir is not None else default_data_dir()
    if not root.is_dir():
        raise _missing_data(root, data_dir)
    series = load_occupancy(root)
    if split is not None:
        series = split.apply(series)
    return ParkingCity.from_series(series, ParkingCityParams(seed=seed, deal=deal))


def load_city(
    city: str = "auto",
    *,
    data_dir: str | Path | None = None,
    days: float = 7.0,
    seed: int = 0,
    deal: str = "bands",
    split: Split | None = None,
) -> GroundTruth:
    """The ground truth of a run.

    Parameters
    ----------
    city : {"auto", "parking", "synthetic"}
        ``parking``: the real German parking occupancy of March and April 2021 (needs the
        data folder, :func:`default_data_dir`); ``synthetic``: the synthetic city of
        :func:`~skyquery.experiments.scheduling.truth.synthetic_city` at the paper's size (24 x 24
        cells of 512 m, 40 % with parking) lasting ``days``; ``auto``: parking when
        available, else synthetic.
    data_dir : path, optional
        The parking data folder (``germany_2021``); None: :func:`default_data_dir`.
    days : float
        Length of the synthetic city's series.
    seed : int
        Seed of the city (which lots go to which cells, or the synthetic series).
    deal : {"bands", "clustered"}
        How the parking city deals its lots to cells
        (:class:`~skyquery.experiments.scheduling.parking_city.ParkingCityParams`).
    split : Split, optional
        The parking city only: its half of the car parks and its month
        (:mod:`~skyquery.experiments.scheduling.split`; ``seed`` is still this argument).
        The synthetic city has no car parks to split, so a split is an error there.
    """
    if city not in CITIES:
        raise ParamError(f"city must be one of {list(CITIES)}, got {city!r}")
    if city == "auto":
        city = "parking" if parking_available(data_dir) else "synthetic"
    if city == "synthetic":
        if split is not None:
            raise ParamError(
                f"expected the parking city for the {split.name!r} split (its car parks and "
                "month), got the synthetic city"
            )
        return synthetic_city(
            SyntheticCityParams(n_side=24, parking_fraction=0.4, days=days, seed=seed)
        )
    truth = from_parking_city(_parking_city(data_dir, seed, deal, split))
    if split is not None and isinstance(truth, SeriesTruth):
        truth = replace(truth, label=f"{truth.label}:{split.name}")
    return truth


def forecast_params(
    truth: GroundTruth, *, pooling: str = "shrink", bins_per_day: int = 6
) -> SimpleGaussianParams:
    """``SimpleGaussian``'s settings for a city: its local time zone, bins and pooling.

    The defaults are the ones the scheduling experiment measured best (docs/scheduling.md):
    four-hour bins of local time with empirical-Bayes shrinkage.
    """
    label = str(getattr(truth, "label", ""))
    tz = CITY_TZ["parking"] if label.startswith("parking") else CITY_TZ["synthetic"]
    return SimpleGaussianParams(bins_per_day=bins_per_day, pooling=pooling, tz=tz)


#: ``rate_power`` of the counts objective's routing (measured best, docs/scheduling.md).
COUNTS_RATE_POWER = 0.75
#: ``Arrivals``' bins per day for the total (2-hour bins, with weekend bins; measured best,
#: docs/scheduling.md, "Weekend bins and 2-hour bins").
ARRIVAL_BINS_PER_DAY = 12
#: Bins a day of the counts forecast that ``open`` thresholds (three-hour bins: the time a
#: lot crosses half its capacity needs a finer profile than the counts' own four hours).
OPEN_BINS_PER_DAY = 8


def forecast_settings(truth: GroundTruth) -> tuple[tuple[str, ForecastSetting], ...]:
    """Each objective's ``ForecastRates`` settings for a city (``ScheduleParams.per_objective``).

    The ones the scheduling experiment measured best (docs/scheduling.md):

    * ``counts``: forecast by ``MeanRevert`` (a decaying deviation from the cell's
      time-of-day profile), routed by ``SimpleGaussian``'s variance (a second
      ``ForecastRates`` line) with ``rate_power`` 0.75;
    * ``open``: the counts' forecast by ``MeanRevert`` in three-hour bins, thresholded at
      half the capacity (``source="counts"``), routed by ``TwoState``'s variance of the
      ``open`` matrix with ``rate_power`` 1/3;
    * ``total``: estimated by ``Arrivals`` (the arrivals that turned-over gaps hide, and
      those since the latest visit, from a per-cell Poisson rate in 2-hour bins of local
      time, with separate weekend bins), routed by ``SimpleGaussian``'s variance of the
      running total with ``rate_power`` 1/3.

    Every model's bins follow the city's local time (:func:`forecast_params`).
    """
    sg = forecast_params(truth)
    revert = MeanRevertParams(tz=sg.tz)
    return (
        (
            "counts",
            ForecastSetting(
                "MeanRevert",
                revert,
                COUNTS_RATE_POWER,
                route_model="SimpleGaussian",
                route_params=sg,
            ),
        ),
        (
            "open",
            ForecastSetting(
                "MeanRevert",
                MeanRevertParams(tz=sg.tz, bins_per_day=OPEN_BINS_PER_DAY),
                RATE_POWER,
                route_model="TwoState",
                route_params=revert,
                source="counts",
            ),
        ),
        (
            "total",
            ForecastSetting(
                ARRIVALS,
                ArrivalsParams(tz=sg.tz, bins_per_day=ARRIVAL_BINS_PER_DAY, weekend=True),
                RATE_POWER,
                route_model="SimpleGaussian",
                route_params=sg,
            ),
        ),
    )
