"""The held-out split of the parking data: which car parks and which month tune, which report.

The split is fixed before any tuning (issue 22):

* **car parks**: a lot is in the ``tune`` half or the ``report`` half by the lowest bit of
  the SHA-256 of ``SPLIT_SALT + ":" + its place id`` (:func:`lot_half`). The rule needs
  no other lot, so it never changes when lots are added or dropped, and it is the same on
  every machine;
* **time**: March 2021 tunes, April 2021 reports (local time, Europe/Berlin; a run starts
  at the month's first midnight);
* **seeds**: the tune split keeps the seeds the settings were tuned on (city 0, routing
  0); the held-out split uses a city seed and a routing seed that no tuning run used
  (:data:`HELDOUT_CITY_SEED`, :data:`HELDOUT_ROUTE_SEED`).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from datetime import datetime
from typing import TYPE_CHECKING
from zoneinfo import ZoneInfo

import numpy as np
import numpy.typing as npt

from skyquery.arrays import BoolArray
from skyquery.errors import ParamError

if TYPE_CHECKING:
    from skyquery.experiments.scheduling.parking import OccupancySeries

#: The salt of the car-park hash (changing it deals a different split).
SPLIT_SALT = "skyquery/scheduling/heldout-split/v1"
#: The two halves of the car parks.
HALVES: tuple[str, ...] = ("tune", "report")
#: The time zone whose midnights start a month.
SPLIT_TZ = "Europe/Berlin"
#: A city seed no tuning run used (tuning: 0; the earlier "held-out" runs: 1).
HELDOUT_CITY_SEED = 7
#: A routing seed no tuning run used: a simulation seeds take-off ``n`` with ``seed + n``,
#: so the tuning runs (seeds 0-3, a few thousand take-offs) never reach this one.
HELDOUT_ROUTE_SEED = 100_000


def lot_half(place_ids: npt.ArrayLike) -> npt.NDArray[np.str_]:
    """``"tune"`` or ``"report"`` for each place id (see the module docstring).

    Examples
    --------
    >>> lot_half(["a", "b", "c", "d"]).tolist()
    ['report', 'tune', 'tune', 'report']
    """
    ids = np.asarray(place_ids).reshape(-1)
    bits = [hashlib.sha256(f"{SPLIT_SALT}:{p}".encode()).digest()[-1] & 1 for p in ids.tolist()]
    return np.asarray([HALVES[b] for b in bits], dtype=np.str_)


def half_mask(place_ids: npt.ArrayLike, half: str) -> BoolArray:
    """True for the places of ``half`` (``tune``, ``report``, or ``all``)."""
    ids = np.asarray(place_ids).reshape(-1)
    if half == "all":
        return np.ones(len(ids), dtype=bool)
    if half not in HALVES:
        raise ParamError(f"expected a half among {[*HALVES, 'all']}, got {half!r}")
    out: BoolArray = lot_half(ids) == half
    return out


def month_window_s(year: int, month: int, tz: str = SPLIT_TZ) -> tuple[float, float]:
    """``(start_s, end_s)`` of a calendar month in ``tz``, Unix seconds.

    Examples
    --------
    >>> month_window_s(2021, 4)  # 2021-04-01 00:00 CEST .. 2021-05-01 00:00 CEST
    (1617228000.0, 1619820000.0)
    """
    if not (isinstance(month, int) and 1 <= month <= 12):
        raise ParamError(f"expected a month in 1..12, got {month!r}")
    zone = ZoneInfo(tz)
    start = datetime(year, month, 1, tzinfo=zone)
    end = datetime(year + month // 12, month % 12 + 1, 1, tzinfo=zone)
    return start.timestamp(), end.timestamp()


@dataclass(frozen=True)
class Split:
    """One side of the held-out split.

    Parameters
    ----------
    name : str
        ``tune`` or ``heldout`` (or ``all``: the whole data, as before issue 22).
    lots : {"tune", "report", "all"}
        Which half of the car parks (:func:`lot_half`).
    month : (int, int) or None
        The month the run starts at (and may not leave); None: from the data's start.
    city_seed, route_seed : int
        The city's seed (which lots go to which cells) and the routing's.
    """

    name: str
    lots: str
    month: tuple[int, int] | None
    city_seed: int
    route_seed: int

    def __post_init__(self) -> None:
        if self.lots not in (*HALVES, "all"):
            raise ParamError(f"expected lots among {[*HALVES, 'all']}, got {self.lots!r}")

    def apply(self, series: OccupancySeries) -> OccupancySeries:
        """The series of this split's car parks over its month."""
        out = series[half_mask(series.place_ids, self.lots)]
        if len(out) == 0:
            raise ParamError(f"expected car parks in the {self.lots!r} half, found none")
        if self.month is not None:
            start, end = month_window_s(*self.month)
            out = out.window(start, end)
            if out.n_times == 0:
                raise ParamError(
                    f"expected data in {self.month[0]}-{self.month[1]:02d}, found none "
                    f"(the data spans {series.t0_s:.0f} .. {series.times_s[-1]:.0f} s)"
                )
        return out

    def to_dict(self) -> dict[str, object]:
        """Plain values for a results file."""
        return {
            "name": self.name,
            "lots": self.lots,
            "lot_rule": f"lowest bit of sha256({SPLIT_SALT!r}:place_id): 0 tune, 1 report",
            "month": None if self.month is None else f"{self.month[0]}-{self.month[1]:02d}",
            "city_seed": self.city_seed,
            "route_seed": self.route_seed,
        }


#: The two splits: the one the settings may be tuned on, and the one reported.
SPLITS: dict[str, Split] = {
    "tune": Split("tune", "tune", (2021, 3), 0, 0),
    "heldout": Split("heldout", "report", (2021, 4), HELDOUT_CITY_SEED, HELDOUT_ROUTE_SEED),
}
