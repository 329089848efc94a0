"""The simulated airframe: where it is, how it moves, its battery, GPS, motors and land state.

Pure and clock-free: `step(dt, setpoint)` advances it by `dt` simulated seconds. Positions
live in a local north/east frame around the boot position; latitude/longitude are derived.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from mavlink_sim import geo
from mavlink_sim.battery import Battery, BatteryConfig
from mavlink_sim.kinematics import GRAVITY, Limits, PointMass

TAKEOFF_DETECT_ALT_M = 0.5
LAND_DETECT_S = 1.0
MAX_STEP_S = 0.05


@dataclass(frozen=True)
class Home:
    lat: float
    lon: float
    alt: float  # AMSL metres


@dataclass(frozen=True)
class Setpoint:
    """Where the controller wants the vehicle, with the limits to get there."""

    north: float
    east: float
    alt: float
    limits: Limits
    yaw: float | None = None  # radians; None: face the direction of travel


@dataclass(frozen=True)
class VehicleConfig:
    """Airframe figures; defaults are a mid-size inspection quadrotor."""

    battery: BatteryConfig = field(default_factory=BatteryConfig)
    accel_h: float = 3.0
    accel_v: float = 3.0
    yaw_rate_deg_s: float = 60.0
    satellites: int = 12


class Vehicle:
    """State of one airframe; `step` is the only thing that moves it."""

    def __init__(self, home: Home, config: VehicleConfig | None = None) -> None:
        self.config = config or VehicleConfig()
        self.origin = home
        self.home = home
        self.ground_alt = home.alt
        self.body = PointMass(alt=home.alt)
        self.heading = 0.0
        self.yaw_rate = 0.0
        self.battery = Battery(self.config.battery)
        self.gps_ok = True
        self.motors_ok = True  # False: no thrust at all (battery empty), the airframe falls
        self.motor_failed = False  # one motor out: degraded, it can only come down
        self.armed = False
        self.on_ground = True
        self.took_off = False
        self._touchdown_s = 0.0

    # --- derived state ------------------------------------------------------------------

    @property
    def lat_lon(self) -> tuple[float, float]:
        return self.position_at(self.body.north, self.body.east)

    def position_at(self, north: float, east: float) -> tuple[float, float]:
        """Latitude and longitude of a point of this vehicle's local frame."""
        return geo.offset(self.origin.lat, self.origin.lon, north, east)

    @property
    def alt_amsl(self) -> float:
        return self.body.alt

    @property
    def alt_rel(self) -> float:
        return self.body.alt - self.home.alt

    @property
    def height(self) -> float:
        return self.body.alt - self.ground_alt

    def local(self, lat: float, lon: float) -> tuple[float, float]:
        """North/east metres of a geodetic point in this vehicle's frame."""
        return geo.north_east(self.origin.lat, self.origin.lon, lat, lon)

    def home_local(self) -> tuple[float, float]:
        return self.local(self.home.lat, self.home.lon)

    def attitude(self) -> tuple[float, float]:
        """Roll and pitch (rad) a multicopter needs for its present acceleration."""
        c, s = math.cos(self.heading), math.sin(self.heading)
        forward = self.body.an * c + self.body.ae * s
        right = -self.body.an * s + self.body.ae * c
        pitch = -math.atan2(forward, GRAVITY)
        roll = math.atan2(right, GRAVITY)
        return roll, pitch

    # --- actions ------------------------------------------------------------------------

    def arm(self) -> None:
        self.armed = True
        self.took_off = False
        self.home = Home(*self.lat_lon, self.ground_alt) if self.on_ground else self.home

    def disarm(self) -> None:
        self.armed = False

    def set_home(self, home: Home) -> None:
        self.home = home

    # --- physics ------------------------------------------------------------------------

    def step(self, dt: float, setpoint: Setpoint | None) -> list[str]:
        """Advance `dt` simulated seconds; returns 'takeoff' / 'landed' when they happen."""
        events: list[str] = []
        remaining = dt
        while remaining > 1e-9:
            sub = min(MAX_STEP_S, remaining)
            remaining -= sub
            events.extend(self._substep(sub, setpoint))
        return events

    def _substep(self, dt: float, setpoint: Setpoint | None) -> list[str]:
        body = self.body
        powered = self.armed and self.motors_ok and setpoint is not None
        if powered and setpoint is not None:
            floor_alt = max(setpoint.alt, self.ground_alt)
            if self.on_ground and floor_alt <= self.ground_alt + 0.05:
                body.stop_on_ground(self.ground_alt)
            else:
                body.step_toward(setpoint.north, setpoint.east, floor_alt, setpoint.limits, dt)
            self._turn(dt, setpoint.yaw)
        elif not self.on_ground:
            body.fall(dt, self.ground_alt)
        else:
            body.stop_on_ground(self.ground_alt)
        self.battery.drain(
            dt,
            self.battery.load_current(
                armed=self.armed and self.motors_ok,
                in_air=not self.on_ground,
                h_speed=body.h_speed,
                climb_rate=body.vu,
            ),
        )
        return self._detect_land_state(dt)

    def _turn(self, dt: float, yaw: float | None) -> None:
        if yaw is None:
            if self.body.h_speed < 1.0:
                self.yaw_rate = 0.0
                return
            yaw = math.atan2(self.body.ve, self.body.vn)
        error = (yaw - self.heading + math.pi) % (2 * math.pi) - math.pi
        max_turn = math.radians(self.config.yaw_rate_deg_s) * dt
        turn = max(-max_turn, min(max_turn, error))
        self.heading = (self.heading + turn) % (2 * math.pi)
        self.yaw_rate = turn / dt

    def _detect_land_state(self, dt: float) -> list[str]:
        if self.on_ground:
            if self.armed and self.height > TAKEOFF_DETECT_ALT_M:
                self.on_ground = False
                self.took_off = True
                self._touchdown_s = 0.0
                return ["takeoff"]
            return []
        if self.height <= 0.05 and abs(self.body.vu) < 0.5:
            self._touchdown_s += dt
            if self._touchdown_s >= LAND_DETECT_S:
                self.on_ground = True
                self.body.stop_on_ground(self.ground_alt)
                return ["landed"]
        else:
            self._touchdown_s = 0.0
        return []
