"""Any plugin run in one place: every member's instance bids each round and receives every
bid, exactly as the core feeds them, with no network. This is the oracle the distributed run
must match, and what benchmarks time as "the same rule computed centrally"."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from auction.costs import DroneState
from auction.plugin import Allocation, AuctionContext, PluginFactory, ReceivedBid
from auction.spec import Spec


@dataclass(frozen=True)
class LockstepResult:
    allocation: Allocation
    rounds: int


def run_lockstep(
    factory: PluginFactory,
    spec: Spec,
    members: Sequence[str] | None = None,
    my_states: dict[str, DroneState] | None = None,
) -> LockstepResult:
    """The allocation `factory`'s plugin reaches over `members` (default: every participant)
    of `spec`; `my_states` overrides members' own states (what they would bid from)."""
    wanted = None if members is None else set(members)
    chosen = tuple(p for p in spec.participants if wanted is None or p in wanted)
    if not chosen:
        raise ValueError("no members")
    states = {m: spec.states[m] for m in chosen}
    own = {m: (my_states or {}).get(m, states[m]) for m in chosen}
    plugins = {m: factory(AuctionContext(
        auction_id=spec.auction_id, self_id=m, members=chosen, waypoint_ids=spec.waypoint_ids,
        waypoints_enu=spec.enu, states=states, my_state=own[m], cost=spec.cost,
        pass_ends_enu=spec.pass_ends, sorties=spec.start.sorties,
    )) for m in chosen}
    first = plugins[chosen[0]]
    rounds = 0
    while not first.check_convergence():
        if rounds >= first.max_rounds():
            raise RuntimeError(f"plugin exceeded {first.max_rounds()} rounds")
        bids = []
        for m in chosen:
            c = plugins[m].next_bid()
            ok = c.is_valid(len(spec.waypoint_ids))
            bids.append(ReceivedBid(m, rounds, c.waypoint if ok else None,
                                    c.cost if ok else None, c.extra))
        for plugin in plugins.values():
            for bid in bids:
                plugin.on_bid_received(bid)
        rounds += 1
    return LockstepResult(first.allocation(), rounds)
