"""``skyquery fly``, ``fleet``, ``vehicle-sim`` and ``route --routes-out``: each from the
command line, with its user errors as one ``error:`` line and exit code 2."""

from __future__ import annotations

import json
import threading
from pathlib import Path

import pytest
from _plans import plan
from _sim import free_udp_port

from skyquery.fleet.clock import SimClock
from skyquery.fleet.physics import SimVehicle
from skyquery.fleet.routefile import read_route_file, write_route_file
from skyquery.fleet.vehicle_sim import SimRunner, VehicleServer
from skyquery.flight.io import read_flight_dir

ROOT = Path(__file__).resolve().parents[2]


def test_route_writes_route_files_and_fleet_flies_them(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """route --routes-out writes one file per drone with cells; fleet flies all of them at
    once and writes a flight directory per drone, every one ending idle."""
    routes = tmp_path / "routes"
    code, out, err = cli(
        "route", "--problem", ROOT / "examples/problems/parking_three_drones.json",
        "--anchor", "-83.538,41.653", "--alt", "30", "--routes-out", routes,
        "--time-limit", "0.3",
    )  # fmt: skip
    assert code == 0, err
    doc = json.loads(out)
    files = sorted(routes.glob("*.json"))
    assert [f.stem for f in files] == sorted(
        d for d, r in zip(doc["drones"], doc["routes"], strict=True) if r
    )
    first = read_route_file(files[0])
    assert [w.cell for w in first.waypoints] == doc["routes"][doc["drones"].index(first.drone)]
    # Fly two of them (shortened to their first two cells, to keep the test short).
    fly_dir = tmp_path / "two"
    for f in files[:2]:
        p = read_route_file(f)
        short = plan(p.drone, tuple(map(tuple, p.waypoints_m()[:2])), alt_m=30.0)
        write_route_file(short, fly_dir / f.name)
    code, out, err = cli("fleet", "--routes", fly_dir, "--out", tmp_path / "out", "--speedup", "25")
    assert code == 0, err
    lines = [ln.split("\t") for ln in out.strip().splitlines()]
    assert [ln[1] for ln in lines] == ["idle", "idle"]
    for _, _, d in lines:
        fd = read_flight_dir(d, require_media=False)
        assert len(fd.telemetry) > 50


def test_fly_against_a_vehicle_sim_over_udp(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """fly listens on UDP where the vehicle sends (SITL's scheme) and writes the flight."""
    port = free_udp_port()
    clock = SimClock(25.0)
    v = SimVehicle(-83.538, 41.653, seed=2, start_s=clock.now_s(), gps_error_m=0.3)
    v.add_charger(-83.538, 41.653, radius_m=2.0)
    srv = VehicleServer(v, clock, tcp_port=None, udp_out=("127.0.0.1", port))
    route = write_route_file(plan(points_m=((30.0, 0.0), (30.0, 30.0))), tmp_path / "r.json")
    with SimRunner([srv], clock):
        code, out, err = cli(
            "fly", "--connect", f"udp:127.0.0.1:{port}", "--route", route,
            "--out", tmp_path / "flight", "--speedup", "25", "--json",
        )  # fmt: skip
    assert code == 0, err
    lines = out.strip().splitlines()
    events = [json.loads(x) for x in lines[:-1]]
    assert events[0]["state"] == "preflight" and events[-1]["state"] == "idle"
    assert lines[-1] == str(tmp_path / "flight")
    assert read_flight_dir(tmp_path / "flight", require_media=False).flight.drone == "d1"


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["fly", "--connect", "http://x", "--route", "{route}", "--out", "{out}"],
         "expected a connection string like udp:127.0.0.1:14550"),
        (["fly", "--connect", "tcp:127.0.0.1:1", "--route", "{bad}", "--out", "{out}"],
         "route file is not JSON"),
        (["fly", "--connect", "tcp:127.0.0.1:1", "--route", "{route}", "--out", "{out}",
          "--pad", "x"], "expected --pad as LON,LAT"),
        (["fly", "--connect", "tcp:127.0.0.1:1", "--route", "{route}", "--out", "{out}"],
         "cannot open tcp:127.0.0.1:1"),
        (["fleet", "--routes", "{out}", "--out", "{out}"], "expected a folder of route files"),
        (["fleet", "--routes", "{tmp}", "--out", "{out}", "--video"],
         "video needs a simulated world"),
        (["vehicle-sim", "--instance", "100", "--home", "1,2"],
         r"expected a vehicle instance in \[0, 99\]"),
        (["vehicle-sim", "--home", "1,2", "--wind", "3"], "expected --wind as EAST,NORTH"),
        (["route", "--problem", "{route}", "--routes-out", "{out}"],
         "expected --routes-out with --problem and --anchor"),
    ],
)  # fmt: skip
def test_user_errors_are_one_line(cli, tmp_path: Path, args: list[str], match: str) -> None:  # type: ignore[no-untyped-def]
    """Each bad option or input: exit 2 and one ``error:`` line matching the reason."""
    route = write_route_file(plan(), tmp_path / "routes" / "r.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{")
    subs = {"{route}": str(route), "{bad}": str(bad), "{out}": str(tmp_path / "o"),
            "{tmp}": str(tmp_path / "routes")}  # fmt: skip
    code, out, err = cli(*[subs.get(a, a) for a in args])
    assert code == 2, (out, err)
    lines = [ln for ln in err.strip().splitlines() if ln]
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    import re

    assert re.search(match, lines[0]), lines[0]


def test_vehicle_sim_serves_on_sitl_ports(cli) -> None:  # type: ignore[no-untyped-def]
    """vehicle-sim --instance 7 listens on TCP 5830 and says where it sends UDP (14620)."""
    from skyquery.fleet.mavlink import MavLink

    result: dict[str, object] = {}

    def run() -> None:
        result["rv"] = cli("vehicle-sim", "--instance", "7", "--home", "-83.5,41.6",
                           "--minutes", "0.05")  # fmt: skip

    t = threading.Thread(target=run)
    t.start()
    try:
        import time

        from skyquery.fleet.mavlink import LinkError

        for _ in range(50):  # until the command has opened its port
            try:
                link = MavLink.connect("tcp:127.0.0.1:5830", SimClock(1.0))
                break
            except LinkError:
                time.sleep(0.05)
        assert link.target_system == 8  # sysid = instance + 1
        link.close()
    finally:
        t.join()
    code, out, _ = result["rv"]  # type: ignore[misc]
    assert code == 0
    assert "TCP 127.0.0.1:5830, UDP to 127.0.0.1:14620" in out
