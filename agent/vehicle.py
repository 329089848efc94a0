"""The vehicle seam: what the agent needs of a drone, whatever flies it.

`Vehicle` is the small protocol the executor, the track recorder and the stop manoeuvre
use; `agent/autopilot.py` implements it over MAVSDK (PX4 SITL, the stub autopilot, a real
drone) and `agent/testing.py` with a fake vehicle on a manual clock. `Telemetry` is the
latest state the vehicle reported (NaN until the first sample); `AutopilotError` is a
command the vehicle did not carry out.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import pymap3d


class AutopilotError(Exception):
    """A command the autopilot did not carry out, after retries; the message says why."""


@dataclass
class Telemetry:
    """The latest telemetry; NaN until the first sample arrives."""

    connected: bool = False
    lat: float = math.nan
    lon: float = math.nan
    abs_alt_m: float = math.nan
    rel_alt_m: float = math.nan
    home_lat: float = math.nan
    home_lon: float = math.nan
    home_abs_alt_m: float = math.nan
    battery_pct: float = math.nan
    battery_v: float = math.nan
    in_air: bool = False
    armed: bool = False
    flight_mode: str = "UNKNOWN"
    health_ok: bool = False
    updated_at: float = field(default_factory=time.monotonic)
    heading_deg: float = math.nan
    pitch_deg: float = math.nan
    roll_deg: float = math.nan
    """The vehicle's attitude: compass heading (yaw, [0, 360)), pitch and roll, degrees."""
    gimbal_pitch_deg: float = math.nan
    gimbal_yaw_deg: float = math.nan
    gimbal_roll_deg: float = math.nan
    """The camera gimbal's attitude in the earth frame as it reports it (pitch -90 = nadir,
    yaw compass degrees); NaN without a gimbal."""

    @property
    def has_position(self) -> bool:
        return math.isfinite(self.lat) and math.isfinite(self.lon)

    @property
    def has_home(self) -> bool:
        return math.isfinite(self.home_lat) and math.isfinite(self.home_abs_alt_m)

    def distance_to(self, lat: float, lon: float, rel_alt_m: float | None = None) -> float:
        """Metres from the vehicle to a point (horizontal, or 3-D with an altitude)."""
        e, n, _ = pymap3d.geodetic2enu(lat, lon, 0.0, self.lat, self.lon, 0.0)
        if rel_alt_m is None:
            return float(math.hypot(e, n))
        return float(math.sqrt(e * e + n * n + (rel_alt_m - self.rel_alt_m) ** 2))


class Vehicle(Protocol):
    """A drone the agent flies: commands raise AutopilotError when not carried out.

    Altitudes are metres above home. `goto` takes effect at once, mid-leg included, so a
    new route re-targets the vehicle without a mission upload; with `heading_deg` (compass)
    the vehicle turns to it and holds it along the leg (None: it faces where it flies).
    `set_speed` sets the ground speed of the leg being flown (send it after the goto: a
    goto may reset the speed to the autopilot's cruise speed).
    """

    @property
    def telemetry(self) -> Telemetry: ...

    async def arm(self) -> None: ...

    async def takeoff(self, rel_alt_m: float) -> None: ...

    async def goto(self, lat: float, lon: float, rel_alt_m: float,
                   heading_deg: float | None = None) -> None: ...

    async def set_speed(self, speed_m_s: float) -> None: ...

    async def return_to_launch(self) -> None: ...

    async def land(self) -> None: ...

    async def wait_for(self, predicate: Callable[[Telemetry], bool], timeout_s: float) -> bool:
        """Wait until `predicate(telemetry)` holds; False after `timeout_s` without it."""
        ...
