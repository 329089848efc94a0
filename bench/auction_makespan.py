"""Mission time: the makespan-aware default (`minmax`) against the paper's rule (`sga`) and a
centralized OR-Tools min-max reference, on the same PV-plant instances, and its convergence
over real Zenoh. Part of `bench_auction` (sections 4-6).

4. For N=5/M=30, N=6/M=108, N=10/M=200, N=20/M=1000, from one launch point and from spread
   starts: makespan and total distance of sga, minmax (run over Zenoh, one process per drone)
   and OR-Tools (`MAKESPAN_LIMIT_S` per instance, cached under bench/.cache), as ratios to
   OR-Tools; minmax's gap to the lower bound max(farthest waypoint, MST/N).
5. Convergence of those minmax runs: wall time and messages over Zenoh, rounds, and whether
   the routes equal the same plugin computed in one process (`auction.lockstep`).
6. The CLI as a user runs it: `pvswarm auction run --random 108 --drones 6 --json` against
   the OR-Tools reference of that very instance.
"""

from __future__ import annotations

import asyncio
import json
import subprocess
import sys
import time
from dataclasses import dataclass

from auction.lockstep import run_lockstep
from auction.messages import StartAuction
from auction.model import AuctionId
from auction.registry import COSTS, PLUGINS
from auction.sga import greedy_reference
from auction.spec import default_origin, prepare
from auctionlab.runner import RunRequest, RunResult, route_lengths, run_auction_offline
from bench.auction_reference import (
    Instance,
    Reference,
    makespan_lower_bound,
    ortools_reference,
    pv_instance,
)

CASES = ((5, 30, 1), (6, 108, 0), (10, 200, 1), (20, 1000, 1))
LAUNCHES = ("common", "spread")
GOAL_RATIO = 1.10
GOAL_WALL_S = 2.0


def makespan_limit_s(m: int) -> float:
    """OR-Tools search time per instance: at least 60 s, more where it is still improving."""
    return 300.0 if m >= 1000 else 60.0


@dataclass
class Row:
    inst: Instance
    lb: float
    ref: Reference
    sga_span: float
    sga_total: float
    mm: RunResult
    central_s: float
    same_routes: bool


def _central(inst: Instance, plugin: str) -> tuple[dict[str, list[str]], float]:
    start = StartAuction(auction=AuctionId(1, "x"), plugin=plugin,
                         origin=default_origin(inst.waypoints, inst.drones),
                         waypoints=list(inst.waypoints), participants=list(inst.drones))
    began = time.perf_counter()
    spec = prepare(start, "x", None, PLUGINS, COSTS)
    if plugin == "sga":
        alloc = greedy_reference(spec.states, spec.enu, spec.cost)
    else:
        alloc = run_lockstep(PLUGINS[plugin], spec).allocation
    took = time.perf_counter() - began
    return {d: [spec.waypoint_ids[i] for i in r] for d, r in alloc.routes.items()}, took


def measure(inst: Instance) -> Row:
    ref = ortools_reference(inst, makespan_limit_s(inst.m))
    sga_routes, _ = _central(inst, "sga")
    sga = route_lengths(sga_routes, inst.waypoints, {d.id: d for d in inst.drones})
    central, took = _central(inst, "minmax")
    mm = asyncio.run(run_auction_offline(RunRequest(inst.waypoints, inst.drones,
                                                    plugin="minmax", timeout_s=300.0), "zenoh"))
    same = mm.routes == central
    return Row(inst, makespan_lower_bound(inst), ref, max(sga.values()), sum(sga.values()), mm,
               took, same)


def quality_table(rows: list[Row]) -> None:
    print("\n[4] mission time: makespan and total distance as ratios to OR-Tools min-max routing "
          f"(guided local search; {makespan_limit_s(30):.0f} s per instance, "
          f"{makespan_limit_s(1000):.0f} s at M=1000; cached in bench/.cache)")
    print(f"{'instance':<17} {'LB m':>7} {'OR-T m':>8} {'sga':>6} {'minmax':>7} {'mm/LB':>6} "
          f"{'OR-T tot':>9} {'sga':>6} {'minmax':>7} {'busy':>6}  goal <= {GOAL_RATIO:.2f}")
    met = 0
    for r in rows:
        o_span, o_total = r.ref.makespan_m, r.ref.total_m
        ratio = r.mm.makespan_m / o_span
        ok = ratio <= GOAL_RATIO and r.mm.converged
        met += ok
        busy = sum(1 for x in r.mm.routes.values() if x)
        print(f"{r.inst.label:<17} {r.lb:>7.1f} {o_span:>8.1f} {r.sga_span / o_span:>6.2f} "
              f"{ratio:>7.2f} {r.mm.makespan_m / r.lb:>6.2f} {o_total:>9.1f} "
              f"{r.sga_total / o_total:>6.2f} {r.mm.total_distance_m / o_total:>7.2f} "
              f"{busy:>3}/{r.inst.n:<2}  {'met' if ok else 'MISSED'}"
              f"{'' if r.ref.cached else ' (OR-Tools solved now)'}")
    print(f"    minmax within {GOAL_RATIO:.2f}x of OR-Tools on {met}/{len(rows)} instances")


def convergence_table(rows: list[Row]) -> None:
    print("\n[5] minmax convergence over real Zenoh (one process per drone, loopback); baseline: "
          "the same plugin computed in one process")
    print(f"{'instance':<17} {'zenoh s':>8} {'central s':>9} {'messages':>9} {'msg/(N*M)':>9} "
          f"{'rounds':>6}  converged, agreed, routes == central")
    for r in rows:
        n, m = r.inst.n, r.inst.m
        print(f"{r.inst.label:<17} {r.mm.wall_s:>8.3f} {r.central_s:>9.3f} {r.mm.messages:>9} "
              f"{r.mm.messages / (n * m):>9.3f} {r.mm.rounds:>6}  {r.mm.converged}, "
              f"{r.mm.agreed}, {r.same_routes}")
    big = [r for r in rows if r.inst.n == 20 and r.inst.m == 1000]
    for r in big:
        verdict = "met" if r.mm.wall_s <= GOAL_WALL_S else "MISSED"
        print(f"    {r.inst.label}: {r.mm.wall_s:.2f} s (goal <= {GOAL_WALL_S:.0f} s: {verdict})")


def cli_check(rows: list[Row]) -> None:
    print("\n[6] the CLI: pvswarm auction run --random 108 --drones 6 --json (in-process)")
    ref = next(r.ref for r in rows if r.inst.label == "6/108 common")
    out = subprocess.run(
        [sys.executable, "-m", "pvswarm", "auction", "run", "--random", "108",
         "--drones", "6", "--json"], capture_output=True, text=True, timeout=300, check=False)
    if out.returncode != 0:
        print(f"    FAILED (exit {out.returncode}): {out.stderr[-500:]}")
        return
    got = json.loads(out.stdout)
    ratio = got["makespan_m"] / ref.makespan_m
    print(f"    plugin {got['plugin']}: makespan {got['makespan_m']:.1f} m vs OR-Tools "
          f"{ref.makespan_m:.1f} m = {ratio:.3f} ({'met' if ratio <= GOAL_RATIO else 'MISSED'}"
          f" <= {GOAL_RATIO:.2f}); {got['messages']} messages, {got['rounds']} rounds, "
          f"{got['wall_s']:.3f} s")


def main() -> list[Row]:
    rows = [measure(pv_instance(n, m, seed, launch)) for n, m, seed in CASES
            for launch in LAUNCHES]
    quality_table(rows)
    convergence_table(rows)
    cli_check(rows)
    return rows
