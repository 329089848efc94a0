"""Centralized references for the auction benchmark: the instances, OR-Tools min-max routing
(cached on disk per instance), and the makespan lower bound.

The OR-Tools reference needs minutes per instance to be a fair yardstick, so its routes are
cached under `bench/.cache/` keyed by a hash of the instance (points, drones, time limit,
OR-Tools version); delete the folder to measure it afresh.
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from auction.geo import LocalFrame, south_west_corner
from auction.model import Participant, Waypoint
from auctionlab.runner import fleet_at, fleet_spread, route_lengths
from ground.pv_layout import pv_plant_layout

CACHE = Path(__file__).resolve().parent / ".cache"


@dataclass(frozen=True)
class Instance:
    """A benchmark instance: waypoints and drones; `label` names it in tables."""

    label: str
    waypoints: tuple[Waypoint, ...]
    drones: tuple[Participant, ...]

    @property
    def n(self) -> int:
        return len(self.drones)

    @property
    def m(self) -> int:
        return len(self.waypoints)


def pv_instance(n: int, m: int, seed: int, launch: str) -> Instance:
    """A PV-plant layout of `m` rows (20 m up) with `n` drones on the ground, all at the
    south-west corner (`common`, as `pvswarm auction run` puts them) or `spread`: drone i at
    row i*m/n."""
    wps = tuple(p.to_auction(20.0) for p in pv_plant_layout(m, seed=seed))
    if launch == "common":
        drones = fleet_at(south_west_corner((w.lat, w.lon) for w in wps), n)
    else:
        drones = fleet_spread(wps, n)
    return Instance(f"{n}/{m} {launch}", wps, drones)


def points_enu(inst: Instance) -> NDArray[np.float64]:
    """Rows 0..N-1 = drone starts, rows N.. = waypoints; ENU metres in the runner's frame."""
    lat = [d.lat for d in inst.drones] + [w.lat for w in inst.waypoints]
    lon = [d.lon for d in inst.drones] + [w.lon for w in inst.waypoints]
    alt = [d.alt_m for d in inst.drones] + [w.alt_m for w in inst.waypoints]
    frame = LocalFrame(min(lat), min(lon), 0.0)
    return frame.to_enu(lat, lon, alt)


def distance_matrix(inst: Instance) -> NDArray[np.float64]:
    pts = points_enu(inst)
    return np.asarray(np.linalg.norm(pts[:, None, :] - pts[None, :, :], axis=2), np.float64)


def makespan_lower_bound(inst: Instance) -> float:
    """max(farthest waypoint from its nearest start, MST/N): every waypoint must be reached,
    and the routes together span the waypoints with the starts merged into one node."""
    if not inst.waypoints:
        return 0.0
    dist = distance_matrix(inst)
    n = inst.n
    to_start = dist[:n, n:].min(axis=0)
    farthest = float(to_start.max())
    # Prim's algorithm over the waypoints plus one node standing for every start.
    best = to_start.copy()
    done = np.zeros(len(best), dtype=bool)
    total = 0.0
    for _ in range(len(best)):
        j = int(np.argmin(np.where(done, np.inf, best)))
        total += float(best[j])
        done[j] = True
        best = np.minimum(best, dist[n + j, n:])
    return max(farthest, total / n)


def _key(inst: Instance, limit_s: float, objective: str) -> str:
    import ortools

    payload = json.dumps([
        [[w.id, w.lat, w.lon, w.alt_m] for w in inst.waypoints],
        [[d.id, d.lat, d.lon, d.alt_m] for d in inst.drones],
        limit_s, objective, ortools.__version__,
    ])
    return hashlib.sha256(payload.encode()).hexdigest()[:20]


@dataclass(frozen=True)
class Reference:
    routes: dict[str, list[str]]
    makespan_m: float
    total_m: float
    limit_s: float
    cached: bool


def ortools_reference(inst: Instance, limit_s: float, objective: str = "makespan") -> Reference:
    """OR-Tools routing (guided local search, `limit_s` seconds) minimising the longest open
    route (`makespan`) or the total distance (`total`); cached per instance."""
    key = _key(inst, limit_s, objective)
    path = CACHE / f"ortools-{key}.json"
    cached = path.exists()
    if cached:
        routes = json.loads(path.read_text())["routes"]
    else:
        began = time.perf_counter()
        routes = _solve(inst, limit_s, objective)
        CACHE.mkdir(exist_ok=True)
        path.write_text(json.dumps({"label": inst.label, "limit_s": limit_s,
                                    "objective": objective, "routes": routes,
                                    "took_s": round(time.perf_counter() - began, 1)}))
    lengths = route_lengths(routes, inst.waypoints, {d.id: d for d in inst.drones})
    return Reference(routes, max(lengths.values(), default=0.0), sum(lengths.values()), limit_s,
                     cached)


def _solve(inst: Instance, limit_s: float, objective: str) -> dict[str, list[str]]:
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2

    dist = distance_matrix(inst)
    n, size = inst.n, len(dist)
    end = size  # a dummy end node reached at no cost: routes are open
    matrix = np.zeros((size + 1, size + 1), dtype=np.int64)
    matrix[:size, :size] = np.rint(dist * 100).astype(np.int64)
    matrix[:, :n] = 10**9  # never go back to a start
    matrix[:, end] = 0
    manager = pywrapcp.RoutingIndexManager(size + 1, n, list(range(n)), [end] * n)
    routing = pywrapcp.RoutingModel(manager)
    transit = routing.RegisterTransitMatrix(matrix.tolist())
    routing.SetArcCostEvaluatorOfAllVehicles(transit)
    if objective == "makespan":
        routing.AddDimension(transit, 0, 10**10, True, "distance")
        routing.GetDimensionOrDie("distance").SetGlobalSpanCostCoefficient(100)
    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PATH_CHEAPEST_ARC
    params.local_search_metaheuristic = (
        routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH)
    params.time_limit.FromMilliseconds(int(limit_s * 1000))
    solution = routing.SolveWithParameters(params)
    if solution is None:
        raise RuntimeError(f"OR-Tools found no solution for {inst.label}")
    routes: dict[str, list[str]] = {}
    for v, d in enumerate(inst.drones):
        index, route = routing.Start(v), []
        while not routing.IsEnd(index):
            node = manager.IndexToNode(index)
            if node >= n:
                route.append(inst.waypoints[node - n].id)
            index = solution.Value(routing.NextVar(index))
        routes[d.id] = route
    return routes
