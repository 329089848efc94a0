"""Flight tasks: what the position controller is asked to do in each phase of a mode.

A task turns the vehicle's state and the parameters into a setpoint; it holds no clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mavlink_sim.kinematics import Limits
from mavlink_sim.params import ParamStore
from mavlink_sim.vehicle import Setpoint, Vehicle


def cruise_limits(params: ParamStore, speed_h: float | None = None) -> Limits:
    speed = params["MPC_XY_CRUISE"] if speed_h is None or speed_h <= 0 else speed_h
    return Limits(
        speed_h=min(speed, params["MPC_XY_VEL_MAX"]),
        speed_up=params["MPC_Z_V_AUTO_UP"],
        speed_down=params["MPC_Z_V_AUTO_DN"],
    )


def land_speed(height: float, params: ParamStore) -> float:
    """PX4's descent profile: fast above MPC_LAND_ALT1, MPC_LAND_SPEED below MPC_LAND_ALT2."""
    fast, slow = params["MPC_Z_V_AUTO_DN"], params["MPC_LAND_SPEED"]
    alt1, alt2 = params["MPC_LAND_ALT1"], params["MPC_LAND_ALT2"]
    if height >= alt1:
        return fast
    if height <= alt2 or alt1 <= alt2:
        return slow
    return slow + (fast - slow) * (height - alt2) / (alt1 - alt2)


@dataclass
class GoTo:
    """Fly to a point and stay there (hold, reposition, waypoints)."""

    north: float
    east: float
    alt: float
    speed_h: float | None = None
    yaw: float | None = None

    def setpoint(self, vehicle: Vehicle, params: ParamStore) -> Setpoint:
        return Setpoint(
            self.north, self.east, self.alt, cruise_limits(params, self.speed_h), self.yaw
        )

    def reached(self, vehicle: Vehicle, acceptance_m: float, alt_acceptance_m: float) -> bool:
        b = vehicle.body
        return (
            math.hypot(self.north - b.north, self.east - b.east) <= acceptance_m
            and abs(self.alt - b.alt) <= alt_acceptance_m
        )


@dataclass
class Climb:
    """Rise vertically over the current spot (takeoff, the 'climb first' of a mission)."""

    north: float
    east: float
    alt: float
    speed_up: float

    def setpoint(self, vehicle: Vehicle, params: ParamStore) -> Setpoint:
        limits = Limits(
            speed_h=params["MPC_XY_CRUISE"],
            speed_up=self.speed_up,
            speed_down=params["MPC_Z_V_AUTO_DN"],
        )
        return Setpoint(self.north, self.east, self.alt, limits, None)

    def reached(self, vehicle: Vehicle, params: ParamStore) -> bool:
        return abs(vehicle.alt_amsl - self.alt) <= params["NAV_MC_ALT_RAD"]


@dataclass
class Land:
    """Descend over a spot with PX4's landing speed profile until the land detector fires."""

    north: float
    east: float
    descent_m_s: float | None = None  # fixed descent (motor failure) instead of the profile

    def setpoint(self, vehicle: Vehicle, params: ParamStore) -> Setpoint:
        down = self.descent_m_s or land_speed(vehicle.height, params)
        limits = Limits(
            speed_h=params["MPC_XY_CRUISE"],
            speed_up=params["MPC_Z_V_AUTO_UP"],
            speed_down=down,
            accel_v=2.0,
        )
        return Setpoint(self.north, self.east, vehicle.ground_alt, limits, None)


class ReturnToLaunch:
    """PX4's RTL: climb to RTL_RETURN_ALT, fly to the destination (home, or the nearest rally
    point), descend to RTL_DESCEND_ALT, land."""

    def __init__(
        self, vehicle: Vehicle, params: ParamStore, destination: tuple[float, float] | None = None
    ) -> None:
        home_n, home_e = destination if destination is not None else vehicle.home_local()
        far = (
            math.hypot(home_n - vehicle.body.north, home_e - vehicle.body.east)
            > 2 * params["NAV_ACC_RAD"]
        )
        return_alt = vehicle.home.alt + params["RTL_RETURN_ALT"]
        self.cruise_alt = max(vehicle.alt_amsl, return_alt) if far else vehicle.alt_amsl
        self.home = (home_n, home_e)
        self.phase = "climb" if far and vehicle.alt_amsl < return_alt else "return"
        self._delay_left = params["RTL_LAND_DELAY"]
        self.land: Land | None = None

    def describe(self, vehicle: Vehicle) -> str:
        above = self.cruise_alt - vehicle.home.alt
        return f"RTL: start return at {self.cruise_alt:.0f} m ({above:.0f} m above destination)"

    def setpoint(self, vehicle: Vehicle, params: ParamStore, dt: float) -> Setpoint:
        b = vehicle.body
        limits = cruise_limits(params)
        acc, alt_acc = params["NAV_ACC_RAD"], params["NAV_MC_ALT_RAD"]
        if self.phase == "climb":
            if abs(b.alt - self.cruise_alt) <= alt_acc:
                self.phase = "return"
            else:
                return Setpoint(b.north, b.east, self.cruise_alt, limits)
        if self.phase == "return":
            if math.hypot(self.home[0] - b.north, self.home[1] - b.east) <= acc:
                self.phase = "descend"
            else:
                return Setpoint(self.home[0], self.home[1], self.cruise_alt, limits)
        descend_alt = min(self.cruise_alt, vehicle.home.alt + params["RTL_DESCEND_ALT"])
        if self.phase == "descend":
            if abs(b.alt - descend_alt) <= alt_acc:
                self.phase = "loiter"
            else:
                return Setpoint(self.home[0], self.home[1], descend_alt, limits)
        if self.phase == "loiter":
            if self._delay_left < 0.0:
                return Setpoint(self.home[0], self.home[1], descend_alt, limits)
            self._delay_left -= dt
            if self._delay_left > 0.0:
                return Setpoint(self.home[0], self.home[1], descend_alt, limits)
            self.phase = "land"
            self.land = Land(*self.home)
        assert self.land is not None
        return self.land.setpoint(vehicle, params)
