"""The crews' swap queue (`auction.crews`): a site's crews serve its drones first landed
first served, the crew free soonest taking the next swap; the auction tells the sites apart
by the homes its members state."""

from __future__ import annotations

import numpy as np

from auction.crews import SITE_RADIUS_M, CrewPool, crews_at_sites, sites_of_homes
from auction.exact import CM_PER_M


def test_the_crew_free_soonest_takes_the_next_swap_and_a_drone_waits_for_it() -> None:
    pool = CrewPool(2, 0.0)
    assert pool.serve(10.0, 60.0) == (10.0, 0)
    assert pool.serve(15.0, 60.0) == (15.0, 1)
    assert pool.free_at == 70.0
    assert pool.serve(20.0, 60.0) == (70.0, 0)  # both busy: waits for crew 0
    assert pool.serve(200.0, 60.0) == (200.0, 1)  # a crew idle since 75 starts at once


def test_each_site_has_its_own_crews_in_ticks_as_in_seconds() -> None:
    pools = crews_at_sites(1, 0, ["west", "east"])
    assert pools["west"].serve(5, 100) == (5, 0)
    assert pools["east"].serve(6, 100) == (6, 0)  # not behind the west site's drone
    assert pools["west"].serve(7, 100) == (105, 0)
    assert CrewPool(0, 0.0).serve(1.0, 1.0) == (1.0, 0)  # at least one person


def test_pads_in_a_row_are_one_site_and_a_site_200_m_away_is_another() -> None:
    pad_cm = 5 * CM_PER_M
    row = [(k * pad_cm, 0, 0) for k in range(12)]  # 55 m from the first pad to the last
    far = [(20_000 + k * pad_cm, 3_000, 0) for k in range(3)]
    homes = np.array([row[0], far[0], *row[1:], *far[1:]], dtype=np.int64)
    sites = sites_of_homes(homes)
    assert sites == [0, 1] + [0] * 11 + [1, 1]
    spread = np.array([(0, 0, 0), (round(2 * SITE_RADIUS_M * CM_PER_M), 0, 0)])
    assert sites_of_homes(spread) == [0, 1]
    assert sites_of_homes(np.zeros((0, 3), dtype=np.int64)) == []


def test_a_home_between_two_groups_joins_them_into_one_site() -> None:
    step = round(0.8 * SITE_RADIUS_M * CM_PER_M)
    homes = np.array([(0, 0, 0), (2 * step, 0, 0), (step, 0, 0)], dtype=np.int64)
    assert sites_of_homes(homes) == [0, 0, 0]
    assert sites_of_homes(homes[:2]) == [0, 1]
