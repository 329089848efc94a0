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


def tired(rng: random.Random, n: int) -> list[Participant]:
    """Drones spread over 900 m with low, varied batteries and speeds, some with committed
    work: energy binds."""
    return [Participant(f"d{i + 1}", *offset(rng.uniform(0, 900), rng.uniform(0, 900)), 0.0,
                        battery_pct=rng.uniform(20.0, 100.0), speed_m_s=rng.uniform(4.0, 12.0),
                        endurance_s=rng.uniform(60.0, 400.0), reserve_pct=25.0,
                        committed_m=rng.choice([0.0, 150.0]))
            for i in range(n)]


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
