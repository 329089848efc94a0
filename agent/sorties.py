"""Sorties, sans-IO: a drone's route cut into what each battery flies, the ground crews' swap
queue, and the mission time that follows.

One model, used alike by the executor (where a sortie ends), the fleet simulation and the
operator (`pvswarm plan --drones N`, `pvswarm mission status`: the predicted mission time,
sorties per drone and when each swap is due).

Where a sortie ends (`fits`): before each work item the drone asks whether the item and the
return to its site and landing, as they are flown (`FlightModel`), still leave the reserve;
if not it returns, lands and waits for a fresh battery. The battery it
asks with is the model's: 100 % per `endurance_s` of flight since take-off, from the charge
at take-off; the executor takes the lower of that and the autopilot's reading, so a battery
that drains faster than the model (cold, worn, a fault) ends the sortie early, never later.
An item that does not fit even a full battery is `unflyable`.

How long each part takes (`FlightModel`): take-off, legs and passes as the executor flies them
(legs at cruise from stop to stop, passes with their run-up and run-out at the pass's speed),
and PX4's return: climb to RTL_RETURN_ALT, fly home at MPC_XY_CRUISE, descend to
RTL_DESCEND_ALT, land with the landing profile, disarm. The defaults are PX4 v1.16's
parameters, which the stub autopilot flies too.

The swap queue: a drone that lands for a swap queues for one of the `crews` people of its
launch site (`DroneStart.crews_at`: each site has its own crews; drones of one site share
them), first landed first served; a swap takes `swap_time_s`; the drone takes off again
`rejoin_s` after it. The queue is `auction.crews`, the one the auction prices the makespan
with and the simulated crews serve with.
"""

from __future__ import annotations

import heapq
import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from agent.config import FlightConfig
from agent.coverage import plan_geometry
from agent.kb.state import MissionState
from agent.work import RUN_OUT_M, RUN_UP_M
from auction.crews import CrewPool, crews_at_sites
from auction.exact import CM_PER_M
from auction.flight import FlightModel
from auction.passes import FIRST, SECOND
from auction.sortie_clock import SortieTerms
from survey.geo import EnuFrame

AWAITING_SWAP = "awaiting battery swap"
"""How a drone's state line begins while it waits on its pad for a fresh battery."""
FRESH_BATTERY_PCT = 95.0
"""A battery reading at least this high, landed and disarmed, is a fresh battery."""


@dataclass(frozen=True)
class SortieSettings:
    """A drone's figures (the config's `[flight]`) and the ground crews'."""

    endurance_s: float = 1200.0
    reserve_pct: float = 25.0
    cruise_m_s: float = 8.0
    hover_s: float = 1.0
    altitude_m: float = 20.0
    swap_time_s: float = 60.0
    crews: int = 1
    model: FlightModel = field(default_factory=FlightModel)

    @classmethod
    def of(cls, flight: FlightConfig, altitude_m: float) -> SortieSettings:
        """A drone's sorties as its config's `[flight]` has them, at the plan's altitude."""
        return cls(
            endurance_s=flight.endurance_s, reserve_pct=flight.battery_reserve_pct,
            cruise_m_s=flight.cruise_speed_m_s, hover_s=flight.capture_hover_s,
            altitude_m=altitude_m, swap_time_s=flight.swap_time_s, crews=flight.crews)

    def auction_terms(self) -> SortieTerms:
        """What the fleet's auction prices routes with (`auction.sortie_clock`): these
        figures, and a pass flown at speed from its run-up to its run-out."""
        return SortieTerms(
            endurance_s=self.endurance_s, reserve_pct=self.reserve_pct,
            swap_time_s=self.swap_time_s, cruise_m_s=self.cruise_m_s, hover_s=self.hover_s,
            altitude_m=self.altitude_m, trim_m=RUN_UP_M - RUN_OUT_M, crews=max(1, self.crews),
            model=self.model)


def auction_terms(flight: FlightConfig, state: MissionState) -> SortieTerms | None:
    """What the fleet's auction prices routes flown in sorties with: with battery swaps on,
    this drone's `[flight]` at the mission's altitude; None without swaps (or a mission),
    so routes are priced by length as they always were."""
    if flight.swap_time_s <= 0 or state.spec is None:
        return None
    return SortieSettings.of(flight, state.spec.altitude_m).auction_terms()


@dataclass(frozen=True)
class DroneStart:
    """Where a drone is when the forecast starts, where it lands (its own pad: PX4's home,
    where it armed), its battery (the model's), and the launch site whose crews swap its
    batteries (drones with the same `crews_at` share the crews)."""

    drone_id: str
    position: tuple[float, float]
    site: tuple[float, float]
    battery_pct: float = 100.0
    in_air: bool = False
    sorties_flown: int = 0
    crews_at: str = ""


@dataclass(frozen=True)
class Sortie:
    """One battery's flight: its work items, take-off and landing (mission seconds), and the
    model's battery on landing."""

    items: tuple[str, ...]
    takeoff_at: float
    landed_at: float
    landing_pct: float


@dataclass(frozen=True)
class Swap:
    drone_id: str
    landed_at: float
    starts_at: float
    done_at: float
    crew: int


@dataclass(frozen=True)
class Forecast:
    """Per drone its sorties to come, the swaps in queue order, and the mission time (the
    last landing, mission seconds from the forecast's start)."""

    sorties: Mapping[str, tuple[Sortie, ...]]
    swaps: tuple[Swap, ...]
    mission_time_s: float
    unflyable: tuple[str, ...] = ()

    def next_swap(self, drone_id: str) -> Swap | None:
        return next((s for s in self.swaps if s.drone_id == drone_id), None)

    def ground_time_s(self, drone_id: str) -> float:
        """Between landings and take-offs (queue, swap, rejoin)."""
        trips = self.sorties.get(drone_id, ())
        return sum(b.takeoff_at - a.landed_at for a, b in itertools.pairwise(trips))


@dataclass(frozen=True)
class Leg:
    """One work item flown from a position: its seconds and where the drone is after it
    (east, north metres of the work's frame)."""

    seconds: float
    end: NDArray[np.float64]


class Work:
    """Work items as the executor flies them, in one ENU frame (a coverage plan's own, else
    one at `origin`): each item's two ends (a pass's run-up ends of its remaining stretch,
    as `agent.work.work_item` gives them; a point twice) and a pass's speed."""

    def __init__(self, state: MissionState, items: Sequence[str],
                 origin: tuple[float, float]) -> None:
        geometry = plan_geometry(state.spec) if state.passes and state.spec else None
        self.frame = geometry.frame if geometry else EnuFrame(origin[1], origin[0])
        self.ends: dict[str, NDArray[np.float64]] = {}
        self.speed: dict[str, float] = {}
        points = [w for w in items if w not in state.passes]
        where = self.frame.to_enu(np.array(
            [(state.waypoints[w].lon, state.waypoints[w].lat) for w in points]).reshape(-1, 2))
        for w, at in zip(points, where, strict=True):
            self.ends[w] = np.stack([at, at])
        for w in items:
            if w not in state.passes or geometry is None:
                continue
            planned = state.passes[w]
            first, last = state.remaining_stretch(w) or (0, planned.captures - 1)
            capture = geometry.capture_points(w)
            along = geometry.passes[w].direction * RUN_UP_M
            self.ends[w] = np.stack([capture[first] - along, capture[last] + along])
            self.speed[w] = planned.speed_m_s

    def enu(self, lat_lon: tuple[float, float]) -> NDArray[np.float64]:
        point: NDArray[np.float64] = self.frame.to_enu(np.array([[lat_lon[1], lat_lon[0]]]))[0]
        return point

    def fly(self, position: NDArray[np.float64], item: str, settings: SortieSettings) -> Leg:
        """How long the executor takes to fly `item` from `position`, and where it ends: the
        leg to the end the direction rule enters by (`auction.passes`: the nearer in whole
        centimetres, the first on a tie) at cruise, then the pass at its speed from run-up
        to run-out (a point: the hover)."""
        model = settings.model
        ends = self.ends[item]
        to_cm = np.rint(np.linalg.norm(ends - position, axis=1) * CM_PER_M)
        entry = SECOND if to_cm[1] < to_cm[0] else FIRST
        start, other = ends[entry], ends[1 - entry]
        seconds = model.command_s + model.leg_s(float(np.linalg.norm(start - position)),
                                                settings.cruise_m_s)
        if item not in self.speed:
            return Leg(seconds + settings.hover_s, start)
        direction = other - start
        length = float(np.linalg.norm(direction))
        along = max(0.0, length - RUN_UP_M + RUN_OUT_M)
        seconds += 2 * model.command_s + model.leg_s(along, self.speed[item])
        end = start + direction * (along / length if length > 0 else 0.0)
        return Leg(seconds, end)

    def fits(self, position: NDArray[np.float64], item: str, site: NDArray[np.float64],
             battery_pct: float, settings: SortieSettings) -> bool:
        leg = self.fly(position, item, settings)
        back = settings.model.return_s(float(np.linalg.norm(leg.end - site)),
                                       settings.altitude_m)
        needed = 100.0 * (leg.seconds + back) / settings.endurance_s
        return battery_pct - needed >= settings.reserve_pct


def fits(state: MissionState, position: tuple[float, float], item: str, *,
         site: tuple[float, float], battery_pct: float, settings: SortieSettings) -> bool:
    """Can the drone at `position` (lat, lon) with `battery_pct` fly `item`, return to `site`
    and land with the reserve? The executor's rule before each item (see the module
    docstring): the item as flown and the return and landing as PX4 flies them."""
    work = Work(state, [item], site)
    return work.fits(work.enu(position), item, work.enu(site), battery_pct, settings)


@dataclass
class Trip:
    """A sortie as cut: its items, seconds from take-off (or from now, in the air) to
    disarmed, and the model's battery on landing."""

    items: list[str]
    seconds: float
    landing_pct: float
    from_ground: bool
    after_swap: bool = False


def cut_sorties(state: MissionState, route: Sequence[str], start: DroneStart,
                settings: SortieSettings) -> tuple[list[Trip], list[str]]:
    """`route` cut into sorties by the executor's rule, and the items no battery can fly. A
    drone on the ground flies its first sortie on the battery it has if its first item fits,
    else after a swap (`Trip.after_swap`)."""
    model, altitude = settings.model, settings.altitude_m
    per_s = 100.0 / settings.endurance_s
    work = Work(state, route, start.site)
    site = work.enu(start.site)
    trips: list[Trip] = []
    unflyable: list[str] = []
    position, battery = work.enu(start.position), start.battery_pct
    trip: Trip | None = None
    if start.in_air:
        trip = Trip([], 0.0, battery, from_ground=False)

    def take_off(pct: float, after_swap: bool = True) -> Trip:
        seconds = model.takeoff_s(altitude)
        return Trip([], seconds, pct - per_s * seconds, from_ground=True, after_swap=after_swap)

    def land(t: Trip, at: NDArray[np.float64]) -> None:
        back = model.return_s(float(np.linalg.norm(at - site)), altitude)
        t.seconds += back
        t.landing_pct -= per_s * back
        trips.append(t)

    for item in route:
        if trip is None:  # on the ground: the battery it has, or a swap first
            trip, position = take_off(battery, after_swap=False), site
            if not work.fits(site, item, site, trip.landing_pct, settings):
                trip = take_off(100.0)
        if not work.fits(position, item, site, trip.landing_pct, settings):
            if not trip.items and trip.from_ground:
                unflyable.append(item)
                continue
            land(trip, position)
            trip, position = take_off(100.0), site
            if not work.fits(site, item, site, trip.landing_pct, settings):
                unflyable.append(item)
                continue
        leg = work.fly(position, item, settings)
        trip.items.append(item)
        trip.seconds += leg.seconds
        trip.landing_pct -= per_s * leg.seconds
        position = leg.end
    if trip is not None and (trip.items or not trip.from_ground):
        land(trip, position)
    return trips, unflyable


def sortie_takes(state: MissionState, flown: Sequence[str], item: str, *,
                 site: tuple[float, float], takeoff_pct: float,
                 settings: SortieSettings) -> bool:
    """Does the sortie that took off from `site` with `takeoff_pct` and has flown `flown`
    go on with `item`? The executor asks the planner itself, so it ends its sorties exactly
    where the forecast does."""
    start = DroneStart("", site, site, takeoff_pct)
    trips, unflyable = cut_sorties(state, [*flown, item], start, settings)
    return not unflyable and len(trips) == 1 and not trips[0].after_swap


def forecast(state: MissionState, routes: Mapping[str, Sequence[str]],
             starts: Sequence[DroneStart], settings: SortieSettings) -> Forecast:
    """Every drone's sorties over its route, the crews' swap queue, and the mission time."""
    planned = {s.drone_id: cut_sorties(state, routes.get(s.drone_id, ()), s, settings)
               for s in starts}
    unflyable = tuple(w for _, bad in planned.values() for w in bad)
    return schedule({d: trips for d, (trips, _) in planned.items()}, settings, unflyable,
                    {s.drone_id: s.crews_at for s in starts})


def schedule(planned: Mapping[str, Sequence[Trip]], settings: SortieSettings,
             unflyable: tuple[str, ...] = (), crews_at: Mapping[str, str] | None = None
             ) -> Forecast:
    """Each drone's sorties in turn, the landings queued for the crews of the drone's site
    (`crews_at`: drone -> site; none given, one site): the timeline."""
    sites = crews_at or {}
    crews_of = crews_at_sites(settings.crews, 0.0, {sites.get(d, "") for d in planned})
    sorties: dict[str, list[Sortie]] = {d: [] for d in planned}
    swaps: list[Swap] = []
    # (time, drone order, drone, trip index, landed?): take-offs and landings in time order,
    # so the crews serve drones in the order they land
    events: list[tuple[float, int, str, int, bool]] = []
    order = {d: i for i, d in enumerate(planned)}
    for drone_id, trips in planned.items():
        if not trips:
            continue
        if trips[0].from_ground and trips[0].after_swap:
            # on the ground with a spent battery: in the queue before its first sortie
            heapq.heappush(events, (0.0, order[drone_id], drone_id, -1, True))
        else:
            heapq.heappush(events, (0.0, order[drone_id], drone_id, 0, False))
    end = 0.0
    while events:
        at, rank, drone_id, index, landed = heapq.heappop(events)
        trips = planned[drone_id]
        if landed:
            if index + 1 < len(trips):
                ready = _swap(drone_id, at, crews_of[sites.get(drone_id, "")], swaps,
                              settings)
                heapq.heappush(events, (ready, rank, drone_id, index + 1, False))
            continue
        trip = trips[index]
        lands = at + trip.seconds
        sorties[drone_id].append(Sortie(tuple(trip.items), at, lands, trip.landing_pct))
        end = max(end, lands)
        heapq.heappush(events, (lands, rank, drone_id, index, True))
    swaps.sort(key=lambda s: (s.starts_at, s.landed_at))
    return Forecast({d: tuple(s) for d, s in sorties.items()}, tuple(swaps), end, unflyable)


def _swap(drone_id: str, landed: float, crews: CrewPool[float], swaps: list[Swap],
          settings: SortieSettings) -> float:
    """Queue a landed drone for the first free crew of its site; when it flies again."""
    begins, crew = crews.serve(landed, settings.swap_time_s)
    done = begins + settings.swap_time_s
    swaps.append(Swap(drone_id, landed, begins, done, crew))
    return done + settings.model.rejoin_s
