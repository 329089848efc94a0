"""SwarmLink: register/forward inter-agent messaging over Zenoh.

A behaviour gets a `SwarmLinkClient` from a node and uses `register(type, cb)`,
`forward(type, msg, peers=None)`, `on_membership(cb)` and `peers`; it never sees
bytes, keys or Zenoh objects. `SwarmLinkNode` is the real (Zenoh) node;
`InProcNetwork().node(id)` gives nodes with the same interface and semantics
inside one process, for tests.
"""

from swarmlink.client import Node, SwarmLinkClient
from swarmlink.config import SwarmLinkConfig
from swarmlink.envelope import DropReason
from swarmlink.inproc import InProcNetwork, InProcNode
from swarmlink.membership import MembershipEvent
from swarmlink.messages import Message, MessageRegistry, UnknownMessageType
from swarmlink.metrics import SwarmLinkMetrics
from swarmlink.zenoh_node import SwarmLinkNode

__all__ = [
    "DropReason",
    "InProcNetwork",
    "InProcNode",
    "MembershipEvent",
    "Message",
    "MessageRegistry",
    "Node",
    "SwarmLinkClient",
    "SwarmLinkConfig",
    "SwarmLinkMetrics",
    "SwarmLinkNode",
    "UnknownMessageType",
]
