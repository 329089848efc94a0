"""Centralized references for the auction benchmark: the instances (point layouts and pass
plants), OR-Tools min-max routing (cached on disk per instance), and the makespan lower bound.

The OR-Tools reference needs minutes per instance to be a fair yardstick, so its routes are
cached under `bench/.cache/` keyed by a hash of the instance (points, drones, time limit,
OR-Tools version); delete the folder to measure it afresh.

Passes in OR-Tools: each pass is two alternative directed nodes in one mandatory disjunction
(visit exactly one): "enter at the first end, leave at the second" and the reverse; the arc
cost into a node is the leg from where the previous node leaves to where it enters plus the
pass's length, so arc costs and the distance dimension are true flight distances and the
solver's own moves (swap an active node for its alternative, relocate, exchange) choose the
direction. The other model, a pair of end nodes with a forced arc between them, needs a big
penalty on every arc that leaves an end for anything but its partner: that distorts the
distances the makespan dimension adds up and turns most relocations into huge uphill moves,
which starves guided local search. The reference flies each pass in the direction it chose
(free, not the fleet's direction rule), so it is a lower yardstick than the rule allows.
"""

from __future__ import annotations

import hashlib
import json
import math
import random
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from auction.geo import LocalFrame, south_west_corner
from auction.model import Participant, Waypoint
from auctionlab.runner import fleet_at, fleet_spread, route_lengths
from ground.pv_layout import DEFAULT_ORIGIN, pv_plant_layout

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


PASS_KINDS = ("fixed-tilt", "tracker")
THERMAL_GSD_M = 0.03
UNLIMITED_ENDURANCE_S = 1e6  # one sortie per drone: batteries never bind (sorties come later)


def pass_plant(kind: str, count: int, seed: int) -> tuple[tuple[Waypoint, ...], float]:
    """`count` passes over a generated plant and its area (ha): one flight line along each row
    of panels, cut into passes at the service roads between blocks, flown at the thermal
    preset's altitude for 3 cm/px. `fixed-tilt`: rows 8-11 m apart, blocks of 4-6 tables of
    20-35 m, lines east-west; `tracker`: single-axis rows 5.5-7 m apart, 60-100 m long,
    lines north-south. Blocks tile a roughly square plant, turned by up to 12 degrees."""
    from survey.camera import camera_preset

    if kind not in PASS_KINDS:
        raise ValueError(f"kind {kind!r} must be one of {PASS_KINDS}")
    rng = random.Random(seed)
    if kind == "fixed-tilt":
        pitch, length = rng.uniform(8.0, 11.0), rng.randint(4, 6) * rng.uniform(20.0, 35.0)
        lines, road = rng.randint(10, 20), rng.uniform(8.0, 15.0)
    else:
        pitch, length = rng.uniform(5.5, 7.0), rng.uniform(60.0, 100.0)
        lines, road = rng.randint(12, 24), rng.uniform(6.0, 12.0)
    alt = camera_preset("thermal-640").altitude_for_gsd(THERMAL_GSD_M)
    block_along, block_across = length + road, lines * pitch + road
    blocks = max(1, math.ceil(count / lines))
    cols = max(1, round(math.sqrt(blocks * block_across / block_along)))
    turn = math.radians(rng.uniform(-12.0, 12.0))
    rows: list[tuple[str, float, float, float, float]] = []
    for b in range(blocks):
        for r in range(lines):
            if len(rows) == count:
                break
            x = (b % cols) * block_along
            y = (b // cols) * block_across + r * pitch
            rows.append((f"B{b + 1}-L{r + 1}", x, y, x + length, y))

    def en(along: float, across: float) -> tuple[float, float]:
        e, n = (along, across) if kind == "fixed-tilt" else (across, along)
        return e * math.cos(turn) - n * math.sin(turn), e * math.sin(turn) + n * math.cos(turn)
    pts = np.array([[*en(x0, y), *en(x1, y1)] for _, x0, y, x1, y1 in rows]).reshape(-1, 2, 2)
    pts -= pts.reshape(-1, 2).min(axis=0)
    flat = pts.reshape(-1, 2)
    enu = np.column_stack([flat, np.full(len(flat), alt)])
    geo = LocalFrame(*DEFAULT_ORIGIN, 0.0).to_geodetic(enu).reshape(-1, 2, 3)
    wps = tuple(Waypoint(rid, float(a[0]), float(a[1]), float(a[2]),
                         end=(float(z[0]), float(z[1]), float(z[2])))
                for (rid, *_), (a, z) in zip(rows, geo, strict=True))
    span = flat.max(axis=0)
    return wps, float(span[0] * span[1] / 10_000)


def pass_instance(kind: str, n: int, m: int, seed: int, launch: str) -> Instance:
    """A pass plant (`pass_plant`) with `n` drones at its south-west corner (`common`) or
    spread over it (`spread`), as `pv_instance` places them, with batteries that never bind
    (as in the OR-Tools reference)."""
    wps, _ = pass_plant(kind, m, seed)
    if launch == "common":
        drones = fleet_at(south_west_corner((w.lat, w.lon) for w in wps), n,
                          endurance_s=UNLIMITED_ENDURANCE_S)
    else:
        drones = fleet_spread(wps, n, endurance_s=UNLIMITED_ENDURANCE_S)
    return Instance(f"{kind} {n}/{m} {launch}", wps, drones)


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


def has_passes(inst: Instance) -> bool:
    return any(w.end is not None for w in inst.waypoints)


def _frame(inst: Instance) -> LocalFrame:
    ends = [w.end_position for w in inst.waypoints]
    return LocalFrame(min([d.lat for d in inst.drones] + [w.lat for w in inst.waypoints]
                          + [e[0] for e in ends]),
                      min([d.lon for d in inst.drones] + [w.lon for w in inst.waypoints]
                          + [e[1] for e in ends]), 0.0)


def pass_geometry(inst: Instance) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(drone starts (N, 3), work ends (M, 2, 3)) in ENU metres."""
    frame = _frame(inst)
    wps = inst.waypoints
    ends = [w.end_position for w in wps]
    first = frame.to_enu([w.lat for w in wps], [w.lon for w in wps], [w.alt_m for w in wps])
    second = frame.to_enu([e[0] for e in ends], [e[1] for e in ends], [e[2] for e in ends])
    starts = frame.to_enu([d.lat for d in inst.drones], [d.lon for d in inst.drones],
                          [d.alt_m for d in inst.drones])
    return starts, np.stack([first, second], axis=1).reshape(-1, 2, 3)


def _pass_lower_bound(inst: Instance) -> float:
    """The bound of `makespan_lower_bound` with passes: a pass must be reached and flown; the
    legs of all routes span the passes (nearest ends) with the starts merged, and every pass
    is flown once."""
    starts, ends = pass_geometry(inst)
    own = np.linalg.norm(ends[:, 1] - ends[:, 0], axis=1)
    to_start = np.linalg.norm(ends[None, :, :, :] - starts[:, None, None, :], axis=3)
    best = to_start.min(axis=(0, 2))
    farthest = float((best + own).max())
    done = np.zeros(len(best), dtype=bool)
    total = 0.0
    for _ in range(len(best)):
        j = int(np.argmin(np.where(done, np.inf, best)))
        total += float(best[j])
        done[j] = True
        gap = np.linalg.norm(ends[:, :, None, :] - ends[j][None, None, :, :], axis=3)
        best = np.minimum(best, gap.min(axis=(1, 2)))
    return max(farthest, (total + float(own.sum())) / inst.n)


def makespan_lower_bound(inst: Instance) -> float:
    """max(farthest waypoint from its nearest start, MST/N): every waypoint must be reached,
    and the routes together span the waypoints with the starts merged into one node."""
    if not inst.waypoints:
        return 0.0
    if has_passes(inst):
        return _pass_lower_bound(inst)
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
        [[w.id, w.lat, w.lon, w.alt_m, *([list(w.end)] if w.end else [])]
         for w in inst.waypoints],
        [[d.id, d.lat, d.lon, d.alt_m] for d in inst.drones],
        limit_s, objective, ortools.__version__,
        *([list(CAP_FACTORS), FIRST_SOLUTION_S] if has_passes(inst) else []),
    ])
    return hashlib.sha256(payload.encode()).hexdigest()[:20]


@dataclass(frozen=True)
class Reference:
    """OR-Tools' routes and their makespan and total (metres); `reversed[d][i]`: the solver
    flies pass `routes[d][i]` from its end to its own position (pass plans only)."""

    routes: dict[str, list[str]]
    makespan_m: float
    total_m: float
    limit_s: float
    cached: bool
    reversed: dict[str, list[bool]] | None = None


def ortools_reference(inst: Instance, limit_s: float, objective: str = "makespan") -> Reference:
    """OR-Tools routing (guided local search, `limit_s` seconds) minimising the longest open
    route (`makespan`) or the total distance (`total`); cached per instance."""
    key = _key(inst, limit_s, objective)
    path = CACHE / f"ortools-{key}.json"
    cached = path.exists()
    if cached:
        stored = json.loads(path.read_text())
        routes, flips = stored["routes"], stored.get("reversed")
    else:
        began = time.perf_counter()
        routes, flips = _solve(inst, limit_s, objective)
        CACHE.mkdir(exist_ok=True)
        path.write_text(json.dumps({"label": inst.label, "limit_s": limit_s,
                                    "objective": objective, "routes": routes,
                                    "reversed": flips,
                                    "took_s": round(time.perf_counter() - began, 1)}))
    if flips is not None:
        lengths = directed_lengths(inst, routes, flips)
    else:
        lengths = route_lengths(routes, inst.waypoints, {d.id: d for d in inst.drones})
    return Reference(routes, max(lengths.values(), default=0.0), sum(lengths.values()), limit_s,
                     cached, flips)


def directed_lengths(inst: Instance, routes: dict[str, list[str]],
                     flips: dict[str, list[bool]]) -> dict[str, float]:
    """Each route's length (metres, no return) with every pass flown the way `flips` says."""
    starts, ends = pass_geometry(inst)
    index = {w.id: i for i, w in enumerate(inst.waypoints)}
    out = {}
    for k, d in enumerate(inst.drones):
        rows = [starts[k]]
        for w, flip in zip(routes.get(d.id, []), flips.get(d.id, []), strict=True):
            e = ends[index[w]]
            rows += [e[1], e[0]] if flip else [e[0], e[1]]
        pts = np.asarray(rows)
        out[d.id] = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
    return out


CAP_FACTORS = (1.05, 1.1, 1.15, 1.25, 1.5, 2.0)  # route caps tried, x the lower bound
FIRST_SOLUTION_S = 60.0  # wall clock: on a loaded machine 1000 passes need 10-30 s


def _solve(inst: Instance, limit_s: float, objective: str) -> tuple[
        dict[str, list[str]], dict[str, list[bool]] | None]:
    """OR-Tools routing over open routes (a dummy end node reached at no cost); a pass is two
    alternative directed nodes (see the module docstring). Routes, and for pass plans which
    passes each route flies from their end.

    From PATH_CHEAPEST_ARC, guided local search does not balance hundreds of passes within
    minutes (tracker 4/300: 2.8x the lower bound after 30 s, 2.4x after 120 s), so for a pass
    plan the makespan search first caps every route at the lowest of `CAP_FACTORS` x the lower
    bound that has a first solution within `FIRST_SOLUTION_S` (at 1.05 the same instance ends
    at 1.04x in 30 s); point plans are solved uncapped, as before."""
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2

    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PATH_CHEAPEST_ARC
    caps: list[int | None] = [None]
    if has_passes(inst) and objective == "makespan":
        bound = makespan_lower_bound(inst) * 100
        caps = [int(f * bound) for f in CAP_FACTORS] + [None]
    for cap in caps:
        model = _Model(inst, objective, cap)
        first = None
        if cap is not None:
            quick = pywrapcp.DefaultRoutingSearchParameters()
            quick.CopyFrom(params)
            quick.solution_limit = 1
            quick.time_limit.FromMilliseconds(int(FIRST_SOLUTION_S * 1000))
            first = model.routing.SolveWithParameters(quick)
            if first is None:
                continue
        params.local_search_metaheuristic = (
            routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH)
        params.time_limit.FromMilliseconds(int(limit_s * 1000))
        if first is not None:
            solution = model.routing.SolveFromAssignmentWithParameters(first, params)
        else:
            solution = model.routing.SolveWithParameters(params)
        if solution is None:
            break
        return model.routes(solution)
    raise RuntimeError(f"OR-Tools found no solution for {inst.label}")


class _Model:
    """One OR-Tools routing model of `inst`: a node per point, two alternative directed nodes
    per pass, open routes, and for `makespan` a distance dimension capped at `cap_cm`."""

    def __init__(self, inst: Instance, objective: str, cap_cm: int | None) -> None:
        from ortools.constraint_solver import pywrapcp

        self.inst = inst
        starts, ends = pass_geometry(inst)
        n = self.n = inst.n
        self.visits: list[tuple[int, bool]] = []  # (waypoint index, flown from its end)
        for i, w in enumerate(inst.waypoints):
            self.visits.append((i, False))
            if w.end is not None:
                self.visits.append((i, True))
        entry = np.vstack([starts] + [ends[i, 1 if f else 0][None, :] for i, f in self.visits])
        leave = np.vstack([starts] + [ends[i, 0 if f else 1][None, :] for i, f in self.visits])
        own = np.linalg.norm(leave - entry, axis=1)
        size = len(entry)
        end = size
        dist = np.linalg.norm(leave[:, None, :] - entry[None, :, :], axis=2) + own[None, :]
        matrix = np.zeros((size + 1, size + 1), dtype=np.int64)
        matrix[:size, :size] = np.rint(dist * 100).astype(np.int64)
        matrix[:, :n] = 10**9  # never go back to a start
        matrix[:, end] = 0
        self.manager = pywrapcp.RoutingIndexManager(size + 1, n, list(range(n)), [end] * n)
        routing = self.routing = pywrapcp.RoutingModel(self.manager)
        transit = routing.RegisterTransitMatrix(matrix.tolist())
        routing.SetArcCostEvaluatorOfAllVehicles(transit)
        by_item: dict[int, list[int]] = {}
        for v, (i, _) in enumerate(self.visits):
            by_item.setdefault(i, []).append(self.manager.NodeToIndex(n + v))
        for nodes in by_item.values():
            if len(nodes) == 2:
                routing.AddDisjunction(nodes)  # no penalty: exactly one of them is visited
        if objective == "makespan":
            routing.AddDimension(transit, 0, 10**10 if cap_cm is None else cap_cm, True,
                                 "distance")
            routing.GetDimensionOrDie("distance").SetGlobalSpanCostCoefficient(100)

    def routes(self, solution: Any) -> tuple[dict[str, list[str]], dict[str, list[bool]] | None]:
        inst, routing, n = self.inst, self.routing, self.n
        routes: dict[str, list[str]] = {}
        flips: dict[str, list[bool]] = {}
        for k, d in enumerate(inst.drones):
            index, route, flip = routing.Start(k), [], []
            while not routing.IsEnd(index):
                node = self.manager.IndexToNode(index)
                if node >= n:
                    i, f = self.visits[node - n]
                    route.append(inst.waypoints[i].id)
                    flip.append(f)
                index = solution.Value(routing.NextVar(index))
            routes[d.id], flips[d.id] = route, flip
        return routes, flips if has_passes(inst) else None
