"""How long the parts of a sortie that are not its route take: arming and take-off, legs from
stop to stop, and PX4's return and landing (v1.16's default parameters, which the stub
autopilot flies too).

The one flight model: the executor and the forecast (`agent.sorties`) cut routes into sorties
with it, and the auction prices routes flown in sorties with it (`auction.sortie_clock`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

TAKEOFF_DONE_FRACTION = 0.8
"""The executor goes on once the climb reaches this share of the mission altitude."""
RETURN_CLIMB_FROM_M = 1.0
"""PX4 climbs to RTL_RETURN_ALT for its return only this far or farther from the site."""


@dataclass(frozen=True)
class FlightModel:
    """Vehicle seconds of the parts of a sortie that are not its route (PX4 defaults)."""

    arm_s: float = 2.0
    takeoff_m_s: float = 1.5  # MPC_TKO_SPEED
    accel_m_s2: float = 3.0  # the position controller's horizontal acceleration
    climb_m_s: float = 3.0  # MPC_Z_V_AUTO_UP
    return_alt_m: float = 60.0  # RTL_RETURN_ALT
    return_m_s: float = 5.0  # MPC_XY_CRUISE: RTL flies at it
    descend_alt_m: float = 30.0  # RTL_DESCEND_ALT
    descent_m_s: float = 1.5  # MPC_Z_V_AUTO_DN
    land_m_s: float = 0.7  # MPC_LAND_SPEED
    land_alt1_m: float = 10.0  # MPC_LAND_ALT1
    land_alt2_m: float = 5.0  # MPC_LAND_ALT2
    disarm_s: float = 2.0  # COM_DISARM_LAND
    command_s: float = 0.5  # per command the executor sends (goto, speed): link and loop
    rejoin_s: float = 4.0  # from the swap to the climb: the agent sees the fresh battery

    def takeoff_s(self, altitude_m: float) -> float:
        return self.arm_s + TAKEOFF_DONE_FRACTION * altitude_m / self.takeoff_m_s

    def leg_s(self, metres: float, speed_m_s: float) -> float:
        """A straight leg from stop to stop (trapezoidal speed profile)."""
        return float(self.legs_s(np.asarray(metres, dtype=np.float64), speed_m_s))

    def legs_s(self, metres: NDArray[np.float64], speed_m_s: float) -> NDArray[np.float64]:
        """`leg_s` of every leg of `metres` at once (none for 0 m)."""
        metres = np.maximum(np.asarray(metres, dtype=np.float64), 0.0)
        ramp = speed_m_s * speed_m_s / self.accel_m_s2
        cruising = metres / speed_m_s + speed_m_s / self.accel_m_s2
        ramping = 2.0 * np.sqrt(metres / self.accel_m_s2)
        seconds = np.where(metres >= ramp, cruising, ramping)
        return np.asarray(np.where(metres > 0.0, seconds, 0.0), dtype=np.float64)

    def landing_s(self, height_m: float) -> float:
        """From `height_m` over the pad to disarmed, by PX4's landing speed profile."""
        fast, slow = self.descent_m_s, self.land_m_s
        alt1, alt2 = self.land_alt1_m, self.land_alt2_m
        seconds = max(0.0, height_m - alt1) / fast
        top, bottom = min(height_m, alt1), min(height_m, alt2)
        if top > bottom and fast > slow:
            rate = (fast - slow) / (alt1 - alt2)

            def speed(h: float) -> float:
                return slow + rate * (h - alt2)

            seconds += math.log(speed(top) / speed(bottom)) / rate
        return seconds + bottom / slow + self.disarm_s

    def return_fixed_s(self, altitude_m: float, *, away: bool) -> float:
        """PX4's return to launch from `altitude_m` without the leg home: the climb to
        RTL_RETURN_ALT (only `away` from the site, over a metre), the descent and landing."""
        cruise = max(altitude_m, self.return_alt_m) if away else altitude_m
        descend = min(cruise, self.descend_alt_m)
        return (self.command_s + (cruise - altitude_m) / self.climb_m_s
                + (cruise - descend) / self.descent_m_s + self.landing_s(descend))

    def return_s(self, metres: float, altitude_m: float) -> float:
        """PX4's return to launch from `altitude_m`, `metres` from the site, to disarmed."""
        return (self.return_fixed_s(altitude_m, away=metres > RETURN_CLIMB_FROM_M)
                + self.leg_s(metres, self.return_m_s))
