"""Point plans whose allocations are pinned (`point_plans.json`): the results every plugin gave
them before work units could be passes, so a change to the allocators that alters what a point
plan gets shows up as a failing test rather than as a quiet drift.

Regenerate the file (only when a change of point results is intended and explained) with
`python -m tests.auction.point_plans`.
"""

from __future__ import annotations

import hashlib
import json
import random
from collections.abc import Iterator
from pathlib import Path

import msgspec

from auction.lockstep import run_lockstep
from auction.messages import StartAuction
from auction.model import AuctionId, Participant, Waypoint
from auction.registry import COSTS, PLUGINS
from auction.scope import plan_reauction
from auction.spec import default_origin, prepare
from ground.pv_layout import pv_plant_layout
from tests.auction.instances import drones, tired, waypoints

PINNED = Path(__file__).with_name("point_plans.json")


def _start(wps: list[Waypoint], parts: list[Participant], plugin: str,
           cost: str = "euclidean") -> StartAuction:
    return StartAuction(auction=AuctionId(1, "d1"), plugin=plugin, cost=cost,
                        origin=default_origin(wps, parts), waypoints=wps, participants=parts)


def cases() -> Iterator[tuple[str, StartAuction]]:
    """Named point auctions: random grids and PV layouts, common and spread launches, tight
    batteries, mixed speeds and committed work, both plugins and both cost functions."""
    for plugin in ("minmax", "sga"):
        for seed in range(12):
            rng = random.Random(seed)
            n, m = rng.randint(1, 8), rng.randint(0, 60)
            spread = seed % 2 == 1
            yield (f"{plugin}/grid/{seed}",
                   _start(waypoints(rng, m), drones(rng, n, spread=spread), plugin))
        for seed in range(6):
            rng = random.Random(100 + seed)
            n, m = rng.randint(1, 6), rng.randint(0, 50)
            wps = waypoints(rng, m, size_m=900.0)
            cost = "energy" if plugin == "sga" else "euclidean"
            yield f"{plugin}/tired/{seed}", _start(wps, tired(rng, n), plugin, cost)
        big = ((20, 400, 2),) if plugin == "minmax" else ()
        for n, m, seed in ((5, 30, 1), (6, 108, 0), (10, 200, 3), *big):
            wps = [p.to_auction(20.0) for p in pv_plant_layout(m, seed=seed)]
            launch = (min(w.lat for w in wps), min(w.lon for w in wps))
            common = [Participant(f"d{i + 1}", *launch, 0.0) for i in range(n)]
            spread = [Participant(f"d{i + 1}", wps[i * m // n].lat, wps[i * m // n].lon, 0.0)
                      for i in range(n)]
            yield f"{plugin}/pv/{n}-{m}/common", _start(wps, common, plugin)
            yield f"{plugin}/pv/{n}-{m}/spread", _start(wps, spread, plugin)


def outcome(start: StartAuction) -> dict[str, object]:
    """What the auction gives: routes (waypoint ids) and unassigned, as the oracle computes."""
    spec = prepare(start, "x", None, PLUGINS, COSTS)
    alloc = run_lockstep(PLUGINS[start.plugin], spec).allocation
    ids = spec.waypoint_ids
    return {"routes": {d: [ids[i] for i in r] for d, r in sorted(alloc.routes.items())},
            "unassigned": [ids[i] for i in alloc.unassigned]}


def orphaned_outcome(start: StartAuction, first: dict[str, object]) -> dict[str, object]:
    """The `orphaned` re-auction after the first drone with work in `first` (the outcome of
    `start`) is lost: the participants (moved to their route ends) and what they win."""
    routes = first["routes"]
    assert isinstance(routes, dict)
    lost = next((d for d, r in routes.items() if r), None)
    if lost is None or len(start.participants) < 2:
        return {}
    survivors = [p for p in start.participants if p.id != lost]
    plan = plan_reauction("orphaned", start.waypoints, routes, survivors, [lost])
    again = msgspec.structs.replace(start, waypoints=plan.waypoints,
                                    participants=plan.participants,
                                    origin=default_origin(plan.waypoints, plan.participants))
    return {"participants": [msgspec.to_builtins(p) for p in plan.participants],
            "result": outcome(again) if plan.waypoints else {}}


def fingerprint(value: object) -> str:
    return hashlib.sha256(json.dumps(value, sort_keys=True).encode()).hexdigest()[:16]


def results(start: StartAuction) -> dict[str, str]:
    first = outcome(start)
    return {"allocation": fingerprint(first),
            "orphaned": fingerprint(orphaned_outcome(start, first))}


def pinned_results() -> dict[str, dict[str, str]]:
    return {name: results(start) for name, start in cases()}


if __name__ == "__main__":
    PINNED.write_text(json.dumps(pinned_results(), indent=1, sort_keys=True) + "\n")
    print(f"wrote {PINNED}")
