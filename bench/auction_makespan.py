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
WEAK_REFERENCE = 1.5  # a reference this far above the lower bound judges nothing


def makespan_limit_s(m: int) -> float:
    """OR-Tools search time per instance: at least 60 s, more where it is still improving."""
    return 300.0 if m >= 1000 else 60.0


@dataclass
class Row:
    inst: Instance
    lb: float
    ref: Reference | None
    sga_span: float
    sga_total: float
    mm: RunResult
    central_s: float
    same_routes: bool


def central(inst: Instance, plugin: str) -> tuple[dict[str, list[str]], float]:
    """`plugin`'s routes computed in one process, and the seconds it took."""
    start = StartAuction(auction=AuctionId(1, "x"), plugin=plugin,
                         origin=default_origin(inst.waypoints, inst.drones),
                         waypoints=list(inst.waypoints), participants=list(inst.drones))
    began = time.perf_counter()
    spec = prepare(start, "x", None, PLUGINS, COSTS)
    if plugin == "sga":
        alloc = greedy_reference(spec.states, spec.ends, spec.cost)
    else:
        alloc = run_lockstep(PLUGINS[plugin], spec).allocation
    took = time.perf_counter() - began
    return {d: [spec.waypoint_ids[i] for i in r] for d, r in alloc.routes.items()}, took


def measure(inst: Instance, limit_s: float | None) -> Row:
    """sga computed centrally, minmax over Zenoh and centrally, OR-Tools given `limit_s`
    (None: no reference) and the lower bound, on one instance."""
    ref = ortools_reference(inst, limit_s) if limit_s is not None else None
    sga_routes, _ = central(inst, "sga")
    sga = route_lengths(sga_routes, inst.waypoints, {d.id: d for d in inst.drones})
    here, took = central(inst, "minmax")
    mm = asyncio.run(run_auction_offline(RunRequest(inst.waypoints, inst.drones,
                                                    plugin="minmax", timeout_s=300.0), "zenoh"))
    same = mm.routes == here
    return Row(inst, makespan_lower_bound(inst), ref, max(sga.values()), sum(sga.values()), mm,
               took, same)


def quality_table(rows: list[Row], title: str, width: int = 17) -> None:
    """Makespan and total distance of sga and minmax as ratios to OR-Tools (to the lower
    bound where there is no reference)."""
    print(title)
    print(f"{'instance':<{width}} {'LB m':>7} {'OR-T m':>8} {'sga':>6} {'minmax':>7} "
          f"{'mm/LB':>6} {'OR-T tot':>9} {'sga':>6} {'minmax':>7} {'busy':>6}  "
          f"goal <= {GOAL_RATIO:.2f}")
    met = judged = 0
    for r in rows:
        busy = sum(1 for x in r.mm.routes.values() if x)
        if r.ref is None:
            print(f"{r.inst.label:<{width}} {r.lb:>7.1f} {'-':>8} {r.sga_span / r.lb:>6.2f} "
                  f"{r.mm.makespan_m / r.lb:>7.2f} {r.mm.makespan_m / r.lb:>6.2f} {'-':>9} "
                  f"{'-':>6} {'-':>7} {busy:>3}/{r.inst.n:<2}  (no reference: ratios to LB)")
            continue
        o_span, o_total = r.ref.makespan_m, r.ref.total_m
        ratio = r.mm.makespan_m / o_span
        weak = o_span > WEAK_REFERENCE * r.lb
        ok = ratio <= GOAL_RATIO and r.mm.converged
        if not weak:
            met += ok
            judged += 1
        verdict = (f"weak reference ({o_span / r.lb:.1f}x LB): not judged" if weak
                   else "met" if ok else "MISSED")
        print(f"{r.inst.label:<{width}} {r.lb:>7.1f} {o_span:>8.1f} {r.sga_span / o_span:>6.2f} "
              f"{ratio:>7.2f} {r.mm.makespan_m / r.lb:>6.2f} {o_total:>9.1f} "
              f"{r.sga_total / o_total:>6.2f} {r.mm.total_distance_m / o_total:>7.2f} "
              f"{busy:>3}/{r.inst.n:<2}  {verdict}"
              f"{'' if r.ref.cached else ' (OR-Tools solved now)'}")
    print(f"    minmax within {GOAL_RATIO:.2f}x of OR-Tools on {met}/{judged} instances")


def convergence_table(rows: list[Row], title: str, width: int = 17) -> None:
    print(title)
    print(f"{'instance':<{width}} {'zenoh s':>8} {'central s':>9} {'messages':>9} "
          f"{'msg/(N*M)':>9} {'rounds':>6}  converged, agreed, routes == central")
    for r in rows:
        n, m = r.inst.n, r.inst.m
        print(f"{r.inst.label:<{width}} {r.mm.wall_s:>8.3f} {r.central_s:>9.3f} "
              f"{r.mm.messages:>9} {r.mm.messages / (n * m):>9.3f} {r.mm.rounds:>6}  "
              f"{r.mm.converged}, {r.mm.agreed}, {r.same_routes}")
    big = [r for r in rows if r.inst.n == 20 and r.inst.m == 1000]
    for r in big:
        verdict = "met" if r.mm.wall_s <= GOAL_WALL_S else "MISSED"
        print(f"    {r.inst.label}: {r.mm.wall_s:.2f} s (goal <= {GOAL_WALL_S:.0f} s: {verdict})")


def cli_check(rows: list[Row]) -> None:
    print("\n[6] the CLI: pvswarm auction run --random 108 --drones 6 --json (in-process)")
    ref = next(r.ref for r in rows if r.inst.label == "6/108 common")
    assert ref is not None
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
    rows = [measure(pv_instance(n, m, seed, launch), makespan_limit_s(m)) for n, m, seed in CASES
            for launch in LAUNCHES]
    quality_table(rows, "\n[4] mission time: makespan and total distance as ratios to OR-Tools "
                  f"min-max routing (guided local search; {makespan_limit_s(30):.0f} s per "
                  f"instance, {makespan_limit_s(1000):.0f} s at M=1000; cached in bench/.cache)")
    convergence_table(rows, "\n[5] minmax convergence over real Zenoh (one process per drone, "
                      "loopback); baseline: the same plugin computed in one process")
    cli_check(rows)
    return rows
