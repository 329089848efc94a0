"""A StartAuction made ready to run: local frame, ENU coordinates, drone states, plugin."""

from __future__ import annotations

import hashlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import msgspec
import numpy as np
from numpy.typing import NDArray

from auction.costs import CostFunction, DroneState
from auction.geo import LocalFrame, south_west_corner
from auction.messages import StartAuction
from auction.model import AuctionId, Participant, Waypoint, sort_drones
from auction.passes import stack_ends
from auction.plugin import CostRegistry, PluginFactory, PluginRegistry


@dataclass(frozen=True)
class Spec:
    """Everything derived from one StartAuction that a run needs; the same at every drone
    except `my_state` (this drone's own state, which only shapes its own bids). `enu[i]` is
    waypoint i in ENU metres; `pass_ends[i]` its `end` (its own position for a point), or
    None when every waypoint is a point."""

    start: StartAuction
    hash: str
    participants: tuple[str, ...]
    waypoint_ids: tuple[str, ...]
    index: Mapping[str, int]
    enu: NDArray[np.float64]
    pass_ends: NDArray[np.float64] | None
    states: Mapping[str, DroneState]
    my_state: DroneState | None
    plugin: PluginFactory
    cost: CostFunction

    @property
    def auction_id(self) -> AuctionId:
        return self.start.auction

    @property
    def ends(self) -> NDArray[np.float64]:
        """Rows of (first end, second end), ENU metres: both alike for a point."""
        return stack_ends(self.enu, self.pass_ends)


def drone_state(frame: LocalFrame, p: Participant) -> DroneState:
    return DroneState(
        drone_id=p.id,
        position=frame.point(p.lat, p.lon, p.alt_m),
        home=frame.point(*p.home_position),
        battery_pct=p.battery_pct,
        speed_m_s=p.speed_m_s,
        endurance_s=p.endurance_s,
        reserve_pct=p.reserve_pct,
        committed_m=p.committed_m,
    )


def prepare(
    start: StartAuction,
    self_id: str,
    my_state: Participant | None,
    plugins: PluginRegistry,
    costs: CostRegistry,
) -> Spec:
    """Build the run's view of `start`; ValueError if this drone cannot take part (unknown
    plugin or cost function)."""
    factory = plugins.get(start.plugin)
    if factory is None:
        raise ValueError(f"unknown auction plugin {start.plugin!r} (known: {sorted(plugins)})")
    cost = costs.get(start.cost)
    if cost is None:
        raise ValueError(f"unknown cost function {start.cost!r} (known: {sorted(costs)})")
    frame = LocalFrame(*start.origin)
    wps = start.waypoints
    enu = frame.to_enu([w.lat for w in wps], [w.lon for w in wps], [w.alt_m for w in wps])
    enu.setflags(write=False)
    pass_ends = None
    if any(w.end is not None for w in wps):
        ends = [w.end_position for w in wps]
        pass_ends = frame.to_enu([e[0] for e in ends], [e[1] for e in ends], [e[2] for e in ends])
        pass_ends.setflags(write=False)
    states = {p.id: drone_state(frame, p) for p in start.participants}
    mine = states.get(self_id)
    if mine is not None and my_state is not None and my_state.id == self_id:
        mine = drone_state(frame, my_state)
    ids = tuple(w.id for w in wps)
    return Spec(
        start=start,
        hash=start.spec_hash(),
        participants=sort_drones(states),
        waypoint_ids=ids,
        index={w: i for i, w in enumerate(ids)},
        enu=enu,
        pass_ends=pass_ends,
        states=states,
        my_state=mine,
        plugin=factory,
        cost=cost,
    )


def default_origin(
    waypoints: Sequence[Waypoint], participants: Sequence[Participant]
) -> tuple[float, float, float]:
    """The south-west corner of every waypoint (both ends of a pass) and drone position, at
    0 m."""
    points = ([(w.lat, w.lon) for w in waypoints] + [(p.lat, p.lon) for p in participants]
              + [(w.end[0], w.end[1]) for w in waypoints if w.end is not None])
    lat, lon = south_west_corner(points)
    return (lat, lon, 0.0)


def validated(start: StartAuction) -> StartAuction:
    """`start` as a receiver would decode it: type constraints and check() applied; ValueError
    naming the problem otherwise."""
    try:
        decoded = msgspec.msgpack.decode(msgspec.msgpack.encode(start), type=StartAuction)
    except msgspec.ValidationError as exc:
        raise ValueError(f"invalid auction: {exc}") from None
    decoded.check()
    return decoded


def assignment_digest(
    auction_id: AuctionId,
    *,
    spec_hash: str,
    members: Sequence[str],
    excluded: Sequence[str],
    routes: Mapping[str, Sequence[str]],
    unassigned: Sequence[str],
) -> str:
    """SHA-256 over a canonical encoding of an assignment: what members compare to agree."""
    payload = msgspec.msgpack.encode(
        [auction_id, spec_hash, list(members), list(excluded),
         [[m, list(routes.get(m, ()))] for m in members], list(unassigned)]
    )
    return hashlib.sha256(payload).hexdigest()
