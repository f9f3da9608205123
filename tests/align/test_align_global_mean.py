"""The global groups average stable groups as hand-computed: one vote per stable group,
GPS positions as the samples, offsets only for finding the group and placing new ground."""

from __future__ import annotations

import numpy as np
import pytest

from skyquery.align import GlobalGroups
from skyquery.align.stable import ClosedGroups

T_D_M, T_F = 1.5, 250.0


def _desc(k: int) -> np.ndarray:
    """A distinct unit-ish descriptor per landmark (far apart in descriptor space)."""
    d = np.zeros(128, dtype=np.float32)
    d[k] = 400.0
    return d


def _closed(rows: list[tuple[float, float, int, int, int]]) -> ClosedGroups:
    """Closed stable groups from ``(x_m, y_m, landmark, n_obs, global_id)`` rows."""
    return ClosedGroups(
        np.array([[x, y, 0.0] for x, y, _, _, _ in rows]),
        np.stack([_desc(k) for _, _, k, _, _ in rows]),
        np.array([n for _, _, _, n, _ in rows], dtype=np.int64),
        np.array([g for _, _, _, _, g in rows], dtype=np.int64),
    )


def test_each_stable_group_is_one_vote_whatever_its_frame_count() -> None:
    """Passes with GPS offsets +1, +3 (50 frames) and -2 m (3 frames) average to 2/3 m."""
    g = GlobalGroups()
    g.merge(_closed([(10.0 + 1.0, 5.0, 0, 3, -1)]), T_D_M, T_F)
    # Later passes were linked to global group 0 while they were tracked.
    g.merge(_closed([(10.0 + 3.0, 5.0, 0, 50, 0)]), T_D_M, T_F)
    g.merge(_closed([(10.0 - 2.0, 5.0 + 1.5, 0, 3, 0)]), T_D_M, T_F)
    assert len(g) == 1
    assert int(g.count[0]) == 3
    assert g.xyz_m[0, 0] == pytest.approx(10.0 + (1.0 + 3.0 - 2.0) / 3.0, abs=1e-12)
    assert g.xyz_m[0, 1] == pytest.approx(5.0 + 0.5, abs=1e-12)


def test_unlinked_group_is_found_at_its_offset_position_and_averaged_at_its_gps_one() -> None:
    """A flight 4 m east of the map (offset -4 m) joins the map's group; the mean is +2 m."""
    g = GlobalGroups()
    g.merge(_closed([(0.0, 0.0, 0, 5, -1)]), T_D_M, T_F)
    # Without the offset the 4 m gap exceeds T_d and a duplicate starts.
    dup = GlobalGroups()
    dup.merge(_closed([(0.0, 0.0, 0, 5, -1)]), T_D_M, T_F)
    dup.merge(_closed([(4.0, 0.0, 0, 5, -1)]), T_D_M, T_F)
    assert len(dup) == 2
    g.merge(_closed([(4.0, 0.0, 0, 5, -1)]), T_D_M, T_F, offset_xy_m=(-4.0, 0.0))
    assert len(g) == 1
    assert int(g.count[0]) == 2
    assert g.xyz_m[0, 0] == pytest.approx(2.0, abs=1e-12)


def test_new_ground_is_placed_in_the_map_frame() -> None:
    """A group with no counterpart starts at GPS position + offset: (30+(-4), 7+1) m."""
    g = GlobalGroups()
    g.merge(_closed([(0.0, 0.0, 0, 5, -1)]), T_D_M, T_F)
    g.merge(_closed([(30.0, 7.0, 1, 5, -1)]), T_D_M, T_F, offset_xy_m=(-4.0, 1.0))
    assert len(g) == 2
    assert g.xyz_m[1, :2] == pytest.approx([26.0, 8.0], abs=1e-12)
    assert g.xyz_m[0, :2] == pytest.approx([0.0, 0.0], abs=1e-12)


def test_eight_flights_average_to_the_mean_of_their_biases() -> None:
    """Eight flights with known biases: the group sits at the truth plus their mean bias."""
    rng = np.random.default_rng(5)
    bias = rng.normal(0.0, 1.5, (8, 2))
    true = np.array([50.0, -20.0])
    g = GlobalGroups()
    for k in range(8):
        # Each flight passes twice: two stable groups, each its own GPS draw.
        for extra in (0.0, 0.2):
            x, y = true + bias[k] + extra
            g.merge(_closed([(x, y, 3, 10, 0 if len(g) else -1)]), T_D_M, T_F)
    assert int(g.count[0]) == 16
    assert g.xyz_m[0, :2] == pytest.approx(true + bias.mean(axis=0) + 0.1, abs=1e-9)


def test_counts_survive_persistence_so_later_flights_weigh_in_correctly() -> None:
    """Mean 2 m over 2 votes, saved and loaded, plus a 5 m vote is (2*2 + 5)/3 = 3 m."""
    g = GlobalGroups()
    g.merge(_closed([(1.0, 0.0, 0, 5, -1)]), T_D_M, T_F)
    g.merge(_closed([(3.0, 0.0, 0, 5, 0)]), T_D_M, T_F)
    h = GlobalGroups.from_columns(g.to_columns())
    h.merge(_closed([(5.0, 0.0, 0, 5, 0)]), T_D_M, T_F)
    assert int(h.count[0]) == 3
    assert h.xyz_m[0, 0] == pytest.approx(3.0, abs=1e-9)


def test_groups_touched_after_the_flight_stay_linkable() -> None:
    """Only the flight's own recent past is excluded: a group updated later is a candidate."""
    g = GlobalGroups()
    g.merge(_closed([(0.0, 0.0, 0, 5, -1)]), T_D_M, T_F, t=100.0)
    q, d = np.array([[0.2, 0.0]]), _desc(0)[None, :]
    # Aligning at t = 98 s: 100 s is in the future of this flight (a newer map).
    assert g.link(q, d, 2.0, T_F, before_t=78.0, after_t=98.0).tolist() == [0]
    # Aligning at t = 105 s: updated 5 s ago, still held by a stable group.
    assert g.link(q, d, 2.0, T_F, before_t=85.0, after_t=105.0).tolist() == [-1]


def test_prune_map_remaps_kept_groups_and_keeps_the_protected_ones() -> None:
    """Three groups in one 2 m cell, one kept per cell: the most seen and the held one stay."""
    g = GlobalGroups()
    g.merge(_closed([(0.1, 0.1, 0, 5, -1), (0.5, 0.5, 1, 5, -1), (1.5, 1.5, 2, 5, -1)]), 0.1, T_F)
    g.merge(_closed([(0.5, 0.5, 1, 5, 1)]), 0.1, T_F)  # group 1 now has 2 votes
    remap = g.prune_map(2.0, 1, protect=np.array([2]))
    assert remap.tolist() == [-1, 0, 1]
    assert len(g) == 2
    assert g.count.tolist() == [2, 1]
    assert g.xyz_m[1, :2] == pytest.approx([1.5, 1.5])
