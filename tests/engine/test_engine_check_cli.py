"""`skyquery check PROGRAM...` reports ok or the first located error (exit 2)."""

from __future__ import annotations

from pathlib import Path

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "programs"


def test_check_paper_programs(cli) -> None:  # type: ignore[no-untyped-def]
    """The three paper programs, in project order, check ok; hazards.sky's re-binding of
    'stopped' is a warning on stderr with file:line:col."""
    code, out, err = cli(
        "check", *(EXAMPLES / f"{n}.sky" for n in ("parking", "pedestrians", "hazards"))
    )
    assert (code, out) == (0, "ok: 21 statements in 3 programs\n")
    first = f"{EXAMPLES / 'parking.sky'}:3:1"
    assert err.splitlines() == [
        f"warning: {EXAMPLES / 'hazards.sky'}:{k}:1: 'stopped' is defined again (first at "
        f"{first}); later uses see this one"
        for k in (2, 3)
    ]


def test_check_refuses_cells_under_a_decimetre(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """ToMatrix(t, Count, 0.01) is a located error at the cell argument, exit 2."""
    p = tmp_path / "tiny.sky"
    p.write_text(
        "t = ObjectTracking(ObjectDetection(Video, 'm'))\nraw = ToMatrix(t, Count, 0.01)\n"
    )
    code, _, err = cli("check", p)
    assert code == 2
    assert err.splitlines()[0] == (
        f"error: {p}:2:26: ToMatrix expects a cell of at least 0.1 m, got 0.01 m"
    )


def test_check_singular_wording(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """One statement in one program is counted in the singular."""
    p = tmp_path / "one.sky"
    p.write_text("cars = ObjectDetection(Video, 'car_model')\n")
    assert cli("check", p) == (0, "ok: 1 statement in 1 program\n", "")


def test_check_name_error_in_wrong_order(cli) -> None:  # type: ignore[no-untyped-def]
    """Without parking.sky first, `car_traj` is undefined: error with caret, exit 2."""
    path = EXAMPLES / "pedestrians.sky"
    code, out, err = cli("check", path)
    assert code == 2
    assert out == ""
    assert err.split("\n") == [
        f"error: {path}:5:23: expected a dataframe defined earlier in the project, "
        "found undefined name 'car_traj'",
        "  roads = Thin(ToMatrix(car_traj, func=CountSum))",
        "                        ^",
        "",
    ]


def test_check_syntax_error(cli, test_data: Path) -> None:  # type: ignore[no-untyped-def]
    """An unclosed parenthesis is reported with its hint and exit 2."""
    path = test_data / "program_unclosed_paren.sky"
    code, _out, err = cli("check", path)
    assert code == 2
    assert err.split("\n")[0] == (
        f"error: {path}:1:42: expected ')' or ',' after argument, found end of line"
    )
    assert err.split("\n")[3] == "hint: the '(' at 1:23 is never closed"


def test_check_missing_file(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """A missing program file is a user error, exit 2."""
    code, _out, err = cli("check", tmp_path / "nope.sky")
    assert code == 2
    nope = tmp_path / "nope.sky"
    assert (
        err.strip() == f"error: expected a program file (.sky), got {nope} (missing: no such file)"
    )


def test_check_help_has_example_and_store_note(cli) -> None:  # type: ignore[no-untyped-def]
    """--help shows an example and says what --store adds to the checks."""
    code, out, _err = cli("check", "--help")
    assert code == 0
    assert "Example:" in out
    assert "skyquery check parking.sky pedestrians.sky hazards.sky" in out
    assert "With --store, it also checks that every ObjectDetection model is registered" in (
        " ".join(out.split())
    )
