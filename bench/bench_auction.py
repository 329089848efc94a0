"""Auction benchmark: convergence over real Zenoh, allocation quality vs a centralized solver,
and which re-auction scope gives the shorter mission. All baselines are measured in this run.

1. Convergence: N=5/M=30, N=10/M=200, N=20/M=1000 on PV-plant layouts from one launch
   point, one Zenoh process per drone on loopback; the baseline is the same rule computed
   centrally in this process (what the distribution costs), and its routes must be equal.
2. Quality: total distance and makespan of the paper's rule (`sga`) against OR-Tools routing
   (open routes from the launch point, guided local search, fixed time limit), each objective
   solved on its own, printed as ratios; on a tiny case OR-Tools is checked against the exact
   optimum by enumeration. The time limits keep the benchmark short: on the large case the
   makespan reference is far from optimal (compare it with the lower bound printed next to
   it, the distance to the farthest waypoint).
3. Scope: drones spread over the plant; a drone is lost at 40 % of its route; the survivors
   re-auction only its waypoints (`orphaned`) or every remaining one (`remaining`); the
   remaining mission (longest and total remaining route) and the messages are compared.
   Sections 1-3 measure the paper's rule (`sga`): the baseline of the allocation work.
4-6. The makespan-aware default (`minmax`) against sga and OR-Tools min-max routing, its
   convergence over Zenoh, and the CLI (see `bench.auction_makespan`).
7. Scope again, with minmax allocating and re-auctioning.
8-10. Pass plans: minmax against OR-Tools and the lower bound, its convergence over Zenoh,
   and what a plant-scale auction costs each member (see `bench.auction_passes`).

OR-Tools results are cached per instance under bench/.cache/ (see `bench.auction_reference`).
"""

from __future__ import annotations

import asyncio
import itertools
import math
import time
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from auction.costs import EuclideanCost
from auction.geo import LocalFrame, south_west_corner
from auction.messages import StartAuction
from auction.model import Assignment, AuctionId, Participant, Waypoint
from auction.registry import COSTS, PLUGINS
from auction.scope import Scope, merge_routes, plan_reauction
from auction.sga import greedy_reference
from auction.spec import default_origin, prepare
from auctionlab.runner import RunRequest, RunResult, fleet_at, run_auction_offline
from bench import auction_reference as reference
from ground.pv_layout import pv_plant_layout

CASES = ((5, 30), (10, 200), (20, 1000))
ORTOOLS_LIMIT_S = {30: 3, 200: 10, 1000: 20}
SEED = 1
PROGRESS = 0.4


Instance = tuple[tuple[Waypoint, ...], tuple[Participant, ...]]


def instance(n: int, m: int, seed: int = SEED) -> Instance:
    wps = tuple(p.to_auction(20.0) for p in pv_plant_layout(m, seed=seed))
    return wps, fleet_at(south_west_corner((w.lat, w.lon) for w in wps), n)


def enu_points(wps: Sequence[Waypoint], launch: Participant) -> NDArray[np.float64]:
    """Row 0 = launch, rows 1..M = waypoints, ENU metres (the frame the runner measures in)."""
    frame = LocalFrame(min([w.lat for w in wps] + [launch.lat]),
                       min([w.lon for w in wps] + [launch.lon]), 0.0)
    return frame.to_enu([launch.lat] + [w.lat for w in wps], [launch.lon] + [w.lon for w in wps],
                        [launch.alt_m] + [w.alt_m for w in wps])


def exact_routes(dist: NDArray[np.float64], n: int) -> tuple[float, float]:
    """Optimal (total, makespan) by enumeration: open-path TSP per subset (Held-Karp), then the
    best split of the waypoints into n subsets. Tiny cases only."""
    m = len(dist) - 1
    full = 1 << m
    best_path = np.full(full, math.inf)
    best_path[0] = 0.0
    ends = np.full((full, m), math.inf)
    for j in range(m):
        ends[1 << j, j] = dist[0, j + 1]
    for mask in range(1, full):
        for j in range(m):
            if not mask >> j & 1 or math.isinf(ends[mask, j]):
                continue
            for k in range(m):
                if not mask >> k & 1:
                    nxt = mask | 1 << k
                    ends[nxt, k] = min(ends[nxt, k], ends[mask, j] + dist[j + 1, k + 1])
        best_path[mask] = ends[mask].min()
    total, makespan = math.inf, math.inf
    for labels in itertools.product(range(n), repeat=m):
        masks = [0] * n
        for wp, v in enumerate(labels):
            masks[v] |= 1 << wp
        lengths = [best_path[mk] for mk in masks]
        total, makespan = min(total, sum(lengths)), min(makespan, max(lengths))
    return total, makespan


def run(request: RunRequest, transport: str) -> RunResult:
    return asyncio.run(run_auction_offline(request, transport))  # type: ignore[arg-type]


def centralized(wps: Sequence[Waypoint], drones: Sequence[Participant]) -> tuple[
        dict[str, list[str]], float]:
    """The paper's rule computed in one place, on the frame the fleet uses; (routes, seconds)."""
    start = StartAuction(auction=AuctionId(1, "x"), origin=default_origin(wps, drones),
                         waypoints=list(wps), participants=list(drones))
    began = time.perf_counter()
    spec = prepare(start, "x", None, PLUGINS, COSTS)
    alloc = greedy_reference(spec.states, spec.ends, EuclideanCost())
    took = time.perf_counter() - began
    return {d: [spec.waypoint_ids[i] for i in r] for d, r in alloc.routes.items()}, took


def convergence() -> dict[tuple[int, int], RunResult]:
    print("\n[1] convergence over real Zenoh (one process per drone, loopback); baseline: the "
          "same rule computed centrally")
    print(f"{'N':>3} {'M':>5} {'zenoh s':>8} {'central s':>9} {'ratio':>7} {'messages':>9} "
          f"{'msg/(N*M)':>9} {'rounds':>6}  converged, routes == centralized")
    results = {}
    for n, m in CASES:
        wps, drones = instance(n, m)
        ref, took = centralized(wps, drones)
        zenoh = run(RunRequest(wps, drones, plugin="sga", timeout_s=300.0), "zenoh")
        results[(n, m)] = zenoh
        print(f"{n:>3} {m:>5} {zenoh.wall_s:>8.3f} {took:>9.3f} "
              f"{zenoh.wall_s / max(took, 1e-9):>7.1f} {zenoh.messages:>9} "
              f"{zenoh.messages / (n * m):>9.2f} {zenoh.rounds:>6}  "
              f"{zenoh.converged and zenoh.agreed}, {zenoh.routes == ref}")
    return results


def quality(results: dict[tuple[int, int], RunResult]) -> None:
    print("\n[2] allocation quality: sga vs OR-Tools routing (centralized, same instance)")
    print(f"{'N':>3} {'M':>5} {'limit s':>7} {'sga total':>10} {'ort total':>10} {'ratio':>6} "
          f"{'sga span':>9} {'ort span':>9} {'ratio':>6} {'span LB':>8}")
    n, m = 3, 8
    wps, drones = instance(n, m, seed=5)
    dist = _matrix(wps, drones[0])
    sga = run(RunRequest(wps, drones, plugin="sga"), "inproc")
    s_total, s_span = sga.total_distance_m, sga.makespan_m
    tiny = reference.Instance("3/8 common", wps, drones)
    o_total = reference.ortools_reference(tiny, 2, "total").total_m
    o_span = reference.ortools_reference(tiny, 2, "makespan").makespan_m
    e_total, e_span = exact_routes(dist, n)
    print(f"{n:>3} {m:>5} {2:>7} {s_total:>10.1f} {o_total:>10.1f} {s_total / o_total:>6.2f} "
          f"{s_span:>9.1f} {o_span:>9.1f} {s_span / o_span:>6.2f} {dist[0].max():>8.1f}"
          f"   exact optimum: total "
          f"{e_total:.1f} (OR-Tools x{o_total / e_total:.3f}), makespan {e_span:.1f} "
          f"(OR-Tools x{o_span / e_span:.3f})")
    for (n, m), res in results.items():
        wps, drones = instance(n, m)
        dist = _matrix(wps, drones[0])
        limit = ORTOOLS_LIMIT_S[m]
        inst = reference.Instance(f"{n}/{m} common", wps, drones)
        o_total = reference.ortools_reference(inst, limit, "total").total_m
        o_span = reference.ortools_reference(inst, limit, "makespan").makespan_m
        print(f"{n:>3} {m:>5} {limit:>7} {res.total_distance_m:>10.1f} {o_total:>10.1f} "
              f"{res.total_distance_m / o_total:>6.2f} {res.makespan_m:>9.1f} {o_span:>9.1f} "
              f"{res.makespan_m / o_span:>6.2f} {dist[0].max():>8.1f}   busy drones: "
              f"{sum(1 for r in res.routes.values() if r)}/{n}")


def _matrix(wps: Sequence[Waypoint], launch: Participant) -> NDArray[np.float64]:
    pts = enu_points(wps, launch)
    return np.asarray(np.linalg.norm(pts[:, None, :] - pts[None, :, :], axis=2), np.float64)


def scope_comparison(plugin: str, section: int) -> None:
    print(f"\n[{section}] re-auction scope with {plugin}: a drone with work is lost at "
          f"{PROGRESS:.0%} of its route (remaining mission after the loss; mean over each such "
          "drone)")
    print(f"{'N':>3} {'M':>5} {'scope':>10} {'makespan m':>11} {'total m':>9} {'messages':>9} "
          f"{'wins':>5}")
    for n, m in ((5, 30), (10, 200)):
        wps, drones = instance(n, m, seed=SEED + 1)
        spread = tuple(Participant(d.id, w.lat, w.lon, 0.0)
                       for d, w in zip(drones, wps[:: max(1, m // n)], strict=False))
        first = run(RunRequest(wps, spread, plugin=plugin), "inproc")
        by_id = {w.id: w for w in wps}
        stats: dict[Scope, list[tuple[float, float, int]]] = {"orphaned": [], "remaining": []}
        for lost in [d for d, r in first.routes.items() if r]:
            done = {d: r[: int(len(r) * PROGRESS)] for d, r in first.routes.items()}
            todo = {d: r[len(done[d]):] for d, r in first.routes.items()}
            here = [_at(d, done[d.id], by_id) for d in spread if d.id != lost]
            remaining = [w for w in wps if not any(w.id in r for r in done.values())]
            for scope in ("orphaned", "remaining"):
                plan = plan_reauction(scope, remaining, todo, here, [lost])
                res = run(RunRequest(tuple(plan.waypoints), tuple(plan.participants),
                                     plugin=plugin, starters=(here[0].id,)), "inproc")
                routes = merge_routes(scope, todo, _assignment(res), [lost])
                starts = {d.id: d for d in here}
                lengths = [_length(starts[d], r, by_id) for d, r in routes.items()]
                stats[scope].append((max(lengths), sum(lengths), res.messages))
        wins = {s: sum(1 for a, b in zip(stats[s], stats[_other(s)], strict=True)
                       if a[0] < b[0]) for s in stats}
        for scope, rows in stats.items():
            arr = np.array(rows)
            print(f"{n:>3} {m:>5} {scope:>10} {arr[:, 0].mean():>11.1f} {arr[:, 1].mean():>9.1f} "
                  f"{arr[:, 2].mean():>9.0f} {wins[scope]:>5}")
        shorter = min(stats, key=lambda s: np.mean([r[0] for r in stats[s]]))
        ratio = (np.mean([r[0] for r in stats["remaining"]])
                 / np.mean([r[0] for r in stats["orphaned"]]))
        print(f"    shorter mission: {shorter} (makespan remaining/orphaned = {ratio:.2f})")


def _other(scope: Scope) -> Scope:
    return "remaining" if scope == "orphaned" else "orphaned"


def _at(drone: Participant, flown: Sequence[str], by_id: dict[str, Waypoint]) -> Participant:
    if not flown:
        return drone
    w = by_id[flown[-1]]
    return Participant(drone.id, w.lat, w.lon, w.alt_m, home=drone.home_position)


def _length(start: Participant, route: Sequence[str], by_id: dict[str, Waypoint]) -> float:
    stops = [by_id[w] for w in route]
    frame = LocalFrame(start.lat, start.lon, 0.0)
    pts = frame.to_enu([start.lat] + [w.lat for w in stops], [start.lon] + [w.lon for w in stops],
                       [start.alt_m] + [w.alt_m for w in stops])
    return float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()) if stops else 0.0


def _assignment(res: RunResult) -> Assignment:
    return Assignment(AuctionId(1, "x"), {d: tuple(r) for d, r in res.routes.items()},
                      tuple(res.unassigned), tuple(res.routes), (), res.digest, res.rounds, "")


def main() -> None:
    import logging

    import structlog

    structlog.configure(wrapper_class=structlog.make_filtering_bound_logger(logging.WARNING))
    from bench import auction_makespan, auction_passes

    started = time.perf_counter()
    results = convergence()
    quality(results)
    scope_comparison("sga", 3)
    auction_makespan.main()
    scope_comparison("minmax", 7)
    auction_passes.main()
    print(f"\nbench_auction total {time.perf_counter() - started:.0f} s")


if __name__ == "__main__":
    main()
