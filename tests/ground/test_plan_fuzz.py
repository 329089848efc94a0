"""Thousands of mutated plan texts (GeoJSON, CSV, QGC .plan): each ends as waypoints the fleet
accepts or as one bounded PlanError line; never another exception, never a partial plan."""

from __future__ import annotations

import json
import random

import msgspec

from agent.kb.facts import Target
from auction.messages import MAX_WAYPOINTS
from auction.model import Waypoint as AuctionWaypoint
from ground.plan_file import PlanError, parse_plan
from tests.fuzz_text import mutate_text

INPUTS = 5000
MESSAGE_MAX = 400

SEEDS: dict[str, str] = {
    ".geojson": json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "id": "p1", "properties": {"alt_m": 20},
         "geometry": {"type": "Point", "coordinates": [8.0, 47.0]}},
        {"type": "Feature", "properties": {"id": "R7"},
         "geometry": {"type": "LineString", "coordinates": [[8.0, 47.1, 25], [8.001, 47.1]]}},
    ]}, indent=1),
    ".csv": "id,lat,lon,alt_m\nw1,47.0,8.0,30\nw2,47.1,8.1\n# note\nw3,\"47.2\",8.2,\n",
    ".plan": json.dumps({"fileType": "Plan", "version": 1, "mission": {"items": [
        {"type": "SimpleItem", "command": 22, "doJumpId": 1, "params": [0] * 7},
        {"type": "SimpleItem", "command": 16, "doJumpId": 2,
         "params": [0, 0, 0, None, 47.5, 8.5, 25]},
        {"type": "SimpleItem", "command": 16, "doJumpId": "x",
         "params": [0, 0, 0, None, 47.6, 8.5, 30]},
    ]}}, indent=4),
}
PIECES = ["[", "]", "{", "}", '"', ",", ":", "-", "1e999", "NaN", "9" * 60, "x" * 70, "\x00",
          "\ufeff", "\n", "null", "true", '"id"', '"coordinates"', '"LineString"', "[" * 40,
          "]" * 40, '"Feature"', "16", "\\u0000", "\u00e9", '"' + "y" * 200 + '"', ";", "\r"]


def check_accepted(points: list[Target]) -> None:
    """What a plan returns is what the fleet takes: its own types decode it."""
    assert 0 < len(points) <= MAX_WAYPOINTS
    assert len({p.id for p in points}) == len(points)
    for p in points:
        msgspec.convert(msgspec.to_builtins(p), Target)
        msgspec.convert(msgspec.to_builtins(p.to_auction(20.0)), AuctionWaypoint)


def test_mutated_plans_are_waypoints_the_fleet_takes_or_one_bounded_line() -> None:
    rng = random.Random(2026)
    outcomes = {"accepted": 0, "refused": 0}
    for _ in range(INPUTS):
        suffix, seed = rng.choice(list(SEEDS.items()))
        text = mutate_text(rng, seed, PIECES, "0123456789.-eE ,[]{}\"", changes=5)
        try:
            points = parse_plan(text, rng.choice((suffix, "")))
        except PlanError as exc:
            message = str(exc)
            assert "\n" not in message and len(message) <= MESSAGE_MAX, message[:500]
            outcomes["refused"] += 1
        else:
            check_accepted(points)
            outcomes["accepted"] += 1
    assert outcomes["accepted"] > INPUTS // 20 and outcomes["refused"] > INPUTS // 2, outcomes
