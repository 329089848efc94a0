"""Real partitions: drone hosts in separate network namespaces, real Zenoh sessions bound to
their own addresses, the partition made by taking links down. Each host runs the agent's
coordination stack (tests/partition/hosts.py); the tests drive its inspections."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from tests.partition.netns import LabUnavailable, NetnsLab, check_lab_possible

pytestmark = [pytest.mark.slow, pytest.mark.netns]

Statuses = dict[str, dict[str, Any]]


@pytest.fixture(scope="module")
def lab_possible() -> None:
    try:
        check_lab_possible()
    except LabUnavailable as exc:
        pytest.skip(f"network-namespace lab unavailable: {exc}")


@pytest.fixture
def lab_dir(tmp_path: Path, lab_possible: None) -> Iterator[Path]:
    yield tmp_path


def sees(statuses: Statuses, groups: list[set[str]]) -> bool:
    """Each host reaches exactly the other members of its group."""
    return all(set(statuses[d]["peers"]) == g - {d} for g in groups for d in g)


def agreed(statuses: Statuses, members: set[str] | None = None) -> bool:
    chosen = [s for d, s in statuses.items() if members is None or d in members]
    return bool(chosen[0]["digest"]) and len({s["digest"] for s in chosen}) == 1


def side_owns_all_it_knows(statuses: Statuses, side: set[str]) -> bool:
    return all(
        set(statuses[d]["owners"]) == set(statuses[d]["remaining"])
        and set(statuses[d]["owners"].values()) <= side for d in side)


def captures(status: dict[str, Any]) -> set[tuple[str, str]]:
    return {(w, d) for w, drones in status["inspections"].items() for d in drones}


def rejoined(status: dict[str, Any], before: set[str]) -> bool:
    """An auction not known before, over the whole fleet, has been agreed."""
    return any(a[0] not in before and len(a[2]) == len(status["peers"]) + 1
               for a in status["auctions"])


def start_fleet(lab: NetnsLab, policy: str, waypoints: int, grace_s: float = 60.0) -> None:
    everyone = set(lab.number)
    for drone in lab.number:
        lab.start_host(drone, policy=policy, grace_s=grace_s)
    lab.wait(lambda s: sees(s, [everyone]), 60, "every host to reach every other")
    next(iter(lab.hosts.values())).send(op="mission", waypoints=waypoints)
    lab.wait(lambda s: agreed(s) and all(st["auctions"] for st in s.values()), 30,
             "the mission to be allocated and known to all")


def finish(lab: NetnsLab) -> Statuses:
    """Everyone inspects its route to the end; the final statuses, all agreed."""
    def done(s: Statuses) -> bool:
        if agreed(s) and not any(st["remaining"] for st in s.values()):
            return True
        for host in lab.hosts.values():
            host.send(op="inspect", n=5)
        return False

    lab.wait(done, 60, "every waypoint inspected and all knowledge bases equal")
    return {d: h.latest() for d, h in lab.hosts.items()}


def test_a_3_2_split_by_a_cut_trunk_keeps_both_sides_working_and_merges_on_restore(
    lab_dir: Path,
) -> None:
    side_a, side_b = {"1", "2", "3"}, {"4", "5"}
    with NetnsLab({"A": sorted(side_a), "B": sorted(side_b)}, lab_dir) as lab:
        start_fleet(lab, "optimistic", waypoints=20)
        lab.set_trunk("A", "B", up=False)
        # Within the lease (0.5 s) plus scheduling slack. Hosts of side B lose three links at
        # once: on Zenoh's default two receive workers the third waited 10 s (see
        # swarmlink.zenoh_config.prepare_runtime).
        lab.wait(lambda s: sees(s, [side_a, side_b]), 5, "each side to lose the other")
        lab.wait(lambda s: side_owns_all_it_knows(s, side_a)
                 and side_owns_all_it_knows(s, side_b), 20,
                 "each side to take over all the work it knows of")
        for host in lab.hosts.values():
            host.send(op="inspect", n=2)
        lab.wait(lambda s: agreed(s, side_a) and agreed(s, side_b)
                 and not agreed(s), 20, "each side to agree within itself, not across")
        split = {d: h.latest() for d, h in lab.hosts.items()}
        made = set().union(*(captures(s) for s in split.values()))

        lab.set_trunk("A", "B", up=True)
        lab.wait(lambda s: sees(s, [side_a | side_b]) and agreed(s), 60,
                 "the sides to meet again and merge")
        merged = {d: h.latest() for d, h in lab.hosts.items()}
        for drone, status in merged.items():
            assert made <= captures(status), f"host {drone} lost captures from the split"
        before = {a[0] for s in split.values() for a in s["auctions"]}
        lab.wait(lambda s: agreed(s) and (rejoined(s["1"], before) or not s["1"]["remaining"]),
                 30, "one auction over the merged fleet")

        final = finish(lab)
        assert all(not s["remaining"] and not s["retired"] for s in final.values())
        assert set(final["1"]["inspections"]) == set(final["5"]["inspections"])


def test_a_host_cut_off_alone_keeps_working_and_merges_back(lab_dir: Path) -> None:
    with NetnsLab({"A": ["1", "2", "3"]}, lab_dir) as lab:
        start_fleet(lab, "conservative", waypoints=12, grace_s=2.0)
        lab.set_port("3", up=False)
        lab.wait(lambda s: sees(s, [{"1", "2"}, {"3"}]), 5, "host 3 and the others apart")
        lab.wait(lambda s: side_owns_all_it_knows(s, {"3"}), 20,
                 "host 3 to take all it knows of once the grace is over")
        lab.hosts["3"].send(op="inspect", n=3)
        lab.wait(lambda s: len(captures(s["3"]) - captures(s["1"])) == 3, 20,
                 "host 3 to inspect on its own")
        alone = captures(lab.hosts["3"].latest()) - captures(lab.hosts["1"].latest())

        lab.set_port("3", up=True)
        before = {a[0] for h in lab.hosts.values() for a in h.latest()["auctions"]}
        lab.wait(lambda s: sees(s, [{"1", "2", "3"}]) and agreed(s), 60,
                 "host 3 to rejoin and merge")
        lab.wait(lambda s: agreed(s) and (rejoined(s["3"], before) or not s["3"]["remaining"]),
                 30, "one auction over the merged fleet, host 3 in it")
        for drone in ("1", "2"):
            status = lab.hosts[drone].latest()
            assert alone <= captures(status)
            assert "3" not in status["retired"]
        final = finish(lab)
        assert all(not s["remaining"] for s in final.values())
