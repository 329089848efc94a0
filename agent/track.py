"""The flown track: positions sampled from telemetry to a CSV per mission, and distance flown."""

from __future__ import annotations

import asyncio
import csv
import math
import time
from collections.abc import Callable, Iterator
from pathlib import Path

from agent.vehicle import Vehicle

SAMPLE_SIM_S = 1.0
MIN_SAMPLE_WALL_S = 0.1
MIN_STEP_M = 0.5


class TrackRecorder:
    """Appends `time,lat,lon,rel_alt_m,in_air,heading_deg,work` rows to
    `<data_dir>/track.csv` while flying, about once per simulated second: the heading shows
    a pass flown at one, `work` names the pass being flown along (empty elsewhere). Each
    landing is one row with `in_air` 0 where the vehicle touched down, so a flight is the
    rows from a take-off (its first row) to its landing row."""

    def __init__(self, data_dir: Path, vehicle: Vehicle, time_scale: float = 1.0,
                 work: Callable[[], str] = lambda: "") -> None:
        self.path = data_dir / "track.csv"
        self.vehicle = vehicle
        self.work = work
        self.interval_s = max(MIN_SAMPLE_WALL_S, SAMPLE_SIM_S / time_scale)
        self.distance_m = 0.0
        self._last: tuple[float, float] | None = None

    async def run(self) -> None:
        new = not self.path.exists()
        with self.path.open("a", newline="") as handle:
            writer = csv.writer(handle)
            if new:
                writer.writerow(["time", "lat", "lon", "rel_alt_m", "in_air", "heading_deg",
                                 "work"])
            while True:
                await asyncio.sleep(self.interval_s)
                t = self.vehicle.telemetry
                if not (t.has_position and t.in_air):
                    if self._last is not None and t.has_position:  # just landed
                        writer.writerow([f"{time.time():.2f}", f"{t.lat:.7f}", f"{t.lon:.7f}",
                                         f"{t.rel_alt_m:.1f}", 0, "", ""])
                        handle.flush()
                    self._last = None
                    continue
                if self._last is not None:
                    step = t.distance_to(*self._last)
                    if step < MIN_STEP_M:
                        continue
                    self.distance_m += step
                self._last = (t.lat, t.lon)
                heading = f"{t.heading_deg:.1f}" if math.isfinite(t.heading_deg) else ""
                writer.writerow([f"{time.time():.2f}", f"{t.lat:.7f}", f"{t.lon:.7f}",
                                 f"{t.rel_alt_m:.1f}", int(t.in_air), heading, self.work()])
                handle.flush()


def _rows(path: Path) -> Iterator[dict[str, str]]:
    """The rows of a track file (none when there is no file)."""
    if not path.exists():
        return
    with path.open(newline="") as handle:
        yield from csv.DictReader(handle)


def _number(row: dict[str, str], key: str) -> float:
    """A row's finite number at `key`; ValueError when missing or unreadable."""
    value = float(row.get(key) or "nan")
    if not math.isfinite(value):
        raise ValueError(key)
    return value


def read_track(path: Path) -> list[tuple[float, float]]:
    """The (lat, lon) points of a track file, skipping unreadable rows."""
    points: list[tuple[float, float]] = []
    for row in _rows(path):
        try:
            points.append((_number(row, "lat"), _number(row, "lon")))
        except (TypeError, ValueError):
            continue
    return points


Flight = tuple[tuple[float, float], tuple[float, float] | None]
"""(lat, lon) of a flight's first row (its take-off) and of its landing (None: not landed)."""


def read_flights(path: Path) -> list[Flight]:
    """Each flight of a track file in order: where it took off and where it landed."""
    flights: list[Flight] = []
    first: tuple[float, float] | None = None
    for row in _rows(path):
        try:
            here = (_number(row, "lat"), _number(row, "lon"))
        except (TypeError, ValueError):
            continue
        if row.get("in_air") == "0":
            if first is not None:
                flights.append((first, here))
            first = None
        elif first is None:
            first = here
    if first is not None:
        flights.append((first, None))
    return flights


def read_pass_headings(path: Path) -> list[tuple[str, float]]:
    """(pass, heading) of each track row flown along a pass with a known heading."""
    samples: list[tuple[str, float]] = []
    for row in _rows(path):
        work = row.get("work") or ""
        try:
            heading = _number(row, "heading_deg")
        except (TypeError, ValueError):
            continue
        if work:
            samples.append((work, heading))
    return samples
