"""A mission's work as the auction prices it and the executor flies it, sans-IO.

Each work item is an auction `Waypoint`: a point as it is; a pass as the stretch still to
fly, from its first to its last uncovered capture (`MissionState.remaining_stretch`), so a
partly done pass is priced and flown for what is left of it. Which way a pass is flown is
`auction.passes.pass_directions`, the rule the auction prices: the executor asks it from
where the drone is. A route's time counts legs at the cruise speed and passes at their own
(slower) speed, with the run-up before each pass; `work_speed_m_s` is the one speed an
auction participant states for work of that mix (the auction prices distance at one speed
per drone).
"""

from __future__ import annotations

import math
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
instead of while braking."""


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
    lat0, lon0 = geometry.lat_lon(points[first])
    lat1, lon1 = geometry.lat_lon(points[last])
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
    """Seconds to fly `route` from `position` (lat, lon) and then home: legs at the cruise
    speed, each pass's stretch (with its run-up and run-out) at the pass's speed, a hover of
    `hover_s` at each point."""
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
        along = float(np.linalg.norm(points[at + 1] - points[at])) + RUN_UP_M + RUN_OUT_M
        seconds += along / state.passes[item.id].speed_m_s
        at += 2
    if home is not None:
        back = frame.to_enu([home[0]], [home[1]], [0.0])[0]
        seconds += float(np.linalg.norm(back - points[-1])) / cruise_m_s
    return seconds


def work_speed_m_s(state: MissionState, items: Sequence[str], cruise_m_s: float) -> float:
    """The speed at which flying `items` takes as long as it does at its real speeds, for a
    participant's one speed: passes at their own speed, with a band's width of transit (the
    way to the next line over) and the run-up at cruise per pass; `cruise_m_s` when the
    items are all points. Lower than cruise for pass work, so the range a participant states
    in metres is the range its battery gives."""
    along = transit = seconds = 0.0
    for item in items:
        planned = state.passes.get(item)
        if planned is None:
            continue
        stretch = state.remaining_stretch(item) or (0, planned.captures - 1)
        length = (stretch[1] - stretch[0]) * planned.capture_spacing_m + RUN_UP_M + RUN_OUT_M
        hop = planned.band_m[1] - planned.band_m[0]
        along += length
        transit += hop
        seconds += length / planned.speed_m_s + hop / cruise_m_s
    if seconds <= 0.0 or not math.isfinite(seconds):
        return cruise_m_s
    return min(cruise_m_s, (along + transit) / seconds)
