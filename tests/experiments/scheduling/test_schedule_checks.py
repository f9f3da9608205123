"""``schedule-sim``'s option checks: run length, warm-up, fleet size and ``--out``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from skyquery.errors import ParamError
from skyquery.experiments.scheduling import ScheduleParams, SeriesTruth, simulate
from skyquery.experiments.scheduling.checks import check_city, check_options, data_weeks
from skyquery.geo.grid import Grid
from skyquery.units import WEEK_S


def _truth(weeks: float, n_cells: int = 3) -> SeriesTruth:
    """A city of ``n_cells`` parking cells whose data spans ``weeks`` weeks."""
    grid = Grid((0.0, 0.0), 512.0, (1, n_cells))
    t = np.array([0.0, weeks * WEEK_S])
    return SeriesTruth(
        grid, (0.0, 0.0), np.arange(n_cells), np.full(n_cells, 10.0), t,
        np.ones((2, n_cells)), label="hand",
    )  # fmt: skip


def test_data_weeks_is_the_span_in_weeks() -> None:
    """A series from 0 s to 8.7128 weeks holds 8.7128 weeks."""
    assert data_weeks(_truth(8.7128)) == pytest.approx(8.7128)


def test_check_city_refuses_weeks_past_the_data() -> None:
    """Data of 8.7128 weeks: 8.71 and 8.7128 + 1 h run; 8.72 and 100 are refused, naming 8.71."""
    truth = _truth(8.7128)
    check_city(truth, 8.71, (1, 2))
    check_city(truth, 8.7128 + 3599.0 / WEEK_S, (1,))  # within a sampling step of the end
    for weeks in (8.72, 100.0):
        with pytest.raises(ParamError) as e:
            check_city(truth, weeks, (1,))
        assert str(e.value) == (
            f"expected --weeks at most 8.71 (the weeks of data in hand), got {weeks:g}"
        )


def test_check_city_refuses_more_drones_than_parking_cells() -> None:
    """Three parking cells: a fleet of 3 runs, a fleet of 4 is refused."""
    check_city(_truth(1.0), 1.0, (1, 3))
    with pytest.raises(ParamError, match=r"^expected --drones of at most 3 \(the city's cells"):
        check_city(_truth(1.0), 1.0, (2, 4))


@pytest.mark.parametrize(
    ("weeks", "warmup_days", "match"),
    [
        (0.0, 0.0, r"^expected --weeks in \(0, 52\], got 0$"),
        (-1.0, 0.0, r"^expected --weeks in \(0, 52\], got -1$"),
        (100.0, 1.0, r"^expected --weeks in \(0, 52\], got 100$"),
        (float("nan"), 1.0, r"^expected --weeks in \(0, 52\], got nan$"),
        (1.0, -1.0, r"^expected --warmup-days >= 0, got -1$"),
        (0.1, 5.0, r"^expected --warmup-days shorter than the run \(--weeks 0.1 is 0.7 days\)"),
        (1.0, 7.0, r"^expected --warmup-days shorter than the run \(--weeks 1 is 7 days\)"),
    ],
)
def test_check_options_table(tmp_path: Path, weeks: float, warmup_days: float, match: str) -> None:
    """Zero, negative, huge and NaN weeks, and a warm-up as long as the run, are refused."""
    with pytest.raises(ParamError, match=match):
        check_options(weeks, warmup_days, tmp_path / "out")


def test_check_options_refuses_a_file_for_out(tmp_path: Path) -> None:
    """``--out`` naming a file (or a path below one) is refused."""
    f = tmp_path / "schedule.json"
    f.write_text("{}")
    check_options(1.0, 1.0, tmp_path / "new")
    with pytest.raises(ParamError, match=r"^expected a folder for --out, got the file "):
        check_options(1.0, 1.0, f)
    with pytest.raises(ParamError, match=r"^expected a folder for --out, got .* inside the file"):
        check_options(1.0, 1.0, f / "sub")


def test_schedule_params_refuse_a_warmup_as_long_as_the_run() -> None:
    """A 3 h run with a 1-day warm-up would score nothing: refused."""
    with pytest.raises(ParamError, match=r"^expected warmup_s shorter than duration_s \(10800 s\)"):
        ScheduleParams(duration_s=3 * 3600.0, warmup_s=86400.0)


def test_simulate_refuses_a_warmup_past_the_truth() -> None:
    """A truth of half a day with the default 1-day warm-up: refused, not NaN errors."""
    with pytest.raises(ParamError, match=r"^expected warmup_s shorter than the run \(43200 s\)"):
        simulate(_truth(0.5 / 7), ScheduleParams())


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("--weeks", "0.1", "--warmup-days", "5"), "expected --warmup-days shorter than the run"),
        (("--weeks", "100"), "expected --weeks in (0, 52], got 100"),
        (("--drones", "1..1000000000"), "--drones expects fleets of at most 10000"),
        (("--drones", "300", "--weeks", "0.1", "--warmup-days", "0.1"), "at most 230"),
    ],
)
def test_schedule_sim_cli_bad_values(
    cli, tmp_path: Path, args: tuple[str, ...], message: str
) -> None:  # type: ignore[no-untyped-def]
    """Each bad value is one 'error:' line, exit 2, and no --out folder."""
    out = tmp_path / "out"
    code, stdout, err = cli("schedule-sim", "--city", "synthetic", "--out", out, *args)
    assert code == 2 and stdout == ""
    assert err.startswith("error: ") and message in err and err.count("\n") == 1
    assert not out.exists()


def test_schedule_sim_cli_out_is_a_file(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """``--out`` naming an existing file: exit 2, one line, the file unchanged."""
    f = tmp_path / "results.txt"
    f.write_bytes(b"mine")
    code, _, err = cli("schedule-sim", "--city", "synthetic", "--weeks", "1", "--out", f)
    assert code == 2 and err.startswith("error: expected a folder for --out, got the file ")
    assert f.read_bytes() == b"mine" and sorted(tmp_path.iterdir()) == [f]
