"""The behaviour-facing API: register for message types, forward messages, follow membership."""

from __future__ import annotations

from collections.abc import Awaitable, Callable, Collection
from typing import Protocol, TypeVar

from swarmlink.config import SwarmLinkConfig
from swarmlink.core import MembershipCallback, NodeCore
from swarmlink.messages import Message
from swarmlink.metrics import SwarmLinkMetrics

M = TypeVar("M", bound=Message)


class SwarmLinkClient:
    """What one behaviour embeds; several clients can share a node.

    Guarantees (both transports):
    * Callbacks run on the node's event loop, never on a transport thread.
    * Per sender, messages are delivered in send order, across message types and
      across broadcast and directed sends, each at most once.
    * Per sender, items (that sender's messages and the membership events about
      it) are handled one at a time: a callback for item n, even an async one,
      has finished before any callback for item n+1 starts. Different senders'
      items run independently; no order holds between senders. So do not await,
      inside a callback, another message from the same sender: start a task.
    * Callbacks registered for one type run in registration order. A callback
      that raises is logged and counted; delivery goes on.
    """

    def __init__(self, core: NodeCore) -> None:
        self._core = core

    @property
    def self_id(self) -> str:
        """This node's drone id (for an operator node, its operator id)."""
        return self._core.self_id

    @property
    def peers(self) -> frozenset[str]:
        """Drone peers reachable now, not including this node; operators are never peers."""
        return self._core.peers

    def register(
        self, msg_type: type[M], callback: Callable[[M, str], Awaitable[None] | None]
    ) -> None:
        """Call `callback(msg, sender_id)` for every `msg_type` message addressed to this node.

        Raises TypeError when `msg_type` is not a Message class with a TYPE, or when
        another class already uses its (TYPE, VERSION).
        """
        self._core.register(msg_type, callback)

    def forward(
        self, msg_type: type[M], msg: M, peers: Collection[str] | None = None
    ) -> None:
        """Send `msg` to `peers` (None: every node of the fleet) without blocking.

        The message never comes back to this node. Raises TypeError when `msg` is not
        exactly a `msg_type`, ValueError when it fails validation (non-finite float,
        `check()`) or encodes over max_payload, RuntimeError when the node is not
        running. Ids that are not reachable are allowed: the message is simply not
        delivered to them.
        """
        self._core.forward(msg_type, msg, peers)

    def on_membership(self, callback: MembershipCallback) -> None:
        """Call `callback(MembershipEvent)` whenever a drone peer joins or is lost."""
        self._core.on_membership(callback)


class Node(Protocol):
    """What both transports' nodes offer: `async with node:` runs it."""

    @property
    def config(self) -> SwarmLinkConfig: ...

    @property
    def self_id(self) -> str: ...

    @property
    def peers(self) -> frozenset[str]: ...

    @property
    def metrics(self) -> SwarmLinkMetrics: ...

    def client(self) -> SwarmLinkClient: ...

    async def start(self) -> None: ...

    async def stop(self) -> None: ...

    async def __aenter__(self) -> Node: ...

    async def __aexit__(self, *exc_info: object) -> None: ...
