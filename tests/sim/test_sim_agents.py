"""Tests for agents: parked intervals, crossings, cycle-lane stops, sizes and speeds."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from skyquery.errors import ParamError
from skyquery.sim.agents import Agents, AgentsParams
from skyquery.sim.objects import CLASS_ID
from skyquery.sim.world import World, WorldParams

T0 = 1715695200.0


@pytest.fixture(scope="module")
def agents() -> Agents:
    """Two hours of agents over the city of seed 3."""
    w = World(WorldParams(seed=3))
    return Agents(w.plan, AgentsParams(seed=4, cycle_stops_per_h=30.0), T0, 7200.0)


def test_parked_cars_at_an_instant_are_the_covering_intervals(agents: Agents) -> None:
    """The cars parked at t are exactly the intervals covering t, one per spot."""
    t = T0 + 1800.0
    s = agents.states(t)
    pk = agents.parked
    cover = (pk.t_start <= t) & (t < pk.t_end)
    parked_ids = set(pk.object_id[cover].tolist())
    assert parked_ids <= set(s.object_id.tolist())
    assert len(set(pk.spot_id[cover].tolist())) == int(cover.sum())
    assert 0.2 < cover.sum() / len(agents.plan.spots) < 0.95


def test_intervals_of_one_spot_never_overlap(agents: Agents) -> None:
    """A spot holds one car at a time: its intervals are disjoint."""
    pk = agents.parked
    order = np.lexsort((pk.t_start, pk.spot_id))
    sid, t0, t1 = pk.spot_id[order], pk.t_start[order], pk.t_end[order]
    same = sid[1:] == sid[:-1]
    assert bool(np.all(t0[1:][same] >= t1[:-1][same]))


def test_jaywalks_are_away_from_crosswalks_and_cross_the_road(agents: Agents) -> None:
    """Each jaywalk is over 10 m from every crosswalk and spans its road's carriageway."""
    cr = agents.crossings
    cws = shapely.union_all(agents.plan.crosswalks)
    jay = np.flatnonzero(cr.jaywalk)
    assert len(jay) > 50
    for k in jay:
        line = shapely.LineString([(cr.x0_m[k], cr.y0_m[k]), (cr.x1_m[k], cr.y1_m[k])])
        assert line.distance(cws) > 10.0
        road = agents.plan.roads[int(cr.road_id[k])]
        assert line.length == pytest.approx(2 * road.half_carriageway_m + 1.0)
    walk_speed = np.hypot(cr.x1_m - cr.x0_m, cr.y1_m - cr.y0_m) / (cr.t_end - cr.t_start)
    assert float(walk_speed.min()) >= 1.2 and float(walk_speed.max()) <= 1.5


def test_cycle_lane_stops_stand_in_a_cycle_lane(agents: Agents) -> None:
    """Every stopped car's centre lies in the cycle lane it names, for 1-10 minutes."""
    cs = agents.cycle_stops
    assert len(cs.object_id) > 20
    for k in range(len(cs.object_id)):
        lane = agents.plan.cycle_lanes[int(cs.lane_id[k])]
        assert lane.contains(shapely.Point(cs.x_m[k], cs.y_m[k]))
    dur = cs.t_end - cs.t_start
    assert float(dur.max()) <= 600.0


def test_sizes_are_realistic(agents: Agents) -> None:
    """Cars are 4.2-4.9 x 1.75-1.9 m; pedestrians 0.5 m across."""
    s = agents.states(T0 + 60.0)
    car = s.cls == CLASS_ID["car"]
    assert float(s.length_m[car].min()) >= 4.2 and float(s.length_m[car].max()) <= 4.9
    assert float(s.width_m[car].min()) >= 1.75 and float(s.width_m[car].max()) <= 1.9
    assert set(s.width_m[~car].tolist()) == {0.5}


def test_agents_params_reject_bad_values() -> None:
    """A jaywalk fraction above 1 is refused."""
    with pytest.raises(ParamError, match="jaywalk_fraction must be in"):
        AgentsParams(jaywalk_fraction=1.5)


def test_parked_cars_stay_inside_their_stalls_and_out_of_cycle_lanes(agents: Agents) -> None:
    """Every parked car lies inside its own stall (to 0.01 m²), so none stands in a cycle lane."""
    pk = agents.parked
    for t in (T0 + 600.0, T0 + 3600.0):
        s = agents.states(t)
        k = np.searchsorted(pk.object_id, s.object_id)
        k = np.minimum(k, len(pk.object_id) - 1)
        parked = pk.object_id[k] == s.object_id
        cars = shapely.polygons(s.corners_m()[parked])
        stalls = np.asarray(agents.plan.spots, dtype=object)[pk.spot_id[k[parked]]]
        assert int(parked.sum()) > 500
        assert float(shapely.area(shapely.difference(cars, stalls)).max()) < 0.01
        lanes = shapely.union_all(agents.plan.cycle_lanes)
        assert float(shapely.area(shapely.intersection(cars, lanes)).max()) < 1e-9


def test_every_lane_carries_traffic() -> None:
    """30 cars on the 28 lanes of the seed-7 city: every lane gets one car, two get a second."""
    w = World(WorldParams(seed=7, size_m=(500.0, 500.0)))
    a = Agents(w.plan, AgentsParams(seed=1), T0, 600.0)
    lanes = [(r.id, d, k) for r in w.plan.roads for d in (-1, 1) for k in range(r.lanes_per_dir)]
    assert len(lanes) == 28
    road = {(r.axis == "ns", r.center_m): r.id for r in w.plan.roads}
    # A car's lane from its centre-line offset: -dir * (lane + 0.5) * 3.5 m.
    key = [
        (road[(bool(ns), float(c))], int(-np.sign(off)), int(abs(off) // 3.5))
        for ns, c, off in zip(a._mv_ns, a._mv_c, a._mv_off, strict=True)
    ]
    counts = [key.count(k) for k in lanes]
    assert sorted(counts) == [1] * 26 + [2] * 2
