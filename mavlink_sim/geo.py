"""Geodetic helpers for short distances: a local tangent plane around an origin.

Flight areas are a few kilometres at most, so an equirectangular projection is accurate to
centimetres there and costs a few multiplications per call in the 100 Hz loop.
"""

from __future__ import annotations

import math

EARTH_RADIUS_M = 6_378_137.0


def offset(lat_deg: float, lon_deg: float, north_m: float, east_m: float) -> tuple[float, float]:
    """The point `north_m`, `east_m` away from (`lat_deg`, `lon_deg`)."""
    dlat = math.degrees(north_m / EARTH_RADIUS_M)
    dlon = math.degrees(east_m / (EARTH_RADIUS_M * math.cos(math.radians(lat_deg))))
    return lat_deg + dlat, lon_deg + dlon


def north_east(lat0: float, lon0: float, lat: float, lon: float) -> tuple[float, float]:
    """North and east metres of (`lat`, `lon`) from the origin (`lat0`, `lon0`)."""
    north = math.radians(lat - lat0) * EARTH_RADIUS_M
    east = math.radians(lon - lon0) * EARTH_RADIUS_M * math.cos(math.radians(lat0))
    return north, east


def distance_m(lat1: float, lon1: float, lat2: float, lon2: float) -> float:
    """Horizontal distance between two nearby points."""
    north, east = north_east(lat1, lon1, lat2, lon2)
    return math.hypot(north, east)


def valid_lat_lon(lat: float, lon: float) -> bool:
    """True for a finite latitude in [-90, 90] and longitude in [-180, 180]."""
    return (
        math.isfinite(lat)
        and math.isfinite(lon)
        and -90.0 <= lat <= 90.0
        and -180.0 <= lon <= 180.0
    )
