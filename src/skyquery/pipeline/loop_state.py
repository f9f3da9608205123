"""The closed loop's own state: which round it is, the simulated time, the flights flown.

Kept in ``loop.json`` in the loop's folder, written atomically (a temporary file renamed
over the old one), so a loop killed at any point restarts from the last round it
finished. The dataframes' rows are the store's business (``process`` is resumable); this
file only says where the loop stands.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from skyquery.errors import ParamError

STATE_JSON = "loop.json"
FORMAT = "skyquery-loop/1"


class LoopStateError(ParamError):
    """``loop.json`` is unreadable, or belongs to a loop with other settings."""


@dataclass
class LoopState:
    """Where a loop stands.

    Parameters
    ----------
    rounds_done : int
        Rounds flown and processed.
    round_flown : int
        The last round whose flights landed (``rounds_done + 1`` while they are being
        processed).
    sim_t_s : float
        The simulated time (Unix seconds) when the last round ended.
    flights : list of str
        Flight directories flown, relative to the loop folder, in landing order.
    processed : list of str
        Those whose rows are in the store.
    empty : list of str
        Flights that landed without a frame (nothing to process).
    rounds : list of dict
        One summary per round done (its cells, flights, rows, wall time).
    settings : dict
        The settings a resumed loop must share (drones, program, video, models).
    """

    rounds_done: int = 0
    round_flown: int = 0
    sim_t_s: float = 0.0
    flights: list[str] = field(default_factory=list)
    processed: list[str] = field(default_factory=list)
    empty: list[str] = field(default_factory=list)
    rounds: list[dict[str, Any]] = field(default_factory=list)
    settings: dict[str, Any] = field(default_factory=dict)

    def save(self, folder: Path) -> None:
        """Write ``loop.json`` atomically."""
        path = folder / STATE_JSON
        tmp = path.with_suffix(".json.tmp")
        tmp.write_text(json.dumps({"format": FORMAT, **asdict(self)}, indent=1) + "\n",
                       encoding="utf-8")  # fmt: skip
        os.replace(tmp, path)


def load_state(folder: Path, settings: dict[str, Any], start_s: float) -> LoopState:
    """The state in ``folder`` (a new one at ``start_s`` when there is none).

    Raises
    ------
    LoopStateError
        The file does not parse, or its settings differ from ``settings`` (a resumed loop
        must fly the same drones with the same program).
    """
    path = folder / STATE_JSON
    if not path.is_file():
        return LoopState(sim_t_s=start_s, settings=dict(settings))
    try:
        d = json.loads(path.read_text(encoding="utf-8"))
        if d.pop("format", None) != FORMAT:
            raise ValueError(f"expected format {FORMAT!r}")
        st = LoopState(**d)
    except (ValueError, TypeError) as e:
        raise LoopStateError(
            f"expected a loop state in {path}, got an unreadable file ({e})"
        ) from e
    for k, v in settings.items():
        if st.settings.get(k) != v:
            raise LoopStateError(
                f"expected the loop in {folder} to resume with {k}={st.settings.get(k)!r} "
                f"(its settings), got {v!r}; use another --out to start a new loop"
            )
    return st
