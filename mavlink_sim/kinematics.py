"""Point-mass kinematics in a local north/east/altitude frame, with speed and accel limits.

The vehicle flies toward a position setpoint: it accelerates at most `accel_*`, cruises at
most `speed_*`, and brakes so that it arrives without overshoot. Horizontal and vertical
motion are limited separately, as a multicopter's position controller does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

GRAVITY = 9.80665


@dataclass(frozen=True)
class Limits:
    """Speed and acceleration limits of one setpoint (m/s, m/s²)."""

    speed_h: float
    speed_up: float
    speed_down: float
    accel_h: float = 3.0
    accel_v: float = 3.0


@dataclass
class PointMass:
    """Position (north/east metres from an origin, altitude AMSL) and velocity (NEU)."""

    north: float = 0.0
    east: float = 0.0
    alt: float = 0.0
    vn: float = 0.0
    ve: float = 0.0
    vu: float = 0.0
    an: float = 0.0
    ae: float = 0.0

    @property
    def h_speed(self) -> float:
        return math.hypot(self.vn, self.ve)

    def step_toward(self, north: float, east: float, alt: float, limits: Limits, dt: float) -> None:
        """Advance `dt` seconds flying toward the setpoint."""
        if dt <= 0.0:
            return
        dn, de = north - self.north, east - self.east
        dist = math.hypot(dn, de)
        vn0, ve0 = self.vn, self.ve
        if dist < 1e-3:
            want_n = want_e = 0.0
        else:
            speed = min(limits.speed_h, math.sqrt(2.0 * limits.accel_h * dist), dist / dt)
            want_n, want_e = dn / dist * speed, de / dist * speed
        self.vn, self.ve = _approach2(vn0, ve0, want_n, want_e, limits.accel_h * dt)
        step_n, step_e = self.vn * dt, self.ve * dt
        if math.hypot(step_n, step_e) >= dist:
            self.north, self.east = north, east
        else:
            self.north += step_n
            self.east += step_e
        self.an, self.ae = (self.vn - vn0) / dt, (self.ve - ve0) / dt
        self._step_vertical(alt, limits, dt)

    def _step_vertical(self, alt: float, limits: Limits, dt: float) -> None:
        dz = alt - self.alt
        cap = limits.speed_up if dz > 0 else limits.speed_down
        want = math.copysign(min(cap, math.sqrt(2.0 * limits.accel_v * abs(dz)), abs(dz) / dt), dz)
        dv = max(-limits.accel_v * dt, min(limits.accel_v * dt, want - self.vu))
        self.vu += dv
        if abs(self.vu * dt) >= abs(dz) and (self.vu * dz) >= 0.0:
            self.alt = alt
        else:
            self.alt += self.vu * dt

    def fall(self, dt: float, ground_alt: float, drag_speed: float = 25.0) -> None:
        """Unpowered: accelerate downward up to a terminal speed, drift to a stop."""
        self.vu = max(-drag_speed, self.vu - GRAVITY * dt)
        decay = math.exp(-0.5 * dt)
        vn0, ve0 = self.vn, self.ve
        self.vn *= decay
        self.ve *= decay
        self.an, self.ae = (self.vn - vn0) / dt, (self.ve - ve0) / dt
        self.north += self.vn * dt
        self.east += self.ve * dt
        self.alt += self.vu * dt
        if self.alt <= ground_alt:
            self.stop_on_ground(ground_alt)

    def stop_on_ground(self, ground_alt: float) -> None:
        self.alt = ground_alt
        self.vn = self.ve = self.vu = self.an = self.ae = 0.0


def _approach2(vx: float, vy: float, wx: float, wy: float, max_dv: float) -> tuple[float, float]:
    dx, dy = wx - vx, wy - vy
    mag = math.hypot(dx, dy)
    if mag <= max_dv:
        return wx, wy
    return vx + dx / mag * max_dv, vy + dy / mag * max_dv
