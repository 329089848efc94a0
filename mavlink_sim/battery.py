"""Battery model: coulomb counting over a capacity, load-dependent draw, LiPo voltage curve.

Remaining charge is what PX4 reports in BATTERY_STATUS.battery_remaining; the voltage follows
the open-circuit curve of a LiPo cell minus the sag of the load through the pack resistance.
"""

from __future__ import annotations

import enum
from bisect import bisect_left
from dataclasses import dataclass

# Open-circuit voltage of one LiPo cell by state of charge; 100 % is PX4's BAT1_V_CHARGED.
_OCV_CURVE = (
    (0.00, 3.50),
    (0.05, 3.60),
    (0.10, 3.66),
    (0.20, 3.72),
    (0.30, 3.76),
    (0.40, 3.79),
    (0.50, 3.82),
    (0.60, 3.86),
    (0.70, 3.90),
    (0.80, 3.95),
    (0.90, 4.00),
    (1.00, 4.05),
)


@dataclass(frozen=True)
class BatteryConfig:
    """Pack and load figures of a ~2.5 kg inspection quadrotor (about 25 min of hover)."""

    cells: int = 4
    capacity_mah: float = 5000.0
    resistance_ohm: float = 0.025
    standby_a: float = 0.4
    armed_idle_a: float = 2.0
    hover_a: float = 11.5
    cruise_a: float = 14.0
    cruise_ref_speed_m_s: float = 8.0
    climb_extra_a: float = 4.0


class ChargeState(enum.IntEnum):
    """MAV_BATTERY_CHARGE_STATE values PX4 reports."""

    OK = 1
    LOW = 2
    CRITICAL = 3
    EMERGENCY = 4


@dataclass(frozen=True)
class Thresholds:
    """PX4's BAT_LOW_THR / BAT_CRIT_THR / BAT_EMERGEN_THR as fractions."""

    low: float = 0.15
    critical: float = 0.07
    emergency: float = 0.05


def cell_ocv(soc: float) -> float:
    """Open-circuit cell voltage at a state of charge in [0, 1]."""
    soc = min(1.0, max(0.0, soc))
    i = bisect_left([p[0] for p in _OCV_CURVE], soc)
    if i == 0:
        return _OCV_CURVE[0][1]
    (s0, v0), (s1, v1) = _OCV_CURVE[i - 1], _OCV_CURVE[i]
    return v0 + (v1 - v0) * (soc - s0) / (s1 - s0)


class Battery:
    """State of one pack; `drain` advances it by simulated seconds under a current."""

    def __init__(self, config: BatteryConfig | None = None, remaining: float = 1.0) -> None:
        self.config = config or BatteryConfig()
        self.remaining = min(1.0, max(0.0, remaining))
        self.current_a = 0.0
        self.consumed_mah = 0.0

    def load_current(
        self, *, armed: bool, in_air: bool, h_speed: float, climb_rate: float
    ) -> float:
        """Current the vehicle draws in its present state."""
        c = self.config
        if not armed:
            return c.standby_a
        if not in_air:
            return c.armed_idle_a
        ratio = min(1.0, max(0.0, h_speed / c.cruise_ref_speed_m_s))
        current = c.hover_a + (c.cruise_a - c.hover_a) * ratio
        if climb_rate > 0.0:
            current += c.climb_extra_a * min(1.0, climb_rate / 3.0)
        return current

    def drain(self, dt_s: float, current_a: float) -> None:
        self.current_a = current_a
        used_mah = current_a * dt_s / 3.6
        self.consumed_mah += used_mah
        self.remaining = max(0.0, self.remaining - used_mah / self.config.capacity_mah)

    def replace(self) -> None:
        """A fresh, full pack of the same kind (a battery swap on the ground)."""
        self.remaining = 1.0
        self.current_a = 0.0
        self.consumed_mah = 0.0

    def set_remaining(self, fraction: float) -> None:
        """Jump to a charge level (fault injection: a sudden drop)."""
        fraction = min(1.0, max(0.0, fraction))
        self.consumed_mah += max(0.0, self.remaining - fraction) * self.config.capacity_mah
        self.remaining = fraction

    @property
    def voltage(self) -> float:
        c = self.config
        return max(0.0, c.cells * cell_ocv(self.remaining) - self.current_a * c.resistance_ohm)

    def charge_state(self, thresholds: Thresholds) -> ChargeState:
        if self.remaining <= thresholds.emergency:
            return ChargeState.EMERGENCY
        if self.remaining <= thresholds.critical:
            return ChargeState.CRITICAL
        if self.remaining <= thresholds.low:
            return ChargeState.LOW
        return ChargeState.OK

    def time_remaining_s(self) -> float:
        """Endurance left at the present draw (0 when it cannot be estimated)."""
        if self.current_a <= 0.0:
            return 0.0
        return self.remaining * self.config.capacity_mah * 3.6 / self.current_a
