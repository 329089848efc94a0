"""The simulation's ground crews, sans-IO: K people at each launch site serve the drones
first come first served, S seconds a swap; each drone's sorties, landing battery and time on
the ground come from its vehicle's state."""

from __future__ import annotations

from fleetsim.crews import SiteCrews, SortieLog, SwapQueue


def test_one_crew_serves_the_drones_in_the_order_they_asked_one_at_a_time() -> None:
    queue = SwapQueue(crews=1, swap_time_s=60.0)
    queue.request("2", 10.0)
    queue.request("1", 12.0)
    queue.request("2", 13.0)  # asking again while waiting changes nothing
    assert queue.due(50.0) == []
    first = queue.due(70.0)
    assert [(r.drone_id, r.starts_at, r.done_at) for r in first] == [("2", 10.0, 70.0)]
    assert queue.due(100.0) == []  # the crew started on drone 1 at 70
    second = queue.due(130.0)
    assert [(r.drone_id, r.starts_at, r.done_at) for r in second] == [("1", 70.0, 130.0)]


def test_two_crews_swap_two_drones_at_once_and_a_third_waits() -> None:
    queue = SwapQueue(crews=2, swap_time_s=60.0)
    for drone in ("1", "2", "3"):
        queue.request(drone, 0.0)
    done = queue.due(60.0)
    assert sorted(r.drone_id for r in done) == ["1", "2"]
    assert {r.crew for r in done} == {0, 1}
    third = queue.due(120.0)
    assert [(r.drone_id, r.starts_at - r.requested_at) for r in third] == [("3", 60.0)]
    assert len(queue.done) == 3


def test_a_drone_swapped_is_not_queued_again_until_it_has_flown() -> None:
    queue = SwapQueue(crews=1, swap_time_s=60.0)
    queue.request("1", 0.0)
    assert [r.drone_id for r in queue.due(60.0)] == ["1"]
    queue.request("1", 61.0)  # its status still says it awaits a swap: it has one
    queue.request("2", 62.0)
    assert [r.drone_id for r in queue.due(122.0)] == ["2"]  # the crew did not swap "1" twice
    queue.flew("1")
    queue.request("1", 300.0)
    assert [(r.drone_id, r.starts_at) for r in queue.due(360.0)] == [("1", 300.0)]


def test_a_dead_drone_leaves_the_queue() -> None:
    queue = SwapQueue(crews=1, swap_time_s=60.0)
    queue.request("1", 0.0)
    queue.request("2", 0.0)
    queue.due(1.0)
    queue.cancel("1")
    assert [r.drone_id for r in queue.due(200.0)] == ["2"]


def test_each_site_s_crew_serves_its_own_drones() -> None:
    crews = SiteCrews(crews=1, swap_time_s=60.0,
                      site_of={"1": "west", "2": "west", "3": "east"})
    for drone in ("1", "2", "3"):
        crews.request(drone, 0.0)
    assert sorted(r.drone_id for r in crews.due(60.0)) == ["1", "3"]  # one at each site
    assert [(r.drone_id, r.starts_at) for r in crews.due(120.0)] == [("2", 60.0)]
    assert [r.drone_id for r in crews.done] == ["1", "3", "2"]


def test_the_sortie_log_counts_take_offs_landing_battery_and_ground_time() -> None:
    log = SortieLog()
    for at, in_air, pct in [(0, False, 100), (5, True, 99), (200, True, 40), (210, False, 38),
                            (280, False, 100), (290, True, 99), (480, False, 41)]:
        log.sample(float(at), in_air, float(pct))
    assert log.sorties == 2
    assert log.landing_pct == [38.0, 41.0]
    assert log.ground_time_s == 80.0
