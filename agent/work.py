"""A mission's work as the auction prices it and the executor flies it, sans-IO.

Each work item is an auction `Waypoint`: a point as it is; a pass as the stretch still to
fly, from its first to its last uncovered capture (`MissionState.remaining_stretch`), so a
partly done pass is priced and flown for what is left of it, each end moved out along the
line by the run-up (`RUN_UP_M`): the item's ends are where the drone starts its run-up, so
what the auction prices is what the drone flies. Which way a pass is flown is
`auction.passes.pass_directions`, the rule the auction prices: the executor asks it from
where the drone is.

A route's time counts legs at the cruise speed and passes at their own (slower) speed
(`route_seconds`, the executor's battery check). The auction prices distance at one speed
per drone: for pass work a participant states the slowest pass speed of the work
(`work_speed_m_s`) and a reserve raised by the landing margin the executor keeps
(`promise_reserve_pct`), so every route the auction deems within a battery is one the
executor deems flyable: passes are priced as flown, legs and the way home at a speed
slower than they are flown.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from agent.coverage import plan_geometry
from agent.kb.state import MissionState
from auction.geo import LocalFrame
from auction.model import Waypoint
from auction.passes import flown_path, pass_directions

RUN_UP_M = 6.0
"""Straight flight at the pass's speed and heading before its first capture: the vehicle
is at speed and on the line when it shoots."""
RUN_OUT_M = 3.0
"""The pass's leg ends this far beyond its last capture, so that capture is passed at speed
instead of while braking (within the item's end, RUN_UP_M beyond it)."""
BATTERY_LANDING_MARGIN_S = 60.0
"""Flight time the executor keeps for descent and landing (vehicle seconds)."""


def work_item(state: MissionState, item: str) -> Waypoint:
    """The auction's view of one work item (see the module docstring). A pass with nothing
    left is its whole length (it is not auctioned: it is done)."""
    target = state.waypoints[item]
    if item not in state.passes or state.spec is None:
        return Waypoint(item, target.lat, target.lon, 0.0)
    planned = state.passes[item]
    first, last = state.remaining_stretch(item) or (0, planned.captures - 1)
    geometry = plan_geometry(state.spec)
    points = geometry.capture_points(item)
    along = geometry.passes[item].direction * RUN_UP_M
    lat0, lon0 = geometry.lat_lon(points[first] - along)
    lat1, lon1 = geometry.lat_lon(points[last] + along)
    return Waypoint(item, lat0, lon0, 0.0, end=(lat1, lon1, 0.0))


def work_items(state: MissionState, items: Sequence[str]) -> list[Waypoint]:
    return [work_item(state, w) for w in items]


def enters_by_end(state: MissionState, position: tuple[float, float],
                  item: str) -> bool:
    """Whether the drone at `position` (lat, lon) flies `item` from its stretch's last
    capture back to its first (the direction rule)."""
    return pass_directions((position[0], position[1], 0.0), [work_item(state, item)])[0]


def route_seconds(state: MissionState, position: tuple[float, float], route: Sequence[str],
                  home: tuple[float, float] | None, *, cruise_m_s: float,
                  hover_s: float) -> float:
    """Seconds to fly `route` from `position` (lat, lon) and then home: legs (to each pass's
    run-up) at the cruise speed, each pass's stretch with its run-up and run-out at the
    pass's speed, a hover of `hover_s` at each point."""
    items = work_items(state, route)
    start = (position[0], position[1], 0.0)
    frame = LocalFrame(*start)
    points = flown_path(frame, start, items)
    seconds, at = 0.0, 1
    for item in items:
        seconds += float(np.linalg.norm(points[at] - points[at - 1])) / cruise_m_s
        if item.end is None:
            seconds += hover_s
            at += 1
            continue
        along = float(np.linalg.norm(points[at + 1] - points[at])) - RUN_UP_M + RUN_OUT_M
        seconds += along / state.passes[item.id].speed_m_s
        at += 2
    if home is not None:
        back = frame.to_enu([home[0]], [home[1]], [0.0])[0]
        seconds += float(np.linalg.norm(back - points[-1])) / cruise_m_s
    return seconds


def work_speed_m_s(state: MissionState, items: Sequence[str], cruise_m_s: float) -> float:
    """The speed a participant states for `items`: the slowest pass's (passes are priced as
    they are flown, the legs between them slower than they are flown), `cruise_m_s` when the
    items are all points."""
    speeds = [state.passes[w].speed_m_s for w in items if w in state.passes]
    return min([cruise_m_s, *speeds]) if speeds else cruise_m_s


def promise_reserve_pct(reserve_pct: float, endurance_s: float) -> float:
    """The reserve a participant states for pass work: the config's plus the landing margin
    the executor keeps (so a route the auction gives is one the executor keeps)."""
    return min(100.0, reserve_pct + 100.0 * BATTERY_LANDING_MARGIN_S / endurance_s)
