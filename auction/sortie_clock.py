"""Routes priced as they are flown in sorties: the time from the first take-off to the last
landing, with every return, landing, battery swap and take-off between.

With battery swaps (`[flight] swap_time_s` > 0) a StartAuction carries `SortieTerms`, and the
makespan allocator prices a drone's route by `SortieClock.route_ticks` instead of its length
at one speed. The cut is the executor's rule (`agent.sorties`): before each item the drone asks
whether the item and PX4's return and landing from where it leaves it still leave the
reserve, else it returns, lands, waits `swap_time_s` for a fresh battery, takes off again
(`rejoin_s` later) and enters the item from its site. Items are flown as the executor flies
them, with the one flight model (`auction.flight`): legs at cruise from stop to stop, a pass at
its speed from its run-up to its run-out (`trim_m` short of its far end), a point with its
hover. The return is to the drone's own home (its pad at its launch site). Not priced in a
route: the wait in the crews' queue (it depends on when the other drones land); the fleet's
makespan queues the landings for each site's crews (`mission_ticks`, `auction.crews`).

What the auction assumes of a drone: on the ground at its site (its start within
`ON_SITE_CM` of its home: the first sortie takes off) or else in the air; its first sortie
flies on the battery it states, every later one on a full battery.

Every member prices alike: distances in whole centimetres (`auction.exact`), each part's
seconds rounded to integer ticks once, and the cut decided on integers. The float steps are
IEEE-exact operations (and one logarithm per auction, in the landing profile).
"""

from __future__ import annotations

import heapq
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Annotated

import msgspec
import numpy as np
from numpy.typing import NDArray

from auction.crews import crews_at_sites
from auction.exact import CM_PER_M, Ints, distances
from auction.flight import RETURN_CLIMB_FROM_M, FlightModel
from auction.model import Percent
from auction.passes import route_walk

TICKS_PER_S = 100_000
"""The allocator's clock (`auction.minmax_fleet`): 10 µs ticks."""
ON_SITE_CM = 100
"""A drone this close to its home is on the ground there: its first sortie takes off."""

Seconds = Annotated[float, msgspec.Meta(ge=0.0, le=1e6)]
Speed = Annotated[float, msgspec.Meta(gt=0.0, le=200.0)]


class SortieTerms(msgspec.Struct, frozen=True, array_like=True):
    """What a drone's sorties are made of (the config's `[flight]` and the plan's altitude):
    every member prices routes with the same terms. `trim_m` is how much shorter than its
    ends a pass is flown at its speed (its run-up less its run-out)."""

    endurance_s: Annotated[float, msgspec.Meta(gt=0.0, le=1e6)]
    reserve_pct: Percent
    swap_time_s: Seconds
    cruise_m_s: Speed
    hover_s: Seconds
    altitude_m: Annotated[float, msgspec.Meta(ge=0.0, le=10_000.0)]
    trim_m: Annotated[float, msgspec.Meta(ge=0.0, le=1000.0)] = 0.0
    crews: Annotated[int, msgspec.Meta(ge=1, le=1000)] = 1
    model: FlightModel = msgspec.field(default_factory=FlightModel)

    def check(self) -> None:
        """ValueError when the flight model could not price a route (a peer's bad terms)."""
        m = self.model
        positive = (m.takeoff_m_s, m.accel_m_s2, m.climb_m_s, m.return_m_s, m.descent_m_s,
                    m.land_m_s)
        others = (m.arm_s, m.return_alt_m, m.descend_alt_m, m.land_alt1_m, m.land_alt2_m,
                  m.disarm_s, m.command_s, m.rejoin_s)
        if not all(np.isfinite(v) and 0 < v < 1e6 for v in positive) or not all(
                np.isfinite(v) and 0 <= v < 1e6 for v in others) or (
                m.land_alt1_m <= m.land_alt2_m):
            raise ValueError("sortie terms: the flight model's figures are out of range")


def _ticks(seconds: NDArray[np.float64] | float) -> Ints:
    return np.asarray(np.rint(np.asarray(seconds, dtype=np.float64) * TICKS_PER_S),
                      dtype=np.int64)


@dataclass(frozen=True)
class SortieClock:
    """One drone's sorties in integer ticks: `terms`, and the speed it flies passes at."""

    terms: SortieTerms
    pass_m_s: float

    @cached_property
    def takeoff(self) -> int:
        t = self.terms
        return int(_ticks(t.model.takeoff_s(t.altitude_m)))

    @cached_property
    def full(self) -> int:
        """A full battery's `budget`."""
        return self.budget(100.0)

    @cached_property
    def turnaround(self) -> int:
        """From landing to the next take-off: the swap, then the rejoin."""
        return int(_ticks(self.terms.swap_time_s + self.terms.model.rejoin_s))

    def budget(self, battery_pct: float) -> int:
        """Ticks a sortie may fly (take-off to disarmed) from `battery_pct` to the reserve."""
        t = self.terms
        return int(_ticks(max(0.0, battery_pct - t.reserve_pct) / 100.0 * t.endurance_s))

    def items(self, legs_cm: Ints, own_cm: Ints) -> Ints:
        """Ticks of flying each item: the leg to it (cm) and the item (`own_cm`: a pass's
        length between its ends, 0 for a point), as the executor sends them."""
        t, m = self.terms, self.terms.model
        leg = m.command_s + m.legs_s(np.asarray(legs_cm) / CM_PER_M, t.cruise_m_s)
        along = np.maximum(np.asarray(own_cm) / CM_PER_M - t.trim_m, 0.0)
        item = np.where(np.asarray(own_cm) > 0,
                        2 * m.command_s + m.legs_s(along, self.pass_m_s), t.hover_s)
        return _ticks(leg) + _ticks(item)

    @cached_property
    def _return_fixed(self) -> tuple[int, int]:
        """The return's ticks without its leg: away from the site, and at it."""
        t, m = self.terms, self.terms.model
        return (int(_ticks(m.return_fixed_s(t.altitude_m, away=True))),
                int(_ticks(m.return_fixed_s(t.altitude_m, away=False))))

    def returns(self, home_cm: Ints) -> Ints:
        """Ticks of PX4's return and landing from `home_cm` away from the site."""
        m = self.terms.model
        metres = np.asarray(home_cm) / CM_PER_M
        fixed = np.where(metres > RETURN_CLIMB_FROM_M, *self._return_fixed)
        return np.asarray(fixed + _ticks(m.legs_s(metres, m.return_m_s)), dtype=np.int64)

    def route_ticks(self, start: Ints, home: Ints, battery_pct: float, ends: Ints,
                    own: Ints) -> int:
        """Ticks from now to the last landing of a drone at `start` flying items `ends`
        (K, 2, 3, cm; their lengths `own`) in order, by the executor's cut (module docstring),
        with a turnaround between sorties and no wait for a crew."""
        flights = self.flights(start, home, battery_pct, ends, own)
        return sum(t for t, _ in flights) + self.turnaround * max(0, len(flights) - 1)

    def flights(self, start: Ints, home: Ints, battery_pct: float, ends: Ints,
                own: Ints) -> tuple[tuple[int, int], ...]:
        """Each sortie of `route_ticks`'s route: its ticks from take-off (the first: from now)
        to disarmed, and how many items it flies; a swap before the first sortie is a first
        flight of none. An item no battery can fly is flown as a sortie of its own."""
        k = len(ends)
        if k == 0:
            return ()
        start, home = np.asarray(start, dtype=np.int64), np.asarray(home, dtype=np.int64)
        grounded = int(distances(start, home)) <= ON_SITE_CM
        budget, position, at = self.budget(battery_pct), start, 0
        full = self.full
        flights: list[tuple[int, int]] = []
        # the items alone, without their legs: no sortie holds more than their sum allows
        floor = np.concatenate([[0], np.cumsum(self.items(np.zeros_like(own), own))])
        while at < k:
            stop = max(at + 1, min(k, int(np.searchsorted(floor, floor[at] + budget,
                                                          side="right"))))
            rest = route_walk(position, ends[at:stop], own[at:stop])
            exits = ends[np.arange(at, stop), 1 - rest.entries]
            base = self.takeoff if grounded else 0
            within = base + np.cumsum(self.items(rest.legs, own[at:stop]))
            need = within + self.returns(distances(exits, home))
            over = np.flatnonzero(need > budget)
            fit = int(over[0]) if len(over) else stop - at
            if fit == 0 and (budget < full or not grounded):  # land (if in the air), swap
                flights.append(
                    (0 if grounded else int(self.returns(distances(position, home))), 0))
            else:
                fit = max(fit, 1)
                flights.append((int(need[fit - 1]), fit))
                at += fit
            position, grounded, budget = home, True, full
        return tuple(flights)

    def mission_ticks(self, flights: Sequence[Sequence[int]], offsets: Sequence[int],
                      sites: Sequence[int] | None = None) -> int:
        """The last landing (ticks) of drones flying sorties of `flights` each from
        `offsets[k]`, the landings queued for the crews of the drone's site (`sites[k]`; none
        given, one site) first landed first served, ties in drone order (`auction.crews`, as
        `agent.sorties.schedule` and the simulated crews queue them)."""
        at = list(sites) if sites is not None else [0] * len(flights)
        crews = crews_at_sites(self.terms.crews, 0, set(at))
        swap = int(_ticks(self.terms.swap_time_s))
        rejoin = self.turnaround - swap
        events = [(offsets[d] + f[0], d, 0) for d, f in enumerate(flights) if f]
        heapq.heapify(events)
        end = 0
        while events:
            landed, d, index = heapq.heappop(events)
            end = max(end, landed)
            if index + 1 == len(flights[d]):
                continue
            begins, _ = crews[at[d]].serve(landed, swap)
            heapq.heappush(events, (begins + swap + rejoin + flights[d][index + 1], d,
                                    index + 1))
        return end

    def prefix_ticks(self, items: Ints, restarts: Ints, returns: Ints, *,
                     first_from_ground: bool, battery_pct: float, limit: int) -> Ints:
        """For a sequence whose items take `items` ticks each as flown in order (`restarts`:
        the item entered from the site instead, after a swap) and `returns` ticks home from
        each: the ticks to the last landing if the sequence ended after each item, by the
        executor's cut (over `limit`: `limit` + 1), with no wait for a crew. The directions
        stay those of the sequence (an estimate, for search)."""
        k = len(items)
        out = np.full(k, limit + 1, dtype=np.int64)
        flown = np.concatenate([[0], np.cumsum(items)])  # [j]: items before j
        total, at = 0, 0
        base = self.takeoff if first_from_ground else 0
        budget = self.budget(battery_pct)
        while at < k:
            # need[j] = this sortie's ticks if it ended after item j, with its return
            shift = base - int(flown[at]) + (int(restarts[at] - items[at]) if at else 0)
            stop = max(at + 1, min(k, int(np.searchsorted(flown, budget - shift,
                                                          side="right"))))
            need = shift + flown[at + 1:stop + 1] + returns[at:stop]
            over = np.flatnonzero(need > budget)
            fit = max(1, int(over[0]) if len(over) else stop - at)
            out[at:at + fit] = total + need[:fit]
            total += int(need[fit - 1]) + self.turnaround
            at += fit
            base, budget = self.takeoff, self.full
            if total > limit:
                break
        return out
