"""Cost functions: what it costs a drone, in its current state, to take each waypoint.

A cost function is vectorised over candidate waypoints and returns +inf for a waypoint the
drone must not take; a plugin never bids for an infinite cost (it declines instead).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Protocol

import numpy as np
from numpy.typing import NDArray

from auction.geo import Vec3


@dataclass(frozen=True)
class DroneState:
    """A drone's state in the auction's local frame: where it is after the waypoints it has won
    so far, how far that took it, and what its battery allows. `committed_m` is work it must
    finish before starting what it wins here (it delays its finish; its battery already
    accounts for it)."""

    drone_id: str
    position: Vec3
    home: Vec3
    battery_pct: float = 100.0
    speed_m_s: float = 8.0
    endurance_s: float = 1800.0
    reserve_pct: float = 25.0
    travelled_m: float = 0.0
    committed_m: float = 0.0

    @property
    def range_m(self) -> float:
        """Distance the battery above the reserve allows at cruise speed."""
        usable = max(0.0, self.battery_pct - self.reserve_pct) / 100.0
        return usable * self.endurance_s * self.speed_m_s

    def moved_to(self, point: Vec3) -> DroneState:
        """The state after flying straight to `point`."""
        leg = float(np.linalg.norm(np.subtract(point, self.position)))
        return DroneState(
            self.drone_id, point, self.home, self.battery_pct, self.speed_m_s,
            self.endurance_s, self.reserve_pct, self.travelled_m + leg, self.committed_m,
        )


class CostFunction(Protocol):
    name: ClassVar[str]

    def costs(self, state: DroneState, targets: NDArray[np.float64]) -> NDArray[np.float64]:
        """Cost for `state` to take each row of `targets` (ENU metres); +inf = cannot take it."""
        ...


def _distances(origin: Vec3, targets: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.asarray(np.linalg.norm(targets - np.asarray(origin), axis=1), dtype=np.float64)


class EuclideanCost:
    """The paper's metric: straight-line distance from the drone's current position."""

    name: ClassVar[str] = "euclidean"

    def costs(self, state: DroneState, targets: NDArray[np.float64]) -> NDArray[np.float64]:
        return _distances(state.position, targets)


class EnergyAwareCost:
    """Distance, but only for waypoints the drone can reach and still fly home with its reserve.

    Energy is modelled as flight distance: `range_m` = (battery - reserve) x endurance x speed.
    A waypoint is feasible when distance flown so far + leg + the way home from it fits.
    """

    name: ClassVar[str] = "energy"

    def costs(self, state: DroneState, targets: NDArray[np.float64]) -> NDArray[np.float64]:
        leg = _distances(state.position, targets)
        back = _distances(state.home, targets)
        feasible = state.travelled_m + leg + back <= state.range_m
        return np.where(feasible, leg, np.inf)
