"""The routing problem: JSON format, node layout and route durations."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from skyquery.errors import RoutingError
from skyquery.routing import RoutingProblem


def test_problem_json_reads_defaults(test_data: Path) -> None:
    """A drone without x_m/y_m starts at the depot; dwell defaults to 0; claimed ids are kept."""
    p = RoutingProblem.from_json(test_data / "route_problem_two_drones.json")
    assert [d.name for d in p.drones] == ["pad", "air"]
    assert (p.drones[0].x_m, p.drones[0].y_m) == (0.0, 0.0)
    assert p.cells.ids.tolist() == [101, 102, 103, 104]
    assert p.cells.dwell_s.tolist() == [2.0, 0.0, 0.0, 0.0]
    assert p.claimed_ids == (103,)
    # air at (20, 0) -> cell 102 at (20, 5) -> depot: 5 + sqrt(425) s at 1 m/s.
    assert p.route_duration_s(1, [1]) == pytest.approx(5 + math.sqrt(425))
    assert p.route_duration_s(0, [0]) == 22.0


def test_problem_json_round_trip(test_data: Path) -> None:
    """to_dict then from_dict gives the same problem back."""
    p = RoutingProblem.from_json(test_data / "route_problem_two_drones.json")
    q = RoutingProblem.from_dict(json.loads(json.dumps(p.to_dict())))
    assert q.to_dict() == p.to_dict()


def test_manhattan_metric_durations() -> None:
    """Manhattan: depot -> (3, 4) -> depot is 14 m, at 2 m/s 7 s, plus 1 s of dwell."""
    p = RoutingProblem.from_dict(
        {
            "depot": {"x_m": 0, "y_m": 0},
            "metric": "manhattan",
            "drones": [{"battery_s": 10, "speed_mps": 2}],
            "cells": [{"x_m": 3, "y_m": 4, "prize": 1, "dwell_s": 1}],
        }
    )
    assert p.route_duration_s(0, [0]) == 8.0


@pytest.mark.parametrize(
    ("doc", "match"),
    [
        ({"drones": [], "cells": []}, r"expected a 'depot' key, found none"),
        (
            {"depot": {"x_m": 0, "y_m": 0}, "drones": [], "cells": [], "cell": []},
            r"unknown key 'cell'",
        ),
        (
            {"depot": {"x_m": 0, "y_m": 0}, "drones": [{"battery_s": 5}], "cells": []},
            r"expected key 'speed_mps'",
        ),
        (
            {
                "depot": {"x_m": 0, "y_m": 0},
                "drones": [],
                "cells": [{"x_m": "1", "y_m": 0, "prize": 1}],
            },
            r"'x_m' must be a number, got '1'",
        ),
        (
            {
                "depot": {"x_m": 0, "y_m": 0},
                "drones": [],
                "cells": [{"x_m": 1, "y_m": 0, "prize": -2}],
            },
            r"cell prize must be >= 0, got -2.0",
        ),
        ({"depot": {"x_m": 0, "y_m": 0}, "drones": {}, "cells": []}, r"'drones' must be a list"),
    ],
)
def test_problem_json_errors(doc: dict, match: str) -> None:  # type: ignore[type-arg]
    """Malformed problem documents raise RoutingError saying what was expected."""
    with pytest.raises(RoutingError, match=match):
        RoutingProblem.from_dict(doc)
