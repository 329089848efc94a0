"""Launch sites, sans-IO: where a mission's drones take off, come back to between sorties and
land, and which drone is at which.

A plan carries its sites as GeoJSON Point features with `role: "launch"`, an optional `name`
and an optional `drones` list of the drone ids pinned to the site; `--launch LAT,LON` gives
them on the command line (`parse_lat_lon`: the one parser of LAT,LON in pvswarm). A mission
has at most `MAX_SITES`, each within `MAX_SITE_DISTANCE_M` of its work (`check_sites`), and a
drone is pinned to one site at most.

Which drone is at which site (`assign_drones`): the pinned drones at their sites; each site is
due `floor(N / S)` drones, the first `N mod S` sites one more (N drones, S sites, in site
order); the drones not pinned, in the fleet's order, fill the sites in site order up to what
each is still due. Without pins, drones 1..k are at the first site, the next ones at the
second: a site's drones are a contiguous run of ids, easy to label and to tell apart on the
pads, and the shares differ by one drone at most.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from survey.geo import EnuFrame

ROLE_LAUNCH = "launch"
MAX_SITES = 32
MAX_SITE_DISTANCE_M = 1000.0
"""A site farther than this from every item of its work is a typo, not a launch site."""
MISPLACED_M = 50.0
"""A drone standing farther than this from its site is likely at another one."""
MAX_NAME_CHARS = 64
MAX_DRONE_ID_CHARS = 64
LAT_LIMIT, LON_LIMIT = 90.0, 180.0
SITE_DECIMALS = 7


class LaunchSiteError(ValueError):
    """A launch site that cannot be used, with which and why (one line)."""


@dataclass(frozen=True)
class LaunchSite:
    """A place the drones take off from and land at: its name, WGS84 position and the drones
    pinned to it (or, once assigned, every drone at it, in the fleet's order)."""

    name: str
    lat: float
    lon: float
    drones: tuple[str, ...] = ()

    @property
    def lat_lon(self) -> tuple[float, float]:
        return self.lat, self.lon

    def describe(self) -> str:
        return f"{self.name} ({self.lat:.6f}, {self.lon:.6f})"

    def to_json(self) -> dict[str, Any]:
        """As the command line's summaries print it: name, lat, lon, drones."""
        return {"name": self.name, "lat": self.lat, "lon": self.lon, "drones": list(self.drones)}


def _lat_lon_problem(lat: float, lon: float) -> str:
    if not (math.isfinite(lat) and math.isfinite(lon)):
        return "not a finite latitude and longitude"
    if not (-LAT_LIMIT <= lat <= LAT_LIMIT and -LON_LIMIT <= lon <= LON_LIMIT):
        return "not a WGS84 latitude (-90..90) and longitude (-180..180)"
    return ""


def parse_lat_lon(text: str, option: str = "--launch") -> tuple[float, float]:
    """`LAT,LON` in degrees (WGS84), or LaunchSiteError naming the option and the text."""
    parts = text.split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        lat, lon = float(parts[0]), float(parts[1])
    except ValueError:
        raise LaunchSiteError(f"{option} {text!r}: expected LAT,LON in degrees") from None
    problem = _lat_lon_problem(lat, lon)
    if problem:
        raise LaunchSiteError(f"{option} {text!r}: {problem}")
    return lat, lon


def sites_from_options(texts: Iterable[str], option: str = "--launch"
                       ) -> tuple[LaunchSite, ...]:
    """One site per `--launch LAT,LON`, named launch-1, launch-2, ... in the order given."""
    return tuple(LaunchSite(f"launch-{k + 1}", *parse_lat_lon(text, option))
                 for k, text in enumerate(texts))


# ---- the plan file's features ----------------------------------------------------------


def site_feature(site: LaunchSite) -> dict[str, Any]:
    """A site as a GeoJSON Point feature ([lon, lat], RFC 7946)."""
    props: dict[str, Any] = {"role": ROLE_LAUNCH, "name": site.name}
    if site.drones:
        props["drones"] = list(site.drones)
    return {"type": "Feature",
            "geometry": {"type": "Point", "coordinates": [round(site.lon, SITE_DECIMALS),
                                                          round(site.lat, SITE_DECIMALS)]},
            "properties": props}


def _text(value: Any, what: str, limit: int, where: str) -> str:
    if isinstance(value, bool) or not isinstance(value, str | int):
        raise LaunchSiteError(f"{where}: {what} {str(value)[:24]!r} is not a string")
    text = str(value)
    if not 1 <= len(text) <= limit or not text.isprintable():
        raise LaunchSiteError(f"{where}: {what} {text[:24]!r} must be 1-{limit} printable "
                              "characters")
    return text


def site_from_feature(feature: Mapping[str, Any], where: str, index: int) -> LaunchSite:
    """The site of a `role: "launch"` feature (`index`: its place among the plan's sites, for
    the default name `launch-<index + 1>`)."""
    props = feature.get("properties") or {}
    geometry = feature.get("geometry")
    coords = geometry.get("coordinates") if isinstance(geometry, dict) else None
    if (not isinstance(geometry, dict) or geometry.get("type") != "Point"
            or not isinstance(coords, list) or len(coords) not in (2, 3)
            or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in coords)):
        raise LaunchSiteError(f"{where}: a launch site is a Point [lon, lat]")
    lon, lat = float(coords[0]), float(coords[1])
    problem = _lat_lon_problem(lat, lon)
    if problem:
        raise LaunchSiteError(f"{where}: launch site {coords!r}: {problem}")
    name = props.get("name")
    name = f"launch-{index + 1}" if name is None else _text(name, "name", MAX_NAME_CHARS, where)
    pinned = props.get("drones", [])
    if not isinstance(pinned, list):
        raise LaunchSiteError(f"{where}: drones must be a list of drone ids")
    drones = tuple(_text(d, "drone id", MAX_DRONE_ID_CHARS, where) for d in pinned)
    return LaunchSite(name, lat, lon, drones)


# ---- checks and assignment -------------------------------------------------------------


def check_sites(sites: Sequence[LaunchSite],
                work: Sequence[tuple[float, float]] = ()) -> None:
    """At most MAX_SITES sites, names used once, each drone pinned to one site, and every
    site within MAX_SITE_DISTANCE_M of some point of the `work` ((lat, lon); none: no
    distance check). LaunchSiteError names the site and the problem."""
    if len(sites) > MAX_SITES:
        raise LaunchSiteError(f"{len(sites)} launch sites: at most {MAX_SITES}")
    names: set[str] = set()
    pinned: dict[str, str] = {}
    for site in sites:
        if site.name in names:
            raise LaunchSiteError(f"launch site name {site.name!r} is used twice")
        names.add(site.name)
        for drone in site.drones:
            if drone in pinned:
                raise LaunchSiteError(f"drone {drone!r} is pinned to two launch sites "
                                      f"({pinned[drone]} and {site.name})")
            pinned[drone] = site.name
    if not work or not sites:
        return
    frame = EnuFrame(work[0][1], work[0][0])
    points = frame.to_enu([(lon, lat) for lat, lon in work])
    for site in sites:
        at = frame.to_enu([(site.lon, site.lat)])[0]
        nearest = float(np.min(np.linalg.norm(points - at, axis=1)))
        if nearest > MAX_SITE_DISTANCE_M:
            raise LaunchSiteError(
                f"launch site {site.describe()} is {nearest / 1000:.1f} km from the nearest "
                f"work of the plan (at most {MAX_SITE_DISTANCE_M:g} m): check its LAT,LON")


def assign_drones(sites: Sequence[LaunchSite], drone_ids: Sequence[str]
                  ) -> tuple[LaunchSite, ...]:
    """The sites with every drone at each (see the module docstring), `drone_ids` in the
    fleet's order. A pinned id that is not one of `drone_ids` is a LaunchSiteError."""
    if not sites:
        raise LaunchSiteError("no launch site to assign the drones to")
    check_sites(sites)
    fleet = set(drone_ids)
    for site in sites:
        unknown = [d for d in site.drones if d not in fleet]
        if unknown:
            raise LaunchSiteError(f"launch site {site.name} pins drone {unknown[0]!r}, which "
                                  f"is not one of the fleet's ({', '.join(drone_ids)})")
    n, count = len(drone_ids), len(sites)
    due = [n // count + (1 if k < n % count else 0) for k in range(count)]
    at: list[list[str]] = [list(s.drones) for s in sites]
    pinned = {d for s in sites for d in s.drones}
    free = iter(d for d in drone_ids if d not in pinned)
    for k in range(count):
        for _ in range(max(0, due[k] - len(at[k]))):
            drone = next(free, None)
            if drone is None:
                break
            at[k].append(drone)
    order = {d: i for i, d in enumerate(drone_ids)}
    return tuple(replace(site, drones=tuple(sorted(drones, key=order.__getitem__)))
                 for site, drones in zip(sites, at, strict=True))


def site_of(assigned: Iterable[LaunchSite]) -> dict[str, LaunchSite]:
    """Drone id -> its site, from `assign_drones`' result."""
    return {d: site for site in assigned for d in site.drones}


def misplaced(assigned: Iterable[LaunchSite], positions: Mapping[str, tuple[float, float]],
              tolerance_m: float = MISPLACED_M) -> list[tuple[str, LaunchSite, float]]:
    """(drone, its site, metres from it) of each drone whose position ((lat, lon), as it
    reports it on the ground) is more than `tolerance_m` from the site it is assigned to:
    what the crew is told before a mission leaves."""
    out: list[tuple[str, LaunchSite, float]] = []
    for drone, site in site_of(assigned).items():
        where = positions.get(drone)
        if where is None or not all(math.isfinite(v) for v in where):
            continue
        metres = metres_between(site.lat_lon, where)
        if metres > tolerance_m:
            out.append((drone, site, metres))
    return out


def metres_between(a: tuple[float, float], b: tuple[float, float]) -> float:
    """Ground metres between two (lat, lon) points of one site's neighbourhood."""
    east, north = EnuFrame(a[1], a[0]).to_enu([(b[1], b[0])])[0]
    return float(math.hypot(east, north))
