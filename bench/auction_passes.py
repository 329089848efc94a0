"""Pass allocation: minmax on plans of passes against OR-Tools and the lower bound, the paper's
rule beside it, convergence over Zenoh, and what a plant-scale auction costs. Part of
`bench_auction` (sections 8-10); `python -m bench.auction_passes` runs them alone.

8. Pass plans over generated fixed-tilt and tracker plants (`auction_reference.pass_plant`:
   one line along each row of panels, cut into passes at the roads), 100 to 3000 passes, 2 to
   20 drones, from one launch point and spread over the plant; batteries never bind. Makespan
   and total distance of sga (centrally) and minmax (over Zenoh) as ratios to OR-Tools (each
   pass two alternative directed nodes, flown the way the solver likes, so a lower yardstick
   than the fleet's direction rule allows; `pass_limit_s` per instance, cached under
   bench/.cache) and minmax's ratio to the lower bound. At 3000 passes there is no reference
   (its 6000-node matrix does not fit this machine's memory in OR-Tools' Python API): ratios
   to the lower bound.
9. Convergence of those minmax runs over Zenoh.
10. Plant scale, N=20/M=3000 and smaller fleets on the same 3000 passes: the StartAuction's
    and the largest bid's size on the wire, rounds, each member's own CPU time for the whole
    auction (its plugin's calls, measured in one process: max and median over members), and
    the same with batteries that bind (default endurance, most passes left out).
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeVar

import msgspec

from auction.lockstep import run_lockstep
from auction.messages import Bid, StartAuction
from auction.model import AuctionId
from auction.plugin import AuctionContext, AuctionPlugin, BidChoice, PluginFactory, ReceivedBid
from auction.registry import COSTS, PLUGINS
from auction.sortie_clock import SortieTerms
from auction.spec import default_origin, prepare
from bench.auction_makespan import Row, convergence_table, measure, quality_table
from bench.auction_reference import Instance, pass_instance
from swarmlink.messages import MessageRegistry

CASES = (("fixed-tilt", 2, 100, 1), ("tracker", 4, 300, 2), ("fixed-tilt", 10, 1000, 3),
         ("tracker", 20, 1000, 4), ("tracker", 20, 3000, 5))
LAUNCHES = ("common", "spread")
NO_REFERENCE_ABOVE = 1000
SCALE = (("tracker", 20, "common"), ("fixed-tilt", 20, "spread"), ("tracker", 10, "common"),
         ("tracker", 2, "common"))
SCALE_M = 3000
SCALE_SORTIES = SortieTerms(endurance_s=1800.0, reserve_pct=25.0, swap_time_s=60.0,
                            cruise_m_s=8.0, hover_s=1.0, altitude_m=30.0)
"""The third row of each plant-scale instance: 30 min batteries swapped in 60 s, the routes
priced as flown in sorties (`auction.sortie_clock`)."""
LABEL_WIDTH = 28
T = TypeVar("T")


def pass_limit_s(m: int) -> float | None:
    """OR-Tools search time per pass instance (None: no reference)."""
    if m > NO_REFERENCE_ABOVE:
        return None
    return 30.0 if m <= 300 else 120.0


@dataclass
class MemberCost:
    """What each member spent on one auction: CPU seconds in its own plugin, the largest bid
    extra it sent (bytes)."""

    cpu_s: dict[str, float]
    largest_extra: int
    rounds: int
    unassigned: int


def member_costs(inst: Instance, sorties: SortieTerms | None = None
                 ) -> tuple[MemberCost, int, float]:
    """Each member's own cost in a minmax auction of `inst` (routes priced as flown in
    `sorties`, if given) computed in one process; the StartAuction's bytes on the wire; the
    whole computation's seconds."""
    start = StartAuction(auction=AuctionId(1, "d1"), origin=default_origin(inst.waypoints,
                                                                           inst.drones),
                         waypoints=list(inst.waypoints), participants=list(inst.drones),
                         sorties=sorties)
    registry = MessageRegistry()
    registry.add(StartAuction)
    size = len(registry.encode(start))
    spec = prepare(start, "x", None, PLUGINS, COSTS)
    cpu: dict[str, float] = {}
    extra = [0]
    began = time.process_time()
    result = run_lockstep(_timed(PLUGINS["minmax"], cpu, extra), spec)
    took = time.process_time() - began
    return (MemberCost(cpu, extra[0], result.rounds, len(result.allocation.unassigned)), size,
            took)


def _timed(factory: PluginFactory, cpu: dict[str, float], extra: list[int]) -> PluginFactory:
    """`factory`'s plugins, with each member's time in its own calls added to `cpu`."""

    def make(ctx: AuctionContext) -> AuctionPlugin:
        plugin = factory(ctx)
        me = ctx.self_id
        bid, take = plugin.next_bid, plugin.on_bid_received

        def timed(call: Callable[[], T]) -> T:
            began = time.process_time()
            try:
                return call()
            finally:
                cpu[me] = cpu.get(me, 0.0) + time.process_time() - began

        def next_bid() -> BidChoice:
            choice = timed(bid)
            extra[0] = max(extra[0], len(choice.extra))
            return choice

        def on_bid_received(received: ReceivedBid) -> None:
            timed(lambda: take(received))

        setattr(plugin, "next_bid", next_bid)  # noqa: B010 - instance attribute wraps the method
        setattr(plugin, "on_bid_received", on_bid_received)  # noqa: B010
        return plugin

    return make


def _bid_bytes(extra: int) -> int:
    registry = MessageRegistry()
    registry.add(Bid)
    bid = Bid(auction=AuctionId(1, "d1"), spec="0" * 16, excluded=[], round=0, bidder="d20",
              waypoint=None, cost=None, extra=b"\x00" * extra)
    return len(registry.encode(bid))


def scale_table() -> None:
    print(f"\n[10] plant scale: {SCALE_M} passes, minmax computed in one process; CPU is each "
          "member's own plugin time for the whole auction")
    print(f"{'instance':<{LABEL_WIDTH}} {'start kB':>8} {'bid kB':>7} {'rounds':>6} "
          f"{'cpu max s':>9} {'cpu med s':>9} {'all s':>7} {'left out':>8}")
    for kind, n, launch in SCALE:
        inst = pass_instance(kind, n, SCALE_M, 5, launch)
        variants = ((inst.label, inst, None), (f"{inst.label} 1 battery", _one_battery(inst), None),
                    (f"{inst.label} sorties", inst, SCALE_SORTIES))
        for label, work, sorties in variants:
            cost, size, took = member_costs(work, sorties)
            times = list(cost.cpu_s.values())
            print(f"{label:<{LABEL_WIDTH}} {size / 1000:>8.1f} "
                  f"{_bid_bytes(cost.largest_extra) / 1000:>7.1f} {cost.rounds:>6} "
                  f"{max(times):>9.2f} {statistics.median(times):>9.2f} {took:>7.2f} "
                  f"{cost.unassigned:>8}")


def _one_battery(inst: Instance) -> Instance:
    """`inst` with the default battery (30 min at 8 m/s, 25 % reserve): most of a plant
    this size is left out until sorties are planned."""
    drones = tuple(msgspec.structs.replace(d, endurance_s=1800.0) for d in inst.drones)
    return Instance(inst.label, inst.waypoints, drones)


def main() -> list[Row]:
    rows = [measure(pass_instance(kind, n, m, seed, launch), pass_limit_s(m))
            for kind, n, m, seed in CASES for launch in LAUNCHES]
    quality_table(rows, "\n[8] pass plans: makespan and total distance as ratios to OR-Tools "
                  "(each pass two alternative directed nodes, free direction; "
                  f"{pass_limit_s(300):.0f} s per instance, {pass_limit_s(1000):.0f} s at 1000 "
                  "passes; cached in bench/.cache); to the lower bound at 3000",
                  width=LABEL_WIDTH)
    convergence_table(rows, "\n[9] minmax on pass plans over real Zenoh (one process per drone, "
                      "loopback); baseline: the same plugin computed in one process",
                      width=LABEL_WIDTH)
    scale_table()
    return rows


if __name__ == "__main__":
    import logging

    import structlog

    structlog.configure(wrapper_class=structlog.make_filtering_bound_logger(logging.WARNING))
    main()
