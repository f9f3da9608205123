"""The controller's link: connection strings, an unreachable vehicle, commands and acks."""

from __future__ import annotations

import socket

import pytest
from _sim import free_udp_port, rig

from skyquery.errors import ParamError
from skyquery.fleet.clock import SimClock
from skyquery.fleet.mavlink import (
    CommandRejectedError,
    LinkError,
    LinkParams,
    MavLink,
    check_url,
)
from skyquery.fleet.mavlink_env import mav


@pytest.mark.parametrize(
    "url", ["udp:127.0.0.1:14550", "tcp:localhost:5760", "udpout:10.0.0.5:14550",
            "/dev/ttyUSB0,57600", "serial:/dev/ttyACM0:115200"],
)  # fmt: skip
def test_connection_strings_in_the_usual_form(url: str) -> None:
    """mavutil's forms are accepted as they are."""
    assert check_url(url) == url


@pytest.mark.parametrize("url", ["http://x", "udp:127.0.0.1", "tcp:host:99999", "5760", ""])
def test_bad_connection_strings_are_refused(url: str) -> None:
    """Anything else is one line naming the expected forms."""
    expected = r"expected a connection string like udp:127\.0\.0\.1:14550"
    with pytest.raises(ParamError, match=expected):
        check_url(url)


def test_refused_tcp_port_is_a_link_error() -> None:
    """Nothing listening on the TCP port: LinkError at once, naming the URL."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(LinkError, match=f"cannot open tcp:127.0.0.1:{port}"):
        MavLink.connect(f"tcp:127.0.0.1:{port}", SimClock(50.0))


def test_silent_udp_port_times_out_in_simulated_seconds() -> None:
    """No vehicle sends to the UDP port: 'no heartbeat ... within 2 s'."""
    url = f"udp:127.0.0.1:{free_udp_port()}"
    with pytest.raises(LinkError, match=f"no heartbeat from a vehicle on {url} within 2 s"):
        MavLink.connect(url, SimClock(50.0), LinkParams(connect_timeout_s=2.0))


def test_commands_are_acked_and_refusals_carry_the_reason() -> None:
    """Modes round-trip through HEARTBEAT; a takeoff while disarmed is DENIED with the
    vehicle's STATUSTEXT; arming then works."""
    with rig() as r:
        lk = r.link
        assert lk.status.mode == "STABILIZE"
        lk.set_mode("GUIDED")
        assert lk.status.mode == "GUIDED" and r.vehicle.mode == "GUIDED"
        with pytest.raises(CommandRejectedError, match=r"NAV_TAKEOFF .*DENIED.*armed vehicle"):
            lk.takeoff(10.0)
        lk.wait(lambda: lk.status.gps_fix_type >= 3, 20.0, "a fix")
        lk.arm()
        assert r.vehicle.armed and lk.status.armed
        lk.disarm()
        lk.wait(lambda: not lk.status.armed, 5.0, "disarmed")


def test_unsupported_command_is_reported() -> None:
    """A command the vehicle does not know comes back UNSUPPORTED."""
    with rig() as r, pytest.raises(CommandRejectedError, match="UNSUPPORTED"):
        r.link.command(mav.MAV_CMD_DO_SET_SERVO, 1, 1500)
