"""Builders for the live-view tests: a small mission, drone statuses and facts."""

from __future__ import annotations

from typing import Any

import msgspec

from agent.kb.facts import (
    AssignmentFact,
    AuctionRecord,
    DroneFact,
    Facts,
    InspectionFact,
    MissionSpec,
    RejectionFact,
    Target,
)
from agent.kb.state import MissionState
from agent.messages import DroneStatus

ORIGIN = (37.4419, -5.9876)
WAYPOINTS = tuple(
    Target(f"w{i}", ORIGIN[0] + 0.0001 * i, ORIGIN[1] + 0.0001 * (i % 2)) for i in range(6)
)


def spec(issued_at: float = 1000.0, name: str = "test plant") -> MissionSpec:
    return MissionSpec.create("fleet", name, issued_at, 20.0, WAYPOINTS)


def status(drone_id: str, mission_id: str, **fields: Any) -> DroneStatus:
    values: dict[str, Any] = {
        "drone_id": drone_id, "incarnation": 0, "mission_id": mission_id,
        "state": "inspecting 1/3", "battery_pct": 80.0, "lat": ORIGIN[0], "lon": ORIGIN[1],
        "rel_alt_m": 20.0, "in_air": True, "assigned": 2, "inspected": 1, "rejected": 0,
        "distance_m": 12.0, "digest": "d0", "sent_at": 1000.0, "heading_deg": 90.0,
        "work": "w1",
    }
    values.update(fields)
    return DroneStatus(**values)


def assignments(mission: MissionSpec, routes: dict[str, list[str]]) -> Facts:
    facts = [
        AssignmentFact(w, drone, "a1", 1, "1", 1, seq)
        for drone, route in routes.items() for seq, w in enumerate(route)
    ]
    record = AuctionRecord("a1", 1, "1", "mission start", tuple(sorted(routes)), "x", 1001.0)
    drones = tuple(DroneFact(d, 0) for d in routes)
    return Facts(mission.mission_id, assignments=tuple(facts), auctions=(record,), drones=drones)


def inspected(mission: MissionSpec, waypoint: str, drone: str, at: float = 1010.0) -> Facts:
    return Facts(mission.mission_id, inspections=(
        InspectionFact(waypoint, drone, f"{drone}-{waypoint}-ok", at),))


def rejected(mission: MissionSpec, waypoint: str, drone: str, capture: str,
             at: float = 1005.0) -> Facts:
    return Facts(mission.mission_id, rejections=(
        RejectionFact(waypoint, drone, capture, at, ("blur: sharpness 0.4 < 0.85",)),))


def merged(state: MissionState, facts: Facts) -> Facts:
    """Merge into `state` and return what was new, as the knowledge base reports it."""
    return state.merge(facts)


def roundtrip(doc: msgspec.Struct, kind: type[msgspec.Struct]) -> Any:
    """The document as a client decodes it from JSON, checked against its schema type."""
    return msgspec.json.decode(msgspec.json.encode(doc), type=kind)
