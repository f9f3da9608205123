"""Which city a run flies over: the parking data folder follows $SKYQUERY_SHARED_DATA."""

from __future__ import annotations

from pathlib import Path

import pytest

from skyquery.errors import NotFoundError
from skyquery.experiments.scheduling.cities import default_data_dir, load_city, parking_available


def test_data_folder_follows_the_shared_data_variable(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """$SKYQUERY_SHARED_DATA names the shared folder; the parking data lie under it."""
    monkeypatch.setenv("SKYQUERY_SHARED_DATA", str(tmp_path))
    assert default_data_dir() == tmp_path / "parking" / "germany_2021"
    assert not parking_available()
    (tmp_path / "parking" / "germany_2021").mkdir(parents=True)
    assert parking_available()


def test_absent_data_is_refused_in_one_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Without the data, ``parking`` is refused naming the folder; ``auto`` is synthetic."""
    monkeypatch.setenv("SKYQUERY_SHARED_DATA", str(tmp_path))
    want = tmp_path / "parking" / "germany_2021"
    with pytest.raises(NotFoundError, match="expected the parking data folder at") as err:
        load_city("parking")
    assert str(want) in str(err.value) and "\n" not in str(err.value)
    assert "SKYQUERY_SHARED_DATA" in str(err.value)
    assert load_city("auto", days=1.0).label.startswith("synthetic")
