"""Re-auction scope: what a re-auction covers after a drone is lost or hands off, and how its
result combines with the routes the survivors already hold.

* `orphaned` (the paper's §III-C): only the lost drones' unfinished waypoints (and any
  remaining waypoint nobody holds) are auctioned. Survivors keep their routes and bid from
  the end of them, with the battery those routes will use already spent and their length as
  `committed_m` (so a makespan-aware plugin gives less to a drone that is busy longer); what
  they win is appended. Few messages, small disruption; existing routes are not revisited.
* `remaining` (the paper's abstract): every remaining waypoint is auctioned again among the
  survivors from where they are now; the result replaces every route. More messages, a
  fresh allocation for the whole rest of the mission.

The benchmark (`bench/bench_auction.py`) reports which one gives the shorter mission.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass
from typing import Literal, get_args

import msgspec
import numpy as np

from auction.geo import LocalFrame
from auction.model import Assignment, Participant, Waypoint
from auction.passes import pass_directions, route_length_m

Scope = Literal["orphaned", "remaining"]
SCOPES: tuple[str, ...] = get_args(Scope)


@dataclass(frozen=True)
class ReauctionPlan:
    """The auction to run: its waypoints and its participants (positions to bid from)."""

    scope: Scope
    waypoints: list[Waypoint]
    participants: list[Participant]


def _route_end(
    drone: Participant, route: Sequence[str], by_id: Mapping[str, Waypoint]
) -> Participant:
    """`drone` moved to where `route` ends (the far end of a last pass, by the direction
    rule), its battery reduced by the flight there."""
    stops = [by_id[w] for w in route if w in by_id]
    if not stops:
        return drone
    here = (drone.lat, drone.lon, drone.alt_m)
    frame = LocalFrame(*here)
    flown = route_length_m(frame, here, stops)
    spent_pct = 100.0 * flown / (drone.endurance_s * drone.speed_m_s)
    last = stops[-1]
    if last.end is not None and not pass_directions(here, stops)[-1]:
        end = last.end
    else:
        end = (last.lat, last.lon, last.alt_m)
    return msgspec.structs.replace(
        drone, lat=end[0], lon=end[1], alt_m=end[2],
        battery_pct=float(np.clip(drone.battery_pct - spent_pct, 0.0, 100.0)),
        home=drone.home_position, committed_m=min(drone.committed_m + flown, 1e7),
    )


def plan_reauction(
    scope: Scope,
    remaining: Sequence[Waypoint],
    routes: Mapping[str, Sequence[str]],
    survivors: Sequence[Participant],
    lost: Collection[str] = (),
) -> ReauctionPlan:
    """The re-auction for `scope`.

    `remaining`: waypoints not yet inspected; `routes`: each drone's remaining route in visit
    order (inspected waypoints left out); `survivors`: the active drones, where they are now;
    `lost`: the drones whose work is orphaned (lost, or handing off).
    """
    if scope not in SCOPES:
        raise ValueError(f"scope {scope!r} must be one of {SCOPES}")
    if scope == "remaining":
        return ReauctionPlan(scope, list(remaining), list(survivors))
    keep = {d.id for d in survivors} - set(lost)
    held = {w for d, r in routes.items() if d in keep for w in r}
    orphans = [w for w in remaining if w.id not in held]
    by_id = {w.id: w for w in remaining}
    bidders = [_route_end(d, routes.get(d.id, ()), by_id) if d.id in keep else d
               for d in survivors if d.id in keep]
    return ReauctionPlan(scope, orphans, bidders)


def merge_routes(
    scope: Scope,
    routes: Mapping[str, Sequence[str]],
    result: Assignment,
    lost: Collection[str] = (),
) -> dict[str, tuple[str, ...]]:
    """Every drone's route after the re-auction `result` (lost drones get none)."""
    if scope == "remaining":
        return {d: tuple(r) for d, r in result.routes.items()}
    merged = {d: tuple(r) for d, r in routes.items() if d not in lost}
    for drone, won in result.routes.items():
        merged[drone] = merged.get(drone, ()) + tuple(won)
    return merged
