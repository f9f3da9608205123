"""The planner type-checks whole projects: normalised calls, shared nodes, located errors."""

from __future__ import annotations

from pathlib import Path

import pytest

from skyquery.engine import load_project, parse_project
from skyquery.engine.plan import PlanParams, plan_project
from skyquery.errors import ProgramError, ProgramFileError, ProgramNameError, ProgramTypeError

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "programs"
HEAD = "cars = ObjectDetection(Video, 'car_model')\ncar_traj = ObjectTracking(cars)\n"


def _plan(text: str, **kw):  # type: ignore[no-untyped-def]
    return plan_project(parse_project([("p.sky", text)]), **kw)


def test_positional_and_keyword_forms_are_one_node() -> None:
    """ToMatrix(x, Count, 64) and ToMatrix(x, func=COUNT, cell=64) share one node."""
    plan = _plan(
        HEAD + "a = ToMatrix(car_traj, Count, 64)\nb = ToMatrix(car_traj, func=COUNT, cell=64)\n"
    )
    assert plan.names["a"] == plan.names["b"]
    assert [n.op for n in plan.nodes] == ["ObjectDetection", "ObjectTracking", "ToMatrix"]


def test_default_cell_is_filled_in() -> None:
    """A ToMatrix without a cell gets the project default."""
    plan = _plan(HEAD + "a = ToMatrix(car_traj, Count)\n", params=PlanParams(default_cell_m=8.0))
    assert plan.nodes[plan.names["a"].node].params.cell == 8.0


def test_paper_projects_share_subexpressions() -> None:
    """hazards' Select(car_traj, displacement < 3) is parking's node, not a new one."""
    paths = [EXAMPLES / f"{n}.sky" for n in ("parking", "pedestrians", "hazards")]
    plan = plan_project(load_project(paths))
    selects = [n for n in plan.nodes if n.op == "Select"]
    assert len(selects) == 4  # stopped, parked, good, stopped (duration > 5)
    assert len(plan.nodes) == 25
    assert plan.names["rates"].port == 0 and plan.names["counts"].port == 1


@pytest.mark.parametrize(
    ("source", "error", "first_line", "hint"),
    [
        (
            "x = ObjectDetecton(Video, 'm')",
            ProgramNameError,
            "p.sky:1:5: expected a registered operator, got unknown operator 'ObjectDetecton'",
            "hint: did you mean 'ObjectDetection'?",
        ),
        (
            HEAD + "s = Select(cars, displacement < 3)",
            ProgramTypeError,
            "p.sky:3:12: Select expects Sequences, got Detections from 'cars'",
            None,
        ),
        (
            HEAD + "m = Merge()",
            ProgramTypeError,
            "p.sky:3:5: Merge expects 1 operand (Sequences), got 0",
            None,
        ),
        (
            HEAD + "m = Thin(ToMatrix(car_traj, Count), 3)",
            ProgramTypeError,
            "p.sky:3:37: Thin takes at most 1 argument (Thin(Matrix) -> Matrix), got 2",
            None,
        ),
        (
            HEAD + "m = ToMatrix(car_traj, Cont)",
            ProgramNameError,
            "p.sky:3:24: expected a ToMatrix aggregator (one of Count, CountNew, CountSum), "
            "got unknown name 'Cont'",
            "hint: did you mean 'Count', 'CountSum' or 'CountNew'?",
        ),
        (
            HEAD + "s = Select(car_traj, displacment < 3)",
            ProgramNameError,
            "p.sky:3:22: expected a Select column (length, displacement, duration), "
            "got unknown column 'displacment'",
            "hint: did you mean 'displacement'?",
        ),
        (
            HEAD + "m = ToMatrix(car_traj, Count, 64) + ToMatrix(car_traj, Count)",
            ProgramTypeError,
            "p.sky:3:5: '+' expects matrices on one grid, got cells of 5 m and 64 m",
            "hint: give both the same cell size, e.g. Import(..., cell=64)",
        ),
        (
            HEAD + "a = ForecastRates(ToMatrix(car_traj, Count), SimpleGaussian)",
            ProgramTypeError,
            "p.sky:3:1: expected 2 targets for the 2 results of ForecastRates, got 1",
            None,
        ),
        (
            HEAD + "m = ToMatrix(car_traj, Count, cel=3)",
            ProgramTypeError,
            "p.sky:3:31: ToMatrix has no argument 'cel' (ToMatrix(Sequences, func, cell=None) "
            "-> Matrix)",
            "hint: did you mean 'cell'?",
        ),
        (
            HEAD + "m = ToMatrix(car_traj, Count, 'big')",
            ProgramTypeError,
            "p.sky:3:31: ToMatrix expects a number for 'cell', got 'big'",
            None,
        ),
        (
            HEAD + "m = ToMatrix(car_traj, Count, 0)",
            ProgramTypeError,
            "p.sky:3:31: ToMatrix expects a cell of at least 0.1 m, got 0 m",
            "hint: cells are metres on the ground: 5 to 64 m suit cars and pedestrians",
        ),
        (
            HEAD + "m = ToMatrix(car_traj, Count, 0.01)",
            ProgramTypeError,
            "p.sky:3:31: ToMatrix expects a cell of at least 0.1 m, got 0.01 m",
            "hint: cells are metres on the ground: 5 to 64 m suit cars and pedestrians",
        ),
        (
            HEAD + "m = Import('lanes.png', cell=0.05)",
            ProgramTypeError,
            "p.sky:3:30: Import expects a cell of at least 0.1 m, got 0.05 m",
            "hint: cells are metres on the ground: 5 to 64 m suit cars and pedestrians",
        ),
        (
            HEAD + "r, c = ForecastRates(ToMatrix(car_traj, Count), Gaussian)",
            ProgramNameError,
            "p.sky:3:49: expected a forecasting model (one of SimpleGaussian, GP, ARIMA, "
            "MeanRevert, TwoState), got unknown name 'Gaussian'",
            "hint: did you mean 'SimpleGaussian'?",
        ),
        (
            HEAD + "m = Aggregate(car_traj, Sum)",
            ProgramTypeError,
            "p.sky:3:15: Aggregate expects Matrix, got Sequences from 'car_traj'",
            None,
        ),
        (
            HEAD + "m = car_traj * 2",
            ProgramTypeError,
            "p.sky:3:5: '*' expects matrices or numbers, got Sequences from 'car_traj'",
            None,
        ),
    ],
)
def test_planner_errors(
    source: str, error: type[ProgramError], first_line: str, hint: str | None
) -> None:
    """Each fault is its own ProgramError with file:line:col, a caret and any hint."""
    with pytest.raises(error) as info:
        _plan(source)
    text = str(info.value).split("\n")
    assert text[0] == first_line
    assert text[2].strip() == "^"
    assert len(text[2]) - 1 == len(text[1]) - len(text[1].lstrip()) + info.value.col - 1
    assert (text[3] if len(text) > 3 else None) == hint


def test_unregistered_model() -> None:
    """With a model registry, an unknown model is a located name error; groundtruth is built in."""
    with pytest.raises(ProgramNameError) as info:
        _plan("cars = ObjectDetection(Video, 'car_modl')", models=["car_model"])
    assert str(info.value).split("\n")[0] == (
        "p.sky:1:31: expected a registered detection model, got unregistered model 'car_modl'"
    )
    assert str(info.value).split("\n")[-1] == "hint: did you mean 'car_model'?"
    assert _plan("cars = ObjectDetection(Video, 'groundtruth')", models=[]).nodes[0].op == (
        "ObjectDetection"
    )


def test_missing_import_file(tmp_path: Path) -> None:
    """With check_files, a missing Import file is a located file error near the real name."""
    (tmp_path / "crosswalks.png").write_bytes(b"")
    prog = tmp_path / "p.sky"
    prog.write_text("c = Import('crosswalk.png')\n")
    with pytest.raises(ProgramFileError) as info:
        plan_project(load_project([prog]), check_files=True)
    lines = str(info.value).split("\n")
    assert lines[0] == (
        f"{prog}:1:12: expected an Import file 'crosswalk.png' in the program's folder "
        f"({tmp_path}), found it in none"
    )
    assert lines[-1] == "hint: did you mean 'crosswalks.png'?"


def test_import_searches_the_layer_folders_in_order(tmp_path: Path) -> None:
    """A relative Import resolves in the program's folder, then each search dir in order;
    missing everywhere, the error lists every place searched."""
    from skyquery.engine.plan import SearchDir

    prog_dir, a, b = tmp_path / "prog", tmp_path / "a", tmp_path / "b"
    for d in (prog_dir, a, b):
        d.mkdir()
    (b / "lanes.png").write_bytes(b"")
    prog = prog_dir / "p.sky"
    prog.write_text("c = Import('lanes.png')\n")
    dirs = [SearchDir(a, "the layers of flight a"), SearchDir(b, "the layers of flight b")]
    plan = plan_project(load_project([prog]), check_files=True, search_dirs=dirs)
    assert plan.nodes[0].params.base_dir == str(b)
    (a / "lanes.png").write_bytes(b"")
    plan = plan_project(load_project([prog]), check_files=True, search_dirs=dirs)
    assert plan.nodes[0].params.base_dir == str(a)
    (prog_dir / "lanes.png").write_bytes(b"")
    plan = plan_project(load_project([prog]), check_files=True, search_dirs=dirs)
    assert plan.nodes[0].params.base_dir == str(prog_dir)
    prog.write_text("c = Import('roads.png')\n")
    with pytest.raises(ProgramFileError) as info:
        plan_project(load_project([prog]), check_files=True, search_dirs=dirs)
    assert str(info.value).split("\n")[0] == (
        f"{prog}:1:12: expected an Import file 'roads.png' in the program's folder "
        f"({prog_dir}), the layers of flight a, the layers of flight b, found it in none"
    )


def test_import_location_is_not_in_the_state_key(tmp_path: Path) -> None:
    """The same program with its layer found in another folder keeps its node keys (state)."""
    from skyquery.engine.plan import SearchDir

    keys = []
    for name in ("x", "y"):
        (tmp_path / name).mkdir()
        (tmp_path / name / "lanes.png").write_bytes(b"")
        plan = plan_project(
            parse_project([("p.sky", "c = Import('lanes.png')\n")]),
            search_dirs=[SearchDir(tmp_path / name, name)],
        )
        assert plan.nodes[0].params.base_dir == str(tmp_path / name)
        keys.append(plan.nodes[0].key)
    assert keys[0] == keys[1]


def test_reassignment_uses_the_previous_definition() -> None:
    """stopped = Select(stopped, ...) filters the earlier stopped."""
    plan = _plan(
        HEAD
        + "stopped = Select(car_traj, displacement < 3)\nstopped = Select(stopped, duration > 5)\n"
    )
    last = plan.nodes[plan.names["stopped"].node]
    assert plan.nodes[last.inputs[0].node].op == "Select" and last.inputs[0].node == 2
