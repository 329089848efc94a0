"""The plugins and cost functions a StartAuction may name, by name, and which plugin serves
which mission objective.

A new allocator is a new entry here; every drone of a fleet must run the same set, since a
drone that does not know an auction's plugin cannot bid in it.
"""

from __future__ import annotations

from types import MappingProxyType

from auction.costs import EnergyAwareCost, EuclideanCost
from auction.minmax import MinMaxAuction
from auction.plugin import CostRegistry, PluginRegistry
from auction.sga import SequentialGreedy

OBJECTIVES: MappingProxyType[str, str] = MappingProxyType({
    "makespan": MinMaxAuction.name,          # shortest mission: the longest route
    "total-distance": SequentialGreedy.name,  # the paper's rule: least travel, greedily
})
DEFAULT_OBJECTIVE = "makespan"
DEFAULT_PLUGIN = OBJECTIVES[DEFAULT_OBJECTIVE]
DEFAULT_COST = "euclidean"

PLUGINS: PluginRegistry = MappingProxyType({
    MinMaxAuction.name: MinMaxAuction,
    SequentialGreedy.name: SequentialGreedy,
})
COSTS: CostRegistry = MappingProxyType(
    {EuclideanCost.name: EuclideanCost(), EnergyAwareCost.name: EnergyAwareCost()}
)


def plugin_for_objective(objective: str) -> str:
    """The plugin name for a mission objective (`[auction] objective`): `makespan` or
    `total-distance`; ValueError naming the choices otherwise."""
    try:
        return OBJECTIVES[objective]
    except KeyError:
        raise ValueError(f"unknown objective {objective!r} (known: {', '.join(OBJECTIVES)})"
                         ) from None
