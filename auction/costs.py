"""Cost functions: what it costs a drone, in its current state, to take each waypoint.

A cost function is vectorised over candidate waypoints and returns +inf for a waypoint the
drone must not take; a plugin never bids for an infinite cost (it declines instead). A
candidate is a point or a pass: taking a pass costs the leg to the end the direction rule
enters it by (`auction.passes`) plus the pass itself, and leaves the drone at its other end.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Protocol

import numpy as np
from numpy.typing import NDArray

from auction.exact import distances, to_cm
from auction.geo import Vec3
from auction.passes import SECOND, as_ends, entry_ends


def _vec(point: NDArray[np.float64]) -> Vec3:
    return (float(point[0]), float(point[1]), float(point[2]))


def entry_and_exit(position: Vec3, ends: NDArray[np.float64]) -> tuple[Vec3, Vec3]:
    """Where a drone at `position` enters and leaves an item with `ends` (2, 3), by the rule."""
    cm = distances(to_cm(np.asarray(position)), to_cm(ends))
    e = int(entry_ends(cm[0], cm[1]))
    return _vec(ends[e]), _vec(ends[1 - e])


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
        return self.moved_through(point, point)

    def moved_through(self, entry: Vec3, exit_: Vec3) -> DroneState:
        """The state after flying straight to `entry` and along a pass to `exit_`."""
        leg = float(np.linalg.norm(np.subtract(entry, self.position)))
        own = float(np.linalg.norm(np.subtract(exit_, entry)))
        return DroneState(
            self.drone_id, exit_, self.home, self.battery_pct, self.speed_m_s,
            self.endurance_s, self.reserve_pct, self.travelled_m + (leg + own), self.committed_m,
        )

    def taking(self, ends: NDArray[np.float64]) -> DroneState:
        """The state after taking the item with `ends` (2, 3) by the direction rule."""
        return self.moved_through(*entry_and_exit(self.position, ends))


@dataclass(frozen=True)
class Approach:
    """Per candidate item from one position: the entry end, the leg there and the item's own
    length (metres), and the end it is left by."""

    entries: NDArray[np.int64]
    legs: NDArray[np.float64]
    own: NDArray[np.float64]
    exits: NDArray[np.float64]


def approach(position: Vec3, targets: NDArray[np.float64]) -> Approach:
    """How a drone at `position` would take each of `targets` (rows of points or of pass
    ends), by the direction rule."""
    ends = as_ends(targets)
    here = np.asarray(position, dtype=np.float64)
    cm = distances(to_cm(here), to_cm(ends))
    entries = entry_ends(cm[:, 0], cm[:, 1])
    second = entries == SECOND
    legs = np.where(second, np.linalg.norm(ends[:, 1] - here, axis=1),
                    np.linalg.norm(ends[:, 0] - here, axis=1))
    own = np.linalg.norm(ends[:, 1] - ends[:, 0], axis=1)
    exits = np.where(second[:, None], ends[:, 0], ends[:, 1])
    return Approach(entries, np.asarray(legs, np.float64), np.asarray(own, np.float64), exits)


class CostFunction(Protocol):
    name: ClassVar[str]

    def costs(self, state: DroneState, targets: NDArray[np.float64]) -> NDArray[np.float64]:
        """Cost for `state` to take each of `targets` (rows of ENU points (K, 3) or of pass
        ends (K, 2, 3), metres); +inf = cannot take it."""
        ...


class EuclideanCost:
    """The paper's metric: the distance the drone flies to do the waypoint from where it is
    (straight line to it; for a pass, to its entry end and along it)."""

    name: ClassVar[str] = "euclidean"

    def costs(self, state: DroneState, targets: NDArray[np.float64]) -> NDArray[np.float64]:
        a = approach(state.position, targets)
        return np.asarray(a.legs + a.own, dtype=np.float64)


class EnergyAwareCost:
    """Distance, but only for waypoints the drone can do and still fly home with its reserve.

    Energy is modelled as flight distance: `range_m` = (battery - reserve) x endurance x speed.
    A waypoint is feasible when distance flown so far + leg + pass + the way home from where it
    leaves the waypoint fits.
    """

    name: ClassVar[str] = "energy"

    def costs(self, state: DroneState, targets: NDArray[np.float64]) -> NDArray[np.float64]:
        a = approach(state.position, targets)
        back = np.linalg.norm(a.exits - np.asarray(state.home), axis=1)
        feasible = state.travelled_m + (a.legs + a.own) + back <= state.range_m
        return np.where(feasible, a.legs + a.own, np.inf)
