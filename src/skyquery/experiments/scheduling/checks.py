"""The checks of a ``schedule-sim`` run's options, made before any simulation or write.

Each check raises a :class:`~skyquery.errors.ParamError` whose message names the option
(``--weeks``, ``--warmup-days``, ``--drones``, ``--out``), so the command can print it as
its one error line. :func:`check_options` needs only the options; :func:`check_city` also
needs the city, whose data decides how many weeks and drones a run can have.
"""

from __future__ import annotations

import math
from pathlib import Path

from skyquery.errors import ParamError
from skyquery.experiments.scheduling.truth import GroundTruth
from skyquery.units import DAY_S, WEEK_S

#: The longest run: the synthetic city builds its series for the whole run, and a year of
#: half-hour scoring is already hours of simulation per policy and fleet size.
MAX_WEEKS = 52.0
#: A run may end this much after the data's last sample (the simulation stops there): a
#: city's series ends at its last sample, up to one sampling step before the day it covers.
SAMPLE_SLACK_S = 3600.0
#: The largest fleet any city is checked against (the synthetic city has 230 parking cells;
#: :func:`check_city` holds a fleet to its city's). It keeps ``--drones 1..10**9`` from
#: building a list of a billion fleet sizes before that check.
MAX_FLEET = 10_000


def check_options(weeks: float, warmup_days: float, out: Path) -> None:
    """Refuse run lengths that make no sense and an ``--out`` that is a file.

    Raises
    ------
    ParamError
        When ``weeks`` is not in (0, :data:`MAX_WEEKS`], ``warmup_days`` is negative or
        not shorter than the run, or ``out`` (or a folder above it) is a file.
    """
    if not (math.isfinite(weeks) and 0 < weeks <= MAX_WEEKS):
        raise ParamError(f"expected --weeks in (0, {MAX_WEEKS:g}], got {weeks:g}")
    if not (math.isfinite(warmup_days) and warmup_days >= 0):
        raise ParamError(f"expected --warmup-days >= 0, got {warmup_days:g}")
    run_days = weeks * WEEK_S / DAY_S
    if warmup_days >= run_days:
        raise ParamError(
            f"expected --warmup-days shorter than the run (--weeks {weeks:g} is "
            f"{run_days:g} days), got {warmup_days:g}; nothing would be scored"
        )
    for parent in out.absolute().parents:
        if parent.exists() and not parent.is_dir():
            raise ParamError(f"expected a folder for --out, got {out} inside the file {parent}")
    if out.exists() and not out.is_dir():
        raise ParamError(f"expected a folder for --out, got the file {out}")


def data_weeks(truth: GroundTruth) -> float:
    """How many weeks the city's data holds."""
    return float(truth.end_s - truth.start_s) / WEEK_S


def check_city(truth: GroundTruth, weeks: float, drones: tuple[int, ...]) -> None:
    """Refuse a run longer than the city's data, or a fleet larger than its parking cells.

    A drone claims the cells of its route, so past one drone per parking cell the extra
    drones could only idle.

    Raises
    ------
    ParamError
        When ``weeks`` is over :func:`data_weeks` (by more than :data:`SAMPLE_SLACK_S`)
        or a fleet in
        ``drones`` is larger than the city's parking cells.
    """
    if weeks * WEEK_S > float(truth.end_s - truth.start_s) + SAMPLE_SLACK_S:
        # Rounded down, so that the number in the message is one the check accepts.
        held = math.floor(data_weeks(truth) * 100) / 100
        label = str(getattr(truth, "label", "the city"))
        raise ParamError(
            f"expected --weeks at most {held:.2f} (the weeks of data in {label}), got {weeks:g}"
        )
    n_cells = len(truth.cell_ids)
    if max(drones) > n_cells:
        raise ParamError(
            f"expected --drones of at most {n_cells} (the city's cells with parking), "
            f"got {max(drones)}"
        )
