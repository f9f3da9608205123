"""Where the simulator may write: the rule for ``--out`` (and ``out_dir``), checked up front.

The simulator writes a new folder, or into an empty one. It never deletes or overwrites a
folder it did not write: a non-empty folder is refused, unless it is a previous simulator
output (a flight directory whose flight.json carries ``extra.simulator``, or a fleet folder
whose scenario.json says ``"simulator": "skyquery"``) holding nothing but the simulator's
own entries, and the caller asks to replace it (``overwrite=True``, ``simulate --force``).
The replacement is atomic (:func:`skyquery.flight.io.staged_dir`): the old directory stays
until the new one is complete.
"""

from __future__ import annotations

import json
from pathlib import Path

from skyquery.errors import ParamError
from skyquery.flight.groundtruth import WORLD_DIR
from skyquery.flight.io import (
    FLIGHT_JSON,
    GROUNDTRUTH_DIR,
    LAYERS_DIR,
    TELEMETRY_CSV,
    VIDEO_NAMES,
)

#: The value of ``"simulator"`` in a fleet's scenario.json.
FLEET_MARK = "skyquery"
SCENARIO_JSON = "scenario.json"
#: Every top-level entry the simulator writes (single flights and fleets).
SIM_ENTRIES = frozenset(
    {
        FLIGHT_JSON,
        VIDEO_NAMES[0],
        TELEMETRY_CSV,
        GROUNDTRUTH_DIR,
        LAYERS_DIR,
        SCENARIO_JSON,
        WORLD_DIR,
        "flights",
        "gcp_list.txt",  # skyquery.sim.gcp.GCP_LIST_TXT (simulate --gcps N)
    }
)


def check_out_dir(out: str | Path, overwrite: bool = False, option: str = "--out") -> None:
    """Raise :class:`ParamError` unless the simulator may write the folder ``out``.

    Allowed: a missing folder (its parents are created), an empty folder, and, with
    ``overwrite``, a previous simulator output that holds only :data:`SIM_ENTRIES`.

    Raises
    ------
    ParamError
        ``out`` or one of its parents is a file; ``out`` is the current folder or holds
        it; ``out`` is non-empty and not a simulator output, or holds other entries, or is
        one but ``overwrite`` is false.
    """
    p = Path(out)
    for parent in p.absolute().parents:
        if parent.exists() and not parent.is_dir():
            raise ParamError(f"expected a folder for {option}, got {p} inside the file {parent}")
    if p.exists() and not p.is_dir():
        raise ParamError(f"expected a folder for {option}, got the file {p}")
    if not p.is_dir():
        return
    cwd = Path.cwd().resolve()
    if p.resolve() == cwd or p.resolve() in cwd.parents:
        raise ParamError(
            f"expected a new folder for {option}, got {p}, which is (or holds) the current "
            "folder; name a subfolder"
        )
    entries = sorted(e.name for e in p.iterdir())
    if not entries:
        return
    if not is_sim_output(p):
        raise ParamError(
            f"expected a new or empty folder for {option}, got {p} with {len(entries)} "
            f"{'entry' if len(entries) == 1 else 'entries'} that the simulator did not write; "
            f"choose another {option}"
        )
    foreign = [e for e in entries if e not in SIM_ENTRIES]
    if foreign:
        raise ParamError(
            f"expected only the simulator's files in {p} to replace it, got {foreign[0]!r} "
            f"as well; move it away or choose another {option}"
        )
    if not overwrite:
        raise ParamError(
            f"expected a new or empty folder for {option}, got the previous simulator output "
            f"{p}; pass --force to replace it"
        )


def is_sim_output(d: str | Path) -> bool:
    """Whether ``d`` is a flight directory or a fleet folder that the simulator wrote."""
    root = Path(d)
    flight = _json_object(root / FLIGHT_JSON)
    if flight is not None:
        extra = flight.get("extra")
        return isinstance(extra, dict) and isinstance(extra.get("simulator"), dict)
    scenario = _json_object(root / SCENARIO_JSON)
    if scenario is None:
        return False
    # Fleets written before the mark existed have exactly these keys.
    return scenario.get("simulator") == FLEET_MARK or set(scenario) == {
        "params",
        "world_seed",
        "flights",
    }


def _json_object(p: Path) -> dict[str, object] | None:
    if not p.is_file():
        return None
    try:
        d = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None
    return d if isinstance(d, dict) else None
