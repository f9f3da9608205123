"""Flight modes: ArduCopter's names and ``custom_mode`` numbers, and the PX4 equivalents.

One table, read by the simulated vehicle (which modes exist, which can be armed in), by the
link (name <-> number in ``HEARTBEAT.custom_mode`` and ``MAV_CMD_DO_SET_MODE``) and by the
docs. The numbers are ArduCopter's ``Mode::Number`` (``ArduCopter/mode.h``). PX4 packs its
modes into ``custom_mode`` as ``main_mode << 16 | sub_mode << 24``
(``px4_custom_mode.h``); its equivalents are named here so an operator knows what to pick
in QGroundControl, but the link speaks ArduCopter's numbering.
"""

from __future__ import annotations

from dataclasses import dataclass

from skyquery.errors import ParamError


@dataclass(frozen=True)
class Mode:
    """One ArduCopter flight mode.

    Parameters
    ----------
    name : str
        ArduCopter's name (``"GUIDED"``).
    number : int
        ``custom_mode`` in the HEARTBEAT.
    armable : bool
        Whether ArduCopter arms in this mode (not in AUTO, RTL or LAND).
    px4 : str
        The PX4 mode that does the same job (``"Offboard"``, ``"Mission"``, ...).
    """

    name: str
    number: int
    armable: bool
    px4: str


#: The modes the controller uses and the simulated vehicle implements.
MODES: tuple[Mode, ...] = (
    Mode("STABILIZE", 0, True, "Manual/Stabilized"),
    Mode("ALT_HOLD", 2, True, "Altitude"),
    Mode("AUTO", 3, False, "Mission (AUTO.MISSION)"),
    Mode("GUIDED", 4, True, "Offboard (or Hold + goto commands)"),
    Mode("LOITER", 5, True, "Position / Hold (AUTO.LOITER)"),
    Mode("RTL", 6, False, "Return (AUTO.RTL)"),
    Mode("LAND", 9, False, "Land (AUTO.LAND); precision: AUTO.PRECLAND"),
    Mode("BRAKE", 17, True, "Hold (AUTO.LOITER)"),
)

_BY_NAME = {m.name: m for m in MODES}
_BY_NUMBER = {m.number: m for m in MODES}


def mode_by_name(name: str) -> Mode:
    """The mode called ``name`` (case-insensitive); :class:`ParamError` names the valid ones."""
    m = _BY_NAME.get(name.upper())
    if m is None:
        raise ParamError(f"expected a flight mode among {sorted(_BY_NAME)}, got {name!r}")
    return m


def mode_by_number(number: int) -> Mode | None:
    """The mode with ArduCopter ``custom_mode`` ``number``, or None when it is not in the table."""
    return _BY_NUMBER.get(int(number))
