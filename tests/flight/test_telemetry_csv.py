"""Telemetry CSV: SkyQuery's own format (read, write, round trip) and the DJI flight log."""

from __future__ import annotations

import io
import math
from pathlib import Path

import numpy as np
import pytest

from skyquery.errors import TelemetryError
from skyquery.flight.model import Telemetry
from skyquery.flight.telemetry import read_csv, read_dji_log_csv, write_csv


def test_read_basic_with_empty_yaw_and_extras(test_data: Path) -> None:
    """Core columns, extra columns in file order, and empty cells as NaN."""
    tel = read_csv(test_data / "telemetry_basic.csv")
    assert tel.t.tolist() == [1600000000.5, 1600000001.5]
    assert tel.lon.tolist() == [8.68123456, 8.68123556]
    assert tel.lat.tolist() == [50.11000001, 50.11000101]
    assert tel.alt_m.tolist() == [60.0, 61.5]
    assert float(tel.yaw_deg[0]) == 359.5 and math.isnan(float(tel.yaw_deg[1]))
    assert list(tel.extra) == ["pitch_deg", "speed_mps"]
    assert float(tel.extra["speed_mps"][0]) == 4.25 and math.isnan(float(tel.extra["pitch_deg"][1]))


def test_write_exact_text() -> None:
    """write_csv prints t with 6 decimals, lon/lat with 8, NaN as an empty cell."""
    tel = Telemetry.from_columns(
        t=[1600000000.25],
        lon=[8.123456789],
        lat=[-50.5],
        alt_m=[12.5],
        yaw_deg=[math.nan],
        extra={"speed_mps": [0.000125]},
    )
    buf = io.StringIO()
    write_csv(tel, buf)
    assert buf.getvalue() == (
        "t,lon,lat,alt_m,yaw_deg,speed_mps\n"
        "1600000000.250000,8.12345679,-50.50000000,12.5,,0.000125\n"
    )


def test_round_trip(tmp_path: Path) -> None:
    """read_csv(write_csv(tel)) gives tel back to the written precision."""
    rng = np.random.default_rng(7)
    n = 50
    tel = Telemetry.from_columns(
        t=1.6e9 + np.cumsum(rng.uniform(0.01, 1.0, n)),
        lon=rng.uniform(-180, 180, n),
        lat=rng.uniform(-89, 89, n),
        alt_m=rng.uniform(-10, 500, n),
        yaw_deg=np.where(rng.random(n) < 0.2, np.nan, rng.uniform(0, 360, n)),
        extra={"pitch_deg": rng.uniform(-90, 0, n), "iso": rng.integers(100, 3200, n)},
    )
    path = tmp_path / "telemetry.csv"
    write_csv(tel, path)
    back = read_csv(path)
    assert back.source == str(path)
    np.testing.assert_allclose(back.t, tel.t, rtol=0, atol=1e-6)
    np.testing.assert_allclose(back.lon, tel.lon, rtol=0, atol=1e-8)
    np.testing.assert_allclose(back.lat, tel.lat, rtol=0, atol=1e-8)
    np.testing.assert_allclose(back.alt_m, tel.alt_m, rtol=1e-9)
    np.testing.assert_allclose(back.yaw_deg, tel.yaw_deg, rtol=1e-9, equal_nan=True)
    assert list(back.extra) == ["pitch_deg", "iso"]
    np.testing.assert_allclose(back.extra["pitch_deg"], tel.extra["pitch_deg"], rtol=1e-9)
    np.testing.assert_array_equal(back.extra["iso"], tel.extra["iso"])


def test_empty_telemetry_writes_only_the_header() -> None:
    """No rows gives the header line alone."""
    buf = io.StringIO()
    write_csv(Telemetry.empty(), buf)
    assert buf.getvalue() == "t,lon,lat,alt_m,yaw_deg\n"


@pytest.mark.parametrize(
    ("name", "match"),
    [
        (
            "telemetry_missing_yaw_column.csv",
            r"missing_yaw_column\.csv: expected a header with "
            r"t,lon,lat,alt_m,yaw_deg, found t,lon,lat,alt_m \(missing yaw_deg\)",
        ),
        ("telemetry_not_a_number.csv", r"not_a_number\.csv: expected a CSV of numbers, .*'north'"),
        (
            "telemetry_missing_time.csv",
            r"missing_time\.csv: expected a number in column 't' on "
            r"every row, found none on line 3",
        ),
        ("telemetry_short_row.csv", r"short_row\.csv: expected a CSV of numbers, .*Expected 5 col"),
    ],
)
def test_bad_csv_raises(test_data: Path, name: str, match: str) -> None:
    """Malformed CSVs raise TelemetryError naming the file and the fault."""
    with pytest.raises(TelemetryError, match=match):
        read_csv(test_data / name)


def test_bad_extra_column_name_is_refused() -> None:
    """A column name with a comma cannot be written."""
    tel = Telemetry.from_columns(t=[0.0], lon=[0.0], lat=[0.0], alt_m=[0.0], extra={"a,b": [1.0]})
    with pytest.raises(TelemetryError, match=r"without commas.*got 'a,b'"):
        write_csv(tel, io.StringIO())


def test_dji_flight_log(shared_data: Path) -> None:
    """The DJI flight-log CSV: relative seconds, lat/lon, no altitude (NaN)."""
    # 1,0.3,0m 0.3s,-44.69009395,170.42456545   ...   92,10,0m 10s,-44.69008766,170.4245683
    tel = read_dji_log_csv(shared_data / "telemetry" / "dji_geotag_log.csv")
    assert len(tel) == 92
    assert (float(tel.t[0]), float(tel.lat[0]), float(tel.lon[0])) == (
        0.3,
        -44.69009395,
        170.42456545,
    )
    assert (float(tel.t[-1]), float(tel.lat[-1]), float(tel.lon[-1])) == (
        10.0,
        -44.69008766,
        170.4245683,
    )
    assert bool(np.all(np.isnan(tel.alt_m))) and not tel.has_yaw


def test_dji_flight_log_needs_its_columns(test_data: Path) -> None:
    """Our own CSV is not a DJI flight log: the error lists the expected columns."""
    with pytest.raises(TelemetryError, match=r"expected a DJI flight log with columns Time"):
        read_dji_log_csv(test_data / "telemetry_basic.csv")
