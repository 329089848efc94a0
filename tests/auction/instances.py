"""Random auction instances for tests: waypoints on a coarse grid (so costs tie often) around a
fixed origin, drones at a common launch point or spread out."""

from __future__ import annotations

import random

from auction.model import Participant, Waypoint

ORIGIN = (47.3769, 8.5417)
DEG_PER_M_LAT = 1 / 111_320
DEG_PER_M_LON = 1 / 75_500


def offset(north_m: float, east_m: float) -> tuple[float, float]:
    return ORIGIN[0] + north_m * DEG_PER_M_LAT, ORIGIN[1] + east_m * DEG_PER_M_LON


def waypoints(
    rng: random.Random, m: int, grid_m: float = 10.0, size_m: float = 600.0
) -> list[Waypoint]:
    cells = int(size_m / grid_m)
    out = []
    for i in range(m):
        lat, lon = offset(rng.randrange(cells) * grid_m, rng.randrange(cells) * grid_m)
        out.append(Waypoint(f"w{i}", lat, lon, 20.0))
    return out


def drones(rng: random.Random, n: int, *, spread: bool) -> list[Participant]:
    out = []
    for i in range(n):
        if spread:
            lat, lon = offset(rng.randrange(0, 600, 50), rng.randrange(0, 600, 50))
        else:
            lat, lon = ORIGIN
        out.append(Participant(f"d{i + 1}", lat, lon, 0.0))
    return out


def passes(rng: random.Random, m: int, grid_m: float = 10.0, size_m: float = 600.0,
           points: float = 0.2) -> list[Waypoint]:
    """Random work: passes along either axis on the grid (5-120 m, so ends often tie and
    stretches meet end to end), a share `points` of them points."""
    cells = int(size_m / grid_m)
    out = []
    for i in range(m):
        north, east = rng.randrange(cells) * grid_m, rng.randrange(cells) * grid_m
        lat, lon = offset(north, east)
        if rng.random() < points:
            out.append(Waypoint(f"p{i}", lat, lon, 20.0))
            continue
        length = rng.randrange(1, 13) * grid_m / 2
        along_north = rng.random() < 0.5
        end = offset(north + length, east) if along_north else offset(north, east + length)
        out.append(Waypoint(f"p{i}", lat, lon, 20.0, end=(end[0], end[1], 20.0)))
    return out
