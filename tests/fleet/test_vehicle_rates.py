"""The simulated vehicle's stream rates at boot (its SRn_* parameters)."""

from __future__ import annotations

from collections import Counter

import pytest
from _plans import ANCHOR, REGION

from skyquery.errors import ParamError
from skyquery.fleet.clock import SimClock
from skyquery.fleet.physics import SimVehicle
from skyquery.fleet.vehicle_sim import DEFAULT_RATES_HZ, VehicleServer


def _sent(rates_hz: dict[str, float] | None, sim_s: float) -> Counter[str]:
    clock = SimClock(None, start_s=0.0)
    v = SimVehicle(*ANCHOR, region=REGION, start_s=0.0)
    srv = VehicleServer(v, clock, tcp_port=None, rates_hz=rates_hz)
    got: Counter[str] = Counter()
    srv.send = lambda m, peer=None: got.update([m.get_type()])  # type: ignore[method-assign]
    for _ in range(int(sim_s * 10)):
        clock.advance(0.1)
        srv.poll()
    return got


def test_boot_rates_replace_the_defaults_for_the_streams_named() -> None:
    """GLOBAL_POSITION_INT at 2 Hz over 20 s: 41 messages (t = 0, 0.5 ... 20) instead of
    the default 10 Hz's 201; a stream not named keeps its default (ATTITUDE, 10 Hz)."""
    assert DEFAULT_RATES_HZ["GLOBAL_POSITION_INT"] == 10.0
    default = _sent(None, 20.0)
    slow = _sent({"GLOBAL_POSITION_INT": 2.0}, 20.0)
    assert default["GLOBAL_POSITION_INT"] == 201
    assert slow["GLOBAL_POSITION_INT"] == 41
    assert slow["ATTITUDE"] == default["ATTITUDE"] == 201


@pytest.mark.parametrize(
    ("rates", "match"),
    [({"GPS_RAW": 1.0}, "expected a stream among .*, got 'GPS_RAW'"),
     ({"ATTITUDE": -1.0}, "expected a stream rate >= 0 Hz for ATTITUDE, got -1.0")],
)  # fmt: skip
def test_bad_boot_rates_are_refused(rates: dict[str, float], match: str) -> None:
    """An unknown stream or a negative rate is one ParamError line."""
    clock = SimClock(None, start_s=0.0)
    with pytest.raises(ParamError, match=match):
        VehicleServer(SimVehicle(*ANCHOR, region=REGION), clock, tcp_port=None, rates_hz=rates)
