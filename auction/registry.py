"""The plugins and cost functions a StartAuction may name, by name.

A new allocator is a new entry here; every drone of a fleet must run the same set, since a
drone that does not know an auction's plugin cannot bid in it.
"""

from __future__ import annotations

from types import MappingProxyType

from auction.costs import EnergyAwareCost, EuclideanCost
from auction.plugin import CostRegistry, PluginRegistry
from auction.sga import SequentialGreedy

DEFAULT_PLUGIN = "sga"
DEFAULT_COST = "euclidean"

PLUGINS: PluginRegistry = MappingProxyType({SequentialGreedy.name: SequentialGreedy})
COSTS: CostRegistry = MappingProxyType(
    {EuclideanCost.name: EuclideanCost(), EnergyAwareCost.name: EnergyAwareCost()}
)
