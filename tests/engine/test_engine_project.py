"""Names resolve across the programs of a project, in order; undefined names fail."""

from __future__ import annotations

from pathlib import Path

import pytest

from skyquery.engine import Definition, load_project, parse_project
from skyquery.errors import NotFoundError, ProgramNameError, ProgramSyntaxError

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "programs"
PAPER = [EXAMPLES / f"{n}.sky" for n in ("parking", "pedestrians", "hazards")]


def use(project, program: int, name: str, nth: int = 0):  # type: ignore[no-untyped-def]
    """The nth use of ``name`` in one program."""
    return [u for u in project.uses if u.program == program and u.name == name][nth]


def test_paper_project_resolves_across_programs() -> None:
    """`car_traj` in the pedestrian and hazard programs is parking.sky's statement 2."""
    project = load_project(PAPER)
    assert project.n_statements == 21
    assert use(project, 1, "car_traj").definition == Definition(0, 1, 0)
    assert use(project, 2, "car_traj").definition == Definition(0, 1, 0)
    assert use(project, 0, "rates").definition == Definition(0, 7, 0)


def test_reassignment_refers_to_the_previous_definition() -> None:
    """In hazards, `Select(stopped, ...)` reads hazards' first `stopped`, not parking's."""
    project = load_project(PAPER)
    assert use(project, 2, "stopped", 0).definition == Definition(2, 1, 0)
    assert use(project, 2, "stopped", 1).definition == Definition(2, 2, 0)
    assert project.definitions()["stopped"] == Definition(2, 2, 0)
    assert project.definitions()["counts"] == Definition(0, 7, 1)


def test_name_kinds() -> None:
    """Video is builtin, capitalised names are symbols, predicate names are columns."""
    project = load_project(PAPER)
    kinds = {(u.name, u.kind) for u in project.uses if u.kind != "dataframe"}
    assert kinds == {
        ("Video", "builtin"),
        ("Count", "symbol"),
        ("Sum", "symbol"),
        ("SimpleGaussian", "symbol"),
        ("Priority", "symbol"),
        ("CountNew", "symbol"),
        ("SUM", "symbol"),
        ("CountSum", "symbol"),
        ("displacement", "column"),
        ("duration", "column"),
        ("length", "column"),
    }


def test_scheduling_extends_parking() -> None:
    """scheduling.sky's `stopped` is parking's; its `open` compares two dataframes."""
    project = load_project([EXAMPLES / "parking.sky", EXAMPLES / "scheduling.sky"])
    assert use(project, 1, "stopped").definition == Definition(0, 2, 0)
    assert use(project, 1, "counts", 1).definition == Definition(1, 1, 0)
    assert use(project, 1, "capacities").definition == Definition(1, 2, 0)


def test_undefined_name_suggests_near_miss(test_data: Path) -> None:
    """A misspelt dataframe fails at its caret with a difflib suggestion."""
    path = test_data / "program_undefined_name.sky"
    with pytest.raises(ProgramNameError, match="found undefined name 'car_trj'") as info:
        load_project([path])
    e = info.value
    assert (e.line, e.col) == (3, 18)
    assert e.hint == "did you mean 'car_traj'?"
    assert str(e).split("\n")[0] == (
        f"{path}:3:18: expected a dataframe defined earlier in the project, "
        "found undefined name 'car_trj'"
    )
    assert isinstance(e, NameError)


def test_near_misses_are_listed_best_first() -> None:
    """`parkd` suggests `parked` (ratio 0.91) before `parking` (0.67), not `raw` (0.25)."""
    src = "raw = F(Video)\nparking = G(raw)\nparked = G(raw)\nx = H(parkd)"
    with pytest.raises(ProgramNameError) as info:
        parse_project([("t.sky", src)])
    assert info.value.hint == "did you mean 'parked' or 'parking'?"


def test_use_before_definition_points_at_the_later_definition(test_data: Path) -> None:
    """Using a name defined by a later statement says where it is defined."""
    path = test_data / "program_use_before_definition.sky"
    with pytest.raises(ProgramNameError) as info:
        load_project([path])
    assert (info.value.line, info.value.col) == (1, 23)
    assert info.value.hint == f"'cars' is defined later, at {path}:2:1; define it before this use"


def test_program_order_matters() -> None:
    """The pedestrian program alone cannot see `car_traj`."""
    with pytest.raises(ProgramNameError, match="undefined name 'car_traj'"):
        load_project([EXAMPLES / "pedestrians.sky"])


@pytest.mark.parametrize(
    ("src", "match"),
    [
        ("x = F(x)", "undefined name 'x'"),
        ("x = Thin(y) > 0", "undefined name 'y'"),
        ("x = Join(a, Thin(w) > 0)", "undefined name 'a'"),
        ("x = a * 2", "undefined name 'a'"),
        ("x = video", "undefined name 'video'"),
    ],
)
def test_undefined_outside_predicates(src: str, match: str) -> None:
    """Lowercase names outside a predicate argument must be defined."""
    with pytest.raises(ProgramNameError, match=match):
        parse_project([("t.sky", src)])


def test_lowercase_video_suggests_builtin() -> None:
    """`video` suggests the builtin `Video`."""
    with pytest.raises(ProgramNameError) as info:
        parse_project([("t.sky", "x = F(video)")])
    assert info.value.hint == "did you mean 'Video'?"


def test_names_inside_call_in_predicate_are_operands() -> None:
    """In `Select(t, Thin(m) > 0)` m is Thin's operand, so it must be a dataframe."""
    with pytest.raises(ProgramNameError, match="undefined name 'm'"):
        parse_project([("t.sky", "t = F(Video)\nx = Select(t, Thin(m) > 0)")])
    ok = parse_project([("t.sky", "t = F(Video)\nx = Select(t, not (a > 1 or b < 2))")])
    assert [(u.name, u.kind) for u in ok.uses][-2:] == [("a", "column"), ("b", "column")]


def test_load_project_file_errors(tmp_path: Path) -> None:
    """A missing file or a folder is NotFoundError; bytes that are not UTF-8 are a located
    syntax error."""
    with pytest.raises(NotFoundError, match=r"expected a program file \(\.sky\), got .*missing"):
        load_project([tmp_path / "missing.sky"])
    with pytest.raises(NotFoundError, match=r"expected a program file .*, got the folder"):
        load_project([tmp_path])
    bad = tmp_path / "latin1.sky"
    bad.write_bytes(b"x = F(Video)\nm = Import('caf\xe9.png')\n")
    with pytest.raises(ProgramSyntaxError, match="expected UTF-8 text, found byte 0xe9") as info:
        load_project([bad])
    assert (info.value.line, info.value.col) == (2, 16)
