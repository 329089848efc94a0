"""What an offline auction run is asked to do: the plant, the drones and when any of them die."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import msgspec

from auction.model import Participant, Waypoint, drone_order_key, sort_drones
from auction.registry import DEFAULT_COST, DEFAULT_PLUGIN
from auction.run import CoreConfig
from auction.scope import Scope
from auction.sortie_clock import SortieTerms
from survey.launch_sites import LaunchSite

Transport = Literal["inproc", "zenoh"]
KillAt = int | Literal["start", "digest", "agreed"]
KILL_MOMENTS = ("start", "digest", "agreed")
DRONE_PREFIX = "d"
"""An offline run's drones are d1..dN."""


@dataclass(frozen=True)
class RunRequest:
    """One offline auction. `kills` maps a drone to when it dies: a round number (on receiving
    a bid of that round), "start" (as it joins the auction: an initiator right after sending
    its StartAuction), "digest" (on receiving the first digest: agreement under way) or
    "agreed" (right after it agreed)."""

    waypoints: tuple[Waypoint, ...]
    drones: tuple[Participant, ...]
    plugin: str = DEFAULT_PLUGIN
    cost: str = DEFAULT_COST
    starters: tuple[str, ...] = ()
    kills: tuple[tuple[str, KillAt], ...] = ()
    scope: Scope = "orphaned"
    core: CoreConfig = field(default_factory=CoreConfig)
    timeout_s: float = 120.0
    lease_ms: int = 1000
    sorties: SortieTerms | None = None
    """With battery swaps: routes are priced as flown in sorties (`auction.sortie_clock`)."""

    @property
    def first_starters(self) -> tuple[str, ...]:
        return self.starters or (sort_drones(d.id for d in self.drones)[0],)


def fleet_at(launch: tuple[float, float], n: int, **state: Any) -> tuple[Participant, ...]:
    """`n` drones d1..dn at `launch` (state: battery_pct, speed_m_s, ... for every drone)."""
    return tuple(msgspec.structs.replace(Participant(f"{DRONE_PREFIX}{i + 1}", launch[0],
                                                     launch[1]), **state)
                 for i in range(n))


def fleet_at_sites(assigned: Sequence[LaunchSite], prefix: str = "",
                   **state: Any) -> tuple[Participant, ...]:
    """Every drone of `assigned` (`survey.launch_sites.assign_drones`' sites) at its site,
    its home there, in the fleet's order (ids: `prefix` + the site's drone id)."""
    drones = [(d, site) for site in assigned for d in site.drones]
    return tuple(msgspec.structs.replace(
        Participant(f"{prefix}{d}", site.lat, site.lon, home=(site.lat, site.lon, 0.0)), **state)
        for d, site in sorted(drones, key=lambda pair: drone_order_key(pair[0])))


def fleet_spread(waypoints: Sequence[Waypoint], n: int, **state: Any) -> tuple[Participant, ...]:
    """`n` drones d1..dn on the ground spread over the plant: drone i below waypoint i*M/n
    (as drones already out at a re-auction would be)."""
    if not waypoints:
        raise ValueError("no waypoints to spread the drones over")
    m = len(waypoints)
    return tuple(msgspec.structs.replace(
        Participant(f"d{i + 1}", waypoints[i * m // n].lat, waypoints[i * m // n].lon), **state)
        for i in range(n))
