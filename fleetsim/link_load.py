"""What the drones sent over SwarmLink during the mission, per drone per minute, from the
agents' own counters (`agent/link_stats.py`): each incarnation's record at the mission's start
(the baseline) and at the end; an incarnation started later counts from its start.

Minutes are wall minutes of each incarnation on the link, so at a speed-up X the traffic the
mission paces (status, facts, captures, auctions) comes X times as often as in the field,
while the link's own (heartbeats, digests) keeps its wall rate. *sans-IO*.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

Record = Mapping[str, Any]
SECONDS_PER_MINUTE = 60.0


def _key(record: Record) -> tuple[str, int]:
    return (str(record.get("drone_id")), int(record.get("incarnation", 0)))


def _counts(record: Record) -> dict[str, tuple[int, int]]:
    return {name: (int(t.get("messages", 0)), int(t.get("bytes", 0)))
            for name, t in record["sent"].items()}


def link_load(baseline: Iterable[Record], final: Iterable[Record]) -> dict[str, Any]:
    """`messages_per_drone_min`, `bytes_per_drone_min`, `link_drone_minutes` and, per message
    type, `link_by_type` {type: {messages_per_drone_min, bytes_per_drone_min}}."""
    before = {_key(r): r for r in baseline}
    minutes = 0.0
    totals: dict[str, list[int]] = {}
    for record in final:
        start = before.get(_key(record))
        since = float(start["written_at"]) if start else float(record["started_at"])
        minutes += max(0.0, float(record["written_at"]) - since) / SECONDS_PER_MINUTE
        earlier = _counts(start) if start else {}
        for name, (messages, size) in _counts(record).items():
            was = earlier.get(name, (0, 0))
            total = totals.setdefault(name, [0, 0])
            total[0] += messages - was[0]
            total[1] += size - was[1]
    if minutes <= 0.0:
        return {"messages_per_drone_min": None, "bytes_per_drone_min": None,
                "link_drone_minutes": 0.0, "link_by_type": {}}
    by_type = {
        name: {"messages_per_drone_min": round(m / minutes, 1),
               "bytes_per_drone_min": round(b / minutes)}
        for name, (m, b) in sorted(totals.items(), key=lambda kv: -kv[1][1])
    }
    return {
        "messages_per_drone_min": round(sum(m for m, _ in totals.values()) / minutes, 1),
        "bytes_per_drone_min": round(sum(b for _, b in totals.values()) / minutes),
        "link_drone_minutes": round(minutes, 2),
        "link_by_type": by_type,
    }
