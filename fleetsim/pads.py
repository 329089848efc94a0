"""Where each simulated drone stands at its launch site: a site's drones on pads
`PAD_SPACING_M` apart eastwards from the site's point, in the order the site lists them (as
PX4's multi-vehicle SITL spaces its vehicles). A drone's pad is its stub's home: it takes off
there, PX4's return brings it back there, and the sortie model lands it there."""

from __future__ import annotations

from collections.abc import Iterable

from survey.geo import EnuFrame
from survey.launch_sites import LaunchSite

PAD_SPACING_M = 5.0


def pads(assigned: Iterable[LaunchSite]) -> dict[str, tuple[float, float]]:
    """Drone id -> (lat, lon) of its pad, from `survey.launch_sites.assign_drones`' sites."""
    out: dict[str, tuple[float, float]] = {}
    for site in assigned:
        frame = EnuFrame(site.lon, site.lat)
        spots = frame.to_lonlat([(k * PAD_SPACING_M, 0.0) for k in range(len(site.drones))])
        for drone, (lon, lat) in zip(site.drones, spots, strict=True):
            out[drone] = (float(lat), float(lon))
    return out

