"""The operator's seat in the fleet: a SwarmLink node of role operator that hands out missions,
follows every drone's status, keeps its own replica of the mission state and the latest
thumbnails of rejected captures.

Used by `pvswarm mission start|status|abort` on a laptop and by the fleet simulation. The
mission never depends on it: drones carry on whether or not an operator is connected.
"""

from __future__ import annotations

import asyncio
import contextlib
import tempfile
import time
from collections import OrderedDict
from collections.abc import Callable
from pathlib import Path
from types import TracebackType

import structlog

from agent.kb.facts import MissionSpec
from agent.kb.store import KnowledgeBase
from agent.messages import (
    BatterySwapped,
    DroneStatus,
    MissionAbort,
    MissionStart,
    RejectThumbnail,
)
from agent.sync import MissionSync
from swarmlink import Node, SwarmLinkConfig, SwarmLinkNode

log = structlog.get_logger(__name__)

MAX_THUMBNAILS = 100


class OperatorLink:
    """`async with OperatorLink(config) as op:` joins the fleet as an operator.

    With `serve=False` the operator only listens: it never announces its own state nor
    answers requests, so it cannot carry facts across a partition it is watching. `node`
    replaces the Zenoh node (e.g. an in-process one); `config` must be its config.
    """

    def __init__(self, config: SwarmLinkConfig, kb_dir: Path | None = None, *,
                 serve: bool = True, node: Node | None = None) -> None:
        if config.role != "operator":
            raise ValueError("an operator link needs a SwarmLink config with role 'operator'")
        self.node: Node = node if node is not None else SwarmLinkNode(config)
        self.client = self.node.client()
        self.statuses: dict[str, DroneStatus] = {}
        self.heard_at: dict[str, float] = {}
        self.thumbnails: OrderedDict[str, RejectThumbnail] = OrderedDict()
        self._tmp: tempfile.TemporaryDirectory[str] | None = None
        if kb_dir is None:
            self._tmp = tempfile.TemporaryDirectory(prefix="pvswarm-operator-")
            kb_dir = Path(self._tmp.name)
        self.kb = KnowledgeBase(kb_dir / "operator-kb.sqlite")
        self.sync = MissionSync(self.client, self.kb, serve=serve)
        self._changed = asyncio.Event()
        self.client.register(DroneStatus, self._on_status)
        self.client.register(RejectThumbnail, self._on_thumbnail)
        self.kb.on_change(lambda _new: self._changed.set())

    async def __aenter__(self) -> OperatorLink:
        await self.node.start()
        await self.sync.start()
        return self

    async def __aexit__(self, exc_type: type[BaseException] | None,
                        exc: BaseException | None, tb: TracebackType | None) -> None:
        await self.sync.stop()
        await self.node.stop()
        self.kb.close()
        if self._tmp is not None:
            self._tmp.cleanup()

    def _on_status(self, msg: DroneStatus, sender: str) -> None:
        if msg.drone_id != sender:
            return
        self.statuses[sender] = msg
        self.heard_at[sender] = time.monotonic()
        self._changed.set()

    def _on_thumbnail(self, msg: RejectThumbnail, sender: str) -> None:
        """Keep the newest MAX_THUMBNAILS, each from the drone that took the capture."""
        if not msg.capture_id.startswith(f"{sender}-"):
            return
        self.thumbnails[msg.capture_id] = msg
        self.thumbnails.move_to_end(msg.capture_id)
        while len(self.thumbnails) > MAX_THUMBNAILS:
            self.thumbnails.popitem(last=False)

    @property
    def drones(self) -> frozenset[str]:
        """Drones reachable now."""
        return self.client.peers

    async def wait_until(self, condition: Callable[[], bool], timeout_s: float) -> bool:
        """Wait until `condition()` holds, re-checking on every status or state change."""
        deadline = time.monotonic() + timeout_s
        while not condition():
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return False
            self._changed.clear()
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._changed.wait(), min(remaining, 0.5))
        return True

    async def start_mission(self, spec: MissionSpec) -> None:
        """Hand the mission to every drone (and keep it in this replica)."""
        from agent.kb.facts import Facts

        await self.kb.apply(Facts(mission_id=spec.mission_id, spec=spec))
        self.client.forward(MissionStart, MissionStart(spec=spec))
        log.info("mission_sent", mission_id=spec.mission_id, waypoints=len(spec.waypoints),
                 drones=sorted(self.drones))

    def resend_mission(self) -> None:
        spec = self.kb.state.spec
        if spec is not None:
            self.client.forward(MissionStart, MissionStart(spec=spec))

    def abort(self, mission_id: str, reason: str = "operator abort") -> None:
        self.client.forward(MissionAbort, MissionAbort(mission_id=mission_id, reason=reason))
        log.warning("mission_abort_sent", mission_id=mission_id, reason=reason)

    def battery_swapped(self, drone_id: str) -> None:
        """Tell `drone_id` the crew put a fresh battery in it."""
        self.client.forward(BatterySwapped, BatterySwapped(drone_id=drone_id))
        log.info("battery_swapped_sent", drone=drone_id)

    def current_mission_id(self) -> str:
        """The mission the drones report (the most common), or this replica's."""
        ids = [s.mission_id for s in self.statuses.values() if s.mission_id]
        if ids:
            return max(set(ids), key=ids.count)
        return self.kb.state.mission_id
