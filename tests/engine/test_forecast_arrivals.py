"""Arrivals: exposure per bin, the censored Poisson mean, and the EM's imputed totals."""

from __future__ import annotations

import calendar
import math
from dataclasses import replace

import numpy as np
import pytest

from skyquery.engine.forecast.arrivals import Arrivals, ArrivalsParams, censored_mean, exposure
from skyquery.errors import ParamError

H = 3600.0
#: No shrinkage: every rate is what its own gaps say.
RAW = ArrivalsParams(prior_h=1e-9, scale_prior_h=1e-9)


def test_exposure_splits_intervals_by_local_bin() -> None:
    """0-6 h UTC is 4 h of bin 0 and 2 h of bin 1; 20-28 h wraps midnight; +1 h shifts it."""
    e = exposure(np.array([0.0, 20 * H]), np.array([6 * H, 28 * H]), ArrivalsParams())
    assert e[0].tolist() == [4 * H, 2 * H, 0.0, 0.0, 0.0, 0.0]
    assert e[1].tolist() == [4 * H, 0.0, 0.0, 0.0, 0.0, 4 * H]
    shifted = exposure(np.array([0.0]), np.array([3 * H]), ArrivalsParams(utc_offset_s=H))
    assert shifted[0].tolist() == [3 * H, 0.0, 0.0, 0.0, 0.0, 0.0]
    days = exposure(np.array([0.0]), np.array([50 * H]), ArrivalsParams(bins_per_day=2))
    assert days[0].tolist() == [26 * H, 24 * H]


def test_exposure_keeps_weekend_bins_after_the_weekday_ones() -> None:
    """Friday 22:00 to Saturday 02:00 (UTC) is 2 h of weekday bin 5 and 2 h of weekend bin 0."""
    friday_22h = calendar.timegm((2021, 3, 5, 22, 0, 0))  # 5 March 2021 was a Friday
    p = ArrivalsParams(weekend=True)
    e = exposure(np.array([friday_22h]), np.array([friday_22h + 4 * H]), p)
    assert e.shape == (1, 12)
    assert e[0].tolist() == [0.0] * 5 + [2 * H] + [2 * H] + [0.0] * 5
    # A whole week: five weekdays and two weekend days of 4 h in every bin.
    week = exposure(np.array([friday_22h]), np.array([friday_22h + 7 * 24 * H]), p)
    assert week[0].tolist() == [5 * 4 * H] * 6 + [2 * 4 * H] * 6


def test_weekend_rates_are_fitted_apart_from_the_weekdays() -> None:
    """Exact gaps of 8 cars per 4 h on a Friday night and 2 on a Saturday night, apart."""
    friday = float(calendar.timegm((2021, 3, 5, 0, 0, 0)))
    t = np.array([friday, friday + 4 * H, friday + 24 * H, friday + 28 * H])
    counts = np.full(4, 20.0)
    new = np.array([20.0, 8.0, 20.0, 2.0])
    p = replace(RAW, bins_per_day=6, weekend=True)
    fit = Arrivals(p).fit(t, np.zeros(4, np.int64), counts, new).fitted
    assert fit is not None
    per_4h = fit.rate_per_s[0] * 4 * H
    # The turned-over gap between them (Friday 04:00 to midnight) lies in weekday bins 1-5
    # only. Bin 0 of a weekday (index 0) saw 8, bin 0 of the weekend (index 6) saw 2.
    assert per_4h[0] == pytest.approx(8.0, abs=1e-6)
    assert per_4h[6] == pytest.approx(2.0, abs=1e-6)


def test_censored_mean_matches_hand_computed_poisson_values() -> None:
    """E[A | A >= c]: c=0 gives lambda; c=1 lambda/(1-e^-lambda); c=2 by hand; c >> lambda."""
    lam = 2.0
    got = censored_mean(np.array([0.0, 1.0, 2.0, 200.0]), np.full(4, lam))
    e = math.exp(-lam)
    assert got[0] == pytest.approx(lam)
    assert got[1] == pytest.approx(lam / (1 - e))
    # E[A 1{A>=2}] = lambda - P(A=1) = 2 - 2e^-2; P(A>=2) = 1 - 3e^-2.
    assert got[2] == pytest.approx((lam - 2 * e) / (1 - 3 * e))
    assert 200.0 <= got[3] < 200.1


def test_exact_gaps_give_their_own_rates_and_tail() -> None:
    """Visits every 4 h for a day, none turned over: totals are exact, the tail is the rate."""
    t = np.arange(7) * 4 * H  # 0, 4, ..., 24 h: one gap in each bin
    new = np.array([30.0, 8, 4, 6, 2, 0, 10])
    counts = np.full(7, 40.0)
    m = Arrivals(RAW).fit(t, np.zeros(7, np.int64), counts, new)
    fit = m.fitted
    assert fit is not None
    assert fit.rate_per_s[0] * 4 * H == pytest.approx([8, 4, 6, 2, 0, 10], abs=1e-6)
    total, var = m.total([0], 24 * H)
    assert total[0] == pytest.approx(60.0)
    # Two hours later, in bin 0 (8 arrivals per 4 h): 4 more expected; an hour on, 6.
    total, var = m.total([0], 26 * H, horizon_s=H)
    assert total[0] == pytest.approx(64.0)
    assert var[0] == pytest.approx(6.0)
    assert np.isnan(m.total([5], 26 * H)[0][0])


def test_turned_over_gap_is_imputed_at_the_measured_rate() -> None:
    """A censored 4-h gap (5 of 5 cars new) in a bin that had 20 exact arrivals is imputed ~20.

    Without shrinkage the bin's rate is (20 + A)/8 h, so A = E[A | A >= 5] under
    Poisson((20 + A)/2): the fixed point is A = 20 (E[A | A >= 5] = lambda for lambda >> 5).
    """
    t = np.array([0.0, 4 * H, 24 * H, 28 * H])
    counts = np.array([30.0, 30.0, 30.0, 5.0])
    new = np.array([30.0, 20.0, 0.0, 5.0])
    m = Arrivals(RAW).fit(t, np.zeros(4, np.int64), counts, new)
    total, _ = m.total([0], 28 * H)
    assert total[0] == pytest.approx(30 + 20 + 0 + 20, abs=0.01)
    # The program's plain sum would be 55: the turned-over gap hid 15 cars.
    assert float(new.sum()) == 55.0


def test_shrinkage_pulls_a_barely_seen_cell_toward_the_city() -> None:
    """A cell with one quiet gap borrows the busy cells' rate per space, scaled by its size."""
    t = np.array([0.0, 4 * H] * 3)
    cells = np.array([0, 0, 1, 1, 2, 2])
    counts = np.array([40.0, 40, 40, 40, 40, 40])
    new = np.array([40.0, 20, 40, 20, 40, 0])
    m = Arrivals(ArrivalsParams(prior_h=4.0, scale_prior_h=4.0)).fit(t, cells, counts, new)
    fit = m.fitted
    assert fit is not None
    per_4h = fit.rate_per_s[:, 0] * 4 * H
    # Cells 0 and 1 agree; cell 2 (0 seen) is pulled above 0 but stays below them.
    assert per_4h[0] == pytest.approx(per_4h[1])
    assert 0.0 < per_4h[2] < per_4h[0] < 20.0


def test_excess_is_the_expected_shortfall_over_the_latest_count() -> None:
    """E[(A - c)+] is lambda - 1 + e^-lambda for c = 1, and lambda for c = 0 (one daily bin)."""
    raw = ArrivalsParams(bins_per_day=1, prior_h=1e-9, scale_prior_h=1e-9)
    t = np.array([0.0, 4 * H, 8 * H] * 2)
    cells = np.array([0, 0, 0, 1, 1, 1])
    # Cell 0: 3 exact arrivals in 4 h, then 0 in 4 h (1 car left, not new): 3 per 8 h.
    # Cell 1: 3 exact, then an empty lot (0 of 0 new: censored at 0, imputed at its own
    # rate, whose EM fixed point is 3 per 4 h).
    counts = np.array([5.0, 5, 1, 5, 5, 0])
    new = np.array([5.0, 3, 0, 5, 3, 0])
    m = Arrivals(raw).fit(t, cells, counts, new)
    got = m.excess([0, 1, 7], 16 * H)
    lam0 = 3.0  # 8 h at 3 per 8 h, latest count 1
    assert got[0] == pytest.approx(lam0 - 1 + math.exp(-lam0))
    assert got[1] == pytest.approx(6.0, abs=1e-2)  # 8 h at 3 per 4 h, latest count 0
    assert np.isnan(got[2])


def test_a_gap_that_ends_empty_counts_no_arrivals_unless_imputed() -> None:
    """An empty visit (0 of 0 new) adds 0 to the total, or its rate's 3 cars if imputed."""
    raw = ArrivalsParams(bins_per_day=1, prior_h=1e-9, scale_prior_h=1e-9)
    t = np.array([0.0, 4 * H, 8 * H])
    # 5 cars, then 3 new of 5 (exact: 3 per 4 h), then an empty lot (censored at 0).
    args = (t, np.zeros(3, np.int64), np.array([5.0, 5, 0]), np.array([5.0, 3, 0]))
    seen = Arrivals(raw).fit(*args).total([0], 8 * H)[0][0]
    imputed = Arrivals(replace(raw, impute_empty=True)).fit(*args).total([0], 8 * H)[0][0]
    assert seen == pytest.approx(5 + 3 + 0)
    # The empty gap is neutral to the fit (imputed at its own rate), so the rate stays
    # 3 per 4 h either way: imputing it adds those 3.
    assert imputed == pytest.approx(5 + 3 + 3, abs=1e-2)


@pytest.mark.parametrize(
    ("counts", "new", "match"),
    [
        ([5.0, 5.0], [5.0, 6.0], "0 <= new <= count"),
        ([5.0, -1.0], [5.0, 0.0], "0 <= new <= count"),
        ([5.0, 5.0], [5.0], "one finite new-car count per visit"),
        ([5.0, 5.0], [5.0, float("nan")], "one finite new-car count per visit"),
    ],
)
def test_bad_visit_rows_are_refused(counts: list[float], new: list[float], match: str) -> None:
    """Rows with more new cars than cars, negative counts, or a missing column fail clearly."""
    with pytest.raises(ParamError, match=match):
        Arrivals().fit([0.0, H], [0, 0], counts, new)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"prior_h": 0.0}, "prior_h must be a finite number > 0"),
        ({"scale_prior_h": float("nan")}, "scale_prior_h must be a finite number > 0"),
        ({"iters": 0}, "iters must be an integer >= 1"),
        ({"tz": "Mars/Olympus"}, "IANA time zone"),
        ({"impute_empty": "no"}, "impute_empty must be True or False, got 'no'"),
        ({"weekend": 1}, "weekend must be True or False, got 1"),
        ({"start_cars": "yes"}, "start_cars must be True or False, got 'yes'"),
    ],
)
def test_bad_params_are_refused(kwargs: dict[str, object], match: str) -> None:
    """Out-of-range settings give a one-line error naming the setting."""
    with pytest.raises(ParamError, match=match):
        ArrivalsParams(**kwargs)  # type: ignore[arg-type]


def test_first_visit_imputes_the_arrivals_since_the_start() -> None:
    """With start_s, the first visit's 10 cars after 4 h at 5 cars/h are E[A | A >= 10]."""
    from scipy.stats import poisson

    raw = ArrivalsParams(bins_per_day=1, prior_h=1e-9, scale_prior_h=1e-9, start_cars=False)
    t = np.array([4 * H, 8 * H])
    args = (t, np.zeros(2, np.int64), np.array([10.0, 30.0]), np.array([10.0, 20.0]))
    plain = Arrivals(raw).fit(*args).total([0], 8 * H)[0][0]
    started = Arrivals(raw).fit(*args, start_s=0.0).total([0], 8 * H)[0][0]
    assert plain == pytest.approx(30.0)
    # The exact gap measured 20 in 4 h; from the start to the first visit 20 are expected.
    first = 20.0 * poisson.sf(8, 20.0) / poisson.sf(9, 20.0)
    assert started == pytest.approx(first + 20.0)
    assert first > 20.0


def test_first_visit_adds_the_cars_parked_at_the_start() -> None:
    """start_cars: the first visit is p + E[A | A >= count - p], p the start-bin mean count.

    One bin a day, so every visit is in the start's bin. Cell 0 reads 10 cars at 4 h, then
    2 cars (1 new: an exact gap of 1 arrival in 4 h, 0.25 an hour) at 8 h. p = (10 + 2) / 2
    = 6 (below the first count), and the 4 h from the start expect 1 arrival, so the first
    visit is 6 + E[A | A >= 4] under Poisson(1), and the total at 8 h adds the exact 1.
    """
    from scipy.stats import poisson

    raw = ArrivalsParams(bins_per_day=1, prior_h=1e-9, scale_prior_h=1e-9)
    assert raw.start_cars
    t = np.array([4 * H, 8 * H])
    args = (t, np.zeros(2, np.int64), np.array([10.0, 2.0]), np.array([10.0, 1.0]))
    started = Arrivals(raw).fit(*args, start_s=0.0).total([0], 8 * H)[0][0]
    first = 6.0 + 1.0 * poisson.sf(2, 1.0) / poisson.sf(3, 1.0)
    assert started == pytest.approx(first + 1.0)
    # Without the parked cars the first visit is E[A | A >= 10] alone.
    off = replace(raw, start_cars=False)
    alone = Arrivals(off).fit(*args, start_s=0.0).total([0], 8 * H)[0][0]
    assert alone == pytest.approx(1.0 * poisson.sf(8, 1.0) / poisson.sf(9, 1.0) + 1.0)
    # The parked cars are at most the first count: 10 cars then 30 (20 new) give p = 10.
    args2 = (t, np.zeros(2, np.int64), np.array([10.0, 30.0]), np.array([10.0, 20.0]))
    capped = Arrivals(raw).fit(*args2, start_s=0.0).total([0], 8 * H)[0][0]
    assert capped == pytest.approx(10.0 + 20.0 + 20.0)  # p + E[A | A >= 0] + the exact 20
