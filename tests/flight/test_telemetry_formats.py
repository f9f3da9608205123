"""The table of telemetry formats: a new format is one row, and a clash fails when declared."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from skyquery.errors import ParamError, TelemetryError
from skyquery.flight.model import Telemetry
from skyquery.flight.telemetry import detect_format, formats, read_telemetry
from skyquery.flight.telemetry.formats import FORMATS, TelemetryFormat, register_format


def _read_toy(path: Path) -> Telemetry:
    """A toy format: one ``t lon lat`` line, space-separated."""
    t, lon, lat = (float(v) for v in Path(path).read_text().split()[1:4])
    return Telemetry.from_columns(
        t=np.array([t]), lon=np.array([lon]), lat=np.array([lat]), alt_m=np.array([0.0])
    )


TOY = TelemetryFormat(
    name="toy",
    what="a toy log",
    doc="A one-line toy log (.toy), for the tests.",
    reader=_read_toy,
    suffixes=(".toy",),
    sniff=lambda head: head.startswith("TOY "),
)


@pytest.fixture()
def toy_row() -> Iterator[TelemetryFormat]:
    """The toy format as a row of the table, for this test only."""
    # The CLI builds its help when it is imported: import it first, so that the
    # help other tests read never lists the toy row.
    import skyquery.cli.app  # noqa: F401

    before = dict(FORMATS)
    yield register_format(TOY)
    formats._TABLE.clear()
    formats._TABLE.update(before)


def test_table_lists_the_four_formats_in_order() -> None:
    """The table holds srt, csv, gpx and exif, and only exif reads folders."""
    assert list(FORMATS) == ["srt", "csv", "gpx", "exif"]
    assert [f.name for f in FORMATS.values() if f.folder] == ["exif"]
    assert formats.format_names() == ("auto", "srt", "csv", "gpx", "exif")


def test_one_row_adds_a_format_by_name_and_by_content(
    toy_row: TelemetryFormat, tmp_path: Path
) -> None:
    """A registered row is detected by suffix and by sniffing, read, and listed in messages."""
    named = tmp_path / "flight.toy"
    named.write_text("TOY 1600000000.5 8.25 47.5\n")
    unnamed = tmp_path / "upload.dat"
    unnamed.write_text("TOY 1600000001.0 8.5 47.25\n")
    assert detect_format(named) == "toy" and detect_format(unnamed) == "toy"
    assert float(read_telemetry(named).t[0]) == 1600000000.5
    assert float(read_telemetry(unnamed, format="toy").lat[0]) == 47.25
    other = tmp_path / "other.dat"
    other.write_text("hello\n")
    with pytest.raises(TelemetryError, match=r"GPX, JPEG photos or a toy log, found a '\.dat'"):
        read_telemetry(other)
    with pytest.raises(ParamError, match=r"one of auto, srt, csv, gpx, exif, toy, got 'kml'"):
        read_telemetry(named, format="kml")


def test_cli_format_choices_read_the_table(toy_row: TelemetryFormat, cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """``skyquery telemetry --format toy`` works once the row exists, with no CLI change."""
    log = tmp_path / "flight.log"
    log.write_text("TOY 1600000000.5 8.25 47.5\n")
    code, out, err = cli("telemetry", log, "--format", "toy")
    assert (code, err) == (0, "")
    assert out.splitlines()[1].startswith("1600000000.500000,8.25000000,47.50000000,0,")


@pytest.mark.parametrize(
    ("row", "match"),
    [
        (
            TelemetryFormat("srt", "an SRT", "again", _read_toy),
            r"expected one telemetry format named 'srt', found two",
        ),
        (
            TelemetryFormat("srt2", "an SRT", "again", _read_toy, suffixes=(".srt",)),
            r"expected each suffix in one telemetry format, got \.srt in srt and srt2",
        ),
        (
            TelemetryFormat("dirs", "a folder", "again", _read_toy, folder=True),
            r"expected one telemetry format that reads folders, got exif and dirs",
        ),
    ],
)
def test_a_clashing_row_fails(row: TelemetryFormat, match: str) -> None:
    """A row with a taken name, suffix or folder claim raises and leaves the table as it was."""
    before = dict(FORMATS)
    with pytest.raises(ParamError, match=match):
        register_format(row)
    assert dict(FORMATS) == before


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"name": "auto"}, r"other than 'auto', got 'auto'"),
        ({"name": "KML"}, r"in lower case other than 'auto', got 'KML'"),
        (
            {"name": "kml", "suffixes": (".KML",)},
            r"expected kml suffixes in lower case with the dot, got \.KML",
        ),
        ({"name": "kml", "suffixes": ("kml",)}, r"with the dot, got kml$"),
    ],
)
def test_a_malformed_row_fails(kwargs: dict[str, object], match: str) -> None:
    """Names are lower case and not 'auto'; suffixes are lower case with their dot."""
    with pytest.raises(ParamError, match=match):
        TelemetryFormat(what="a KML", doc="KML.", reader=_read_toy, **kwargs)  # type: ignore[arg-type]


def test_cli_help_reads_each_row(cli) -> None:  # type: ignore[no-untyped-def]
    """``--help`` lists every format by name with its one-line doc."""
    code, out, _ = cli("telemetry", "--help")
    flat = " ".join(out.split())
    assert code == 0 and "<auto|srt|csv|gpx|exif>" in flat
    for f in FORMATS.values():
        assert f"{f.name}: {' '.join(f.doc.rstrip('.').split())}" in flat
