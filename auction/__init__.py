"""The Auction Behavior: distributed allocation of inspection work among drones.

`AuctionBehaviour` wires the sans-IO `AuctionCore` to a SwarmLinkClient; the bidding strategy
is an `AuctionPlugin`: `minmax` (the shortest mission, the default; `auction.minmax`) or `sga`
(the paper's sequential greedy auction), chosen by objective with `plugin_for_objective`.
See `auction.core` for the protocol and its correctness argument. The work is points and
passes (`Waypoint` with an `end`); `pass_directions` tells the executor which way to fly each
pass of its route, by the rule the auction priced it with (`auction.passes`).
"""

from auction.behaviour import AuctionBehaviour, AuctionEvent, AuctionFailed, AuctionMetrics
from auction.core import AuctionCore, CoreConfig
from auction.costs import CostFunction, DroneState, EnergyAwareCost, EuclideanCost
from auction.events import (
    Abort,
    AuctionConverged,
    AuctionEnded,
    AuctionStarted,
    PeerJoined,
    PeerLost,
    Received,
    Send,
    StartLocal,
    Tick,
)
from auction.lockstep import LockstepResult, run_lockstep
from auction.messages import AuctionDigest, AuctionQuery, Bid, StartAuction
from auction.minmax import MinMaxAuction
from auction.model import Assignment, AuctionId, Participant, Waypoint, drone_order_key
from auction.passes import pass_directions, route_length_m
from auction.plugin import Allocation, AuctionContext, AuctionPlugin, BidChoice, ReceivedBid
from auction.registry import (
    COSTS,
    DEFAULT_OBJECTIVE,
    DEFAULT_PLUGIN,
    OBJECTIVES,
    PLUGINS,
    plugin_for_objective,
)
from auction.scope import SCOPES, ReauctionPlan, Scope, merge_routes, plan_reauction
from auction.sga import SequentialGreedy, greedy_reference

__all__ = [
    "COSTS",
    "DEFAULT_OBJECTIVE",
    "DEFAULT_PLUGIN",
    "OBJECTIVES",
    "PLUGINS",
    "SCOPES",
    "Abort",
    "Allocation",
    "Assignment",
    "AuctionBehaviour",
    "AuctionContext",
    "AuctionConverged",
    "AuctionCore",
    "AuctionDigest",
    "AuctionEnded",
    "AuctionEvent",
    "AuctionFailed",
    "AuctionId",
    "AuctionMetrics",
    "AuctionPlugin",
    "AuctionQuery",
    "AuctionStarted",
    "Bid",
    "BidChoice",
    "CoreConfig",
    "CostFunction",
    "DroneState",
    "EnergyAwareCost",
    "EuclideanCost",
    "LockstepResult",
    "MinMaxAuction",
    "Participant",
    "PeerJoined",
    "PeerLost",
    "ReauctionPlan",
    "Received",
    "ReceivedBid",
    "Scope",
    "Send",
    "SequentialGreedy",
    "StartAuction",
    "StartLocal",
    "Tick",
    "Waypoint",
    "drone_order_key",
    "greedy_reference",
    "merge_routes",
    "pass_directions",
    "plan_reauction",
    "plugin_for_objective",
    "route_length_m",
    "run_lockstep",
]
