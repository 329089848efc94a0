"""Messages and bytes per drone per minute from the agents' own counters: only what was sent
during the mission, an incarnation started later from its start, heartbeats as a type."""

from __future__ import annotations

from typing import Any

from agent.link_stats import HEARTBEAT_TYPE, link_record
from fleetsim.link_load import link_load


def record(drone: str, incarnation: int, started: float, written: float, *,
           sent: dict[str, tuple[int, int]], beats: tuple[int, int] = (0, 0)) -> dict[str, Any]:
    stats = {"peers": ["x"], "heartbeats": {"sent": beats[0], "bytes_sent": beats[1],
                                            "delivered": 0},
             "types": {name: {"sent": m, "bytes_sent": b, "delivered": 0, "dropped": {}}
                       for name, (m, b) in sent.items()}}
    return link_record(stats, drone, incarnation, started, written)


def test_only_the_traffic_after_the_baseline_counts_per_drone_minute() -> None:
    baseline = [record("1", 0, 0.0, 30.0, sent={"mission.status": (100, 40_000)},
                       beats=(120, 1200))]
    final = [
        record("1", 0, 0.0, 150.0, sent={"mission.status": (220, 88_000)}, beats=(600, 6000)),
        # restarted during the mission: everything it sent counts, from its start
        record("2", 1, 90.0, 150.0,
               sent={"mission.status": (60, 24_000), "mission.facts": (3, 900)}),
    ]
    load = link_load(baseline, final)
    assert load["link_drone_minutes"] == 3.0  # 120 s of drone 1 and 60 s of drone 2
    status = load["link_by_type"]["mission.status"]
    assert status == {"messages_per_drone_min": 60.0, "bytes_per_drone_min": 24_000}
    assert load["link_by_type"][HEARTBEAT_TYPE]["messages_per_drone_min"] == 160.0
    assert load["messages_per_drone_min"] == round((120 + 60 + 3 + 480) / 3.0, 1)
    assert load["bytes_per_drone_min"] == round((48_000 + 24_000 + 900 + 4800) / 3.0)
    assert next(iter(load["link_by_type"])) == "mission.status"  # the heaviest type first


def test_no_time_on_the_link_gives_no_rate() -> None:
    same = [record("1", 0, 0.0, 10.0, sent={"mission.status": (1, 400)})]
    assert link_load(same, same)["messages_per_drone_min"] is None
