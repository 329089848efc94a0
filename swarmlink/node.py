"""The part of a node both transports share: identity, clients, metrics, `async with`."""

from __future__ import annotations

import abc
from typing import Any, Self

from swarmlink.client import SwarmLinkClient
from swarmlink.config import SwarmLinkConfig
from swarmlink.core import NodeCore
from swarmlink.metrics import SwarmLinkMetrics


class BaseNode(abc.ABC):
    """One node of a fleet; `async with node:` starts it and stops it cleanly."""

    def __init__(self, core: NodeCore) -> None:
        self._core = core

    @property
    def config(self) -> SwarmLinkConfig:
        return self._core.config

    @property
    def self_id(self) -> str:
        return self._core.self_id

    @property
    def incarnation(self) -> int:
        return self._core.incarnation

    @property
    def peers(self) -> frozenset[str]:
        """Drone peers reachable now (not this node, never an operator)."""
        return self._core.peers

    @property
    def metrics(self) -> SwarmLinkMetrics:
        return self._core.metrics

    @property
    def running(self) -> bool:
        return self._core.state == "running"

    def client(self) -> SwarmLinkClient:
        """A new client for one behaviour; clients can be made before or after start."""
        return SwarmLinkClient(self._core)

    def stats(self) -> dict[str, Any]:
        """A JSON-ready snapshot of the metrics and queue figures."""
        return self._core.stats()

    async def idle(self) -> None:
        """Wait until no async callback of this node is running."""
        await self._core.idle()

    @abc.abstractmethod
    async def start(self) -> None: ...

    @abc.abstractmethod
    async def stop(self) -> None: ...

    async def __aenter__(self) -> Self:
        await self.start()
        return self

    async def __aexit__(self, *exc_info: object) -> None:
        await self.stop()
