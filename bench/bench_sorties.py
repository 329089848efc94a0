"""Plant-scale missions: does a bigger fleet finish sooner once batteries have to be swapped?

The tracker example plant at 3 cm/px (46 passes, 29 min on the passes), 300 s batteries with
the 25 % reserve, 60 s swaps by 2 crews, N = 2, 4, 8, 16 drones from one launch point:

* fleet: the fleet's own auction (in-process, the default plugin) and its routes cut into
  sorties with the crews' queue (`auctionlab.forecast`, what `pvswarm plan --drones N` says);
* bound: a lower bound: each of the N drones flies at least 1/N of the passes' own time, in
  at least as many sorties as that needs when a battery flies nothing but passes, each
  sortie with its take-off and landing, a swap between sorties, no queue;
* OR-Tools: a centralized multi-trip reference: every sortie is a vehicle from the launch
  point back to it whose flight (take-off, legs at cruise, passes at their speed, PX4's
  return and landing: `agent.sorties.FlightModel`) fits the battery, each pass two
  alternative directed nodes, minimising flight time plus the swap time per sortie; the
  sorties then go to the N drones longest first and queue for the crews as the fleet's do.

Printed: mission minutes, sorties, and the fleet's ratio to each; the speed-up over N = 2.
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from collections.abc import Sequence

import numpy as np
import structlog

from agent.sorties import SortieSettings, Trip, Work, schedule
from auctionlab.forecast import forecast_fleet, mission_state
from fleetsim.runner import launch_point
from ground.mission_plan import coverage_work
from survey.camera import PRESETS
from survey.launch_sites import LaunchSite
from survey.planner import PlanSettings, plan_coverage
from survey.plant import plant_from_geojson
from survey.synth import EXAMPLES

FLEETS = (2, 4, 8, 16)
ENDURANCE_S = 300.0
SWAP_S = 60.0
CREWS = 2
ORTOOLS_LIMIT_S = 20.0
DECI = 10  # OR-Tools works in integer tenths of a second


def _settings(altitude_m: float) -> SortieSettings:
    return SortieSettings(endurance_s=ENDURANCE_S, altitude_m=altitude_m,
                          swap_time_s=SWAP_S, crews=CREWS)


def lower_bound(work: Work, passes: Sequence[str], n: int, s: SortieSettings) -> float:
    model = s.model
    own = sum(model.leg_s(float(np.linalg.norm(work.ends[p][1] - work.ends[p][0])),
                          work.speed[p]) for p in passes)
    overhead = model.takeoff_s(s.altitude_m) + model.return_s(0.0, s.altitude_m)
    per_battery = s.endurance_s * (1 - s.reserve_pct / 100) - overhead
    share = own / n
    sorties = max(1, math.ceil(share / per_battery))
    return share + sorties * overhead + (sorties - 1) * s.swap_time_s


def ortools_multi_trip(work: Work, passes: Sequence[str], site: tuple[float, float], n: int,
                       s: SortieSettings) -> tuple[float, int]:
    """(mission seconds, sorties) of the centralized reference (see the module docstring)."""
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2

    model = s.model
    home = work.enu(site)
    entry = [home] + [work.ends[p][e] for p in passes for e in (0, 1)]
    leave = [home] + [work.ends[p][1 - e] for p in passes for e in (0, 1)]
    own = [0.0] + [model.leg_s(float(np.linalg.norm(work.ends[p][1] - work.ends[p][0])),
                               work.speed[p]) for p in passes for _ in (0, 1)]
    size = len(entry)
    seconds = np.zeros((size, size))
    for i in range(size):
        for j in range(size):
            if j == 0:
                seconds[i, j] = model.return_s(float(np.linalg.norm(leave[i] - home)),
                                               s.altitude_m)
            else:
                leg = model.leg_s(float(np.linalg.norm(entry[j] - leave[i])), s.cruise_m_s)
                seconds[i, j] = leg + own[j] + (model.takeoff_s(s.altitude_m) if i == 0 else 0)
    matrix = np.rint(seconds * DECI).astype(np.int64)
    budget = int(s.endurance_s * (1 - s.reserve_pct / 100) * DECI)
    vehicles = max(n, 2 * math.ceil(float(sum(own)) / 2 / (budget / DECI) * 1.6) + n)
    manager = pywrapcp.RoutingIndexManager(size, vehicles, 0)
    routing = pywrapcp.RoutingModel(manager)
    transit = routing.RegisterTransitCallback(
        lambda a, b: int(matrix[manager.IndexToNode(a), manager.IndexToNode(b)]))
    routing.SetArcCostEvaluatorOfAllVehicles(transit)
    routing.SetFixedCostOfAllVehicles(int(s.swap_time_s * DECI))
    routing.AddDimension(transit, 0, budget, True, "flight")
    for k in range(len(passes)):
        routing.AddDisjunction([manager.NodeToIndex(1 + 2 * k), manager.NodeToIndex(2 + 2 * k)])
    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PATH_CHEAPEST_ARC
    params.local_search_metaheuristic = (
        routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH)
    params.time_limit.FromMilliseconds(int(ORTOOLS_LIMIT_S * 1000))
    solution = routing.SolveWithParameters(params)
    if solution is None:
        raise RuntimeError("OR-Tools found no multi-trip solution")
    flights = []
    for v in range(vehicles):
        index = routing.Start(v)
        if routing.IsEnd(solution.Value(routing.NextVar(index))):
            continue
        total = 0
        while not routing.IsEnd(index):
            nxt = solution.Value(routing.NextVar(index))
            total += int(matrix[manager.IndexToNode(index), manager.IndexToNode(nxt)])
            index = nxt
        flights.append(total / DECI)
    drones: dict[str, list[Trip]] = {str(d + 1): [] for d in range(n)}
    for flight in sorted(flights, reverse=True):  # longest first, to the least loaded drone
        least = min(drones, key=lambda d: sum(t.seconds for t in drones[d]) + (
            len(drones[d]) * s.swap_time_s))
        drones[least].append(Trip([], flight, 0.0, from_ground=True,
                                  after_swap=bool(drones[least])))
    return schedule(drones, s).mission_time_s, len(flights)


def main() -> None:
    structlog.configure(wrapper_class=structlog.make_filtering_bound_logger(logging.WARNING))
    plan = plan_coverage(plant_from_geojson(EXAMPLES["tracker"]()), PRESETS["thermal-640"],
                         PlanSettings(gsd_m=0.03))
    work_plan = coverage_work(plan)
    site = launch_point(work_plan.targets)
    s = _settings(plan.altitude_m)
    state = mission_state(work_plan, plan.altitude_m)
    passes = [t.id for t in work_plan.targets]
    work = Work(state, passes, site)
    print(f"tracker example plant at 3 cm/px: {len(passes)} passes; {ENDURANCE_S:g} s "
          f"batteries, {SWAP_S:g} s swaps by {CREWS} crews; OR-Tools {ORTOOLS_LIMIT_S:g} s "
          f"per fleet")
    print(f"{'N':>3} {'fleet min':>9} {'sorties':>7} {'bound min':>9} {'x bound':>7} "
          f"{'OR-Tools min':>12} {'sorties':>7} {'x OR-Tools':>10} {'speed-up':>8} "
          f"{'auction s':>9}")
    first: float | None = None
    for n in FLEETS:
        started = time.perf_counter()
        fleet = asyncio.run(forecast_fleet(work_plan, n, [LaunchSite("launch", *site)], s)).forecast
        auction_s = time.perf_counter() - started
        bound = lower_bound(work, passes, n, s)
        reference, trips = ortools_multi_trip(work, passes, site, n, s)
        got = fleet.mission_time_s
        first = first or got
        print(f"{n:>3} {got / 60:>9.1f} {sum(len(v) for v in fleet.sorties.values()):>7} "
              f"{bound / 60:>9.1f} {got / bound:>7.2f} {reference / 60:>12.1f} {trips:>7} "
              f"{got / reference:>10.2f} {first / got:>8.2f} {auction_s:>9.1f}", flush=True)


if __name__ == "__main__":
    main()
