"""This drone's view of the fleet: who is reachable, since when, and what each last reported;
`snapshot()` freezes it for the mission policy (`agent.policy.FleetSnapshot`)."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import structlog

from agent.messages import DroneStatus
from agent.policy import FleetSnapshot
from auction.model import Participant
from swarmlink import MembershipEvent, SwarmLinkClient

log = structlog.get_logger(__name__)


@dataclass
class PeerRecord:
    drone_id: str
    alive: bool
    since: float
    status: DroneStatus | None = None


class FleetView:
    """Peers as SwarmLink's liveliness reports them, with their latest DroneStatus.

    `since` is when the peer last joined or was lost (monotonic clock), which the
    conservative partition policy needs to know how long a lost peer has been gone.
    `snapshot()` is what the policy reads.
    """

    def __init__(self, client: SwarmLinkClient, clock: Callable[[], float] = time.monotonic):
        self.client = client
        self.clock = clock
        self.peers: dict[str, PeerRecord] = {
            p: PeerRecord(p, True, clock()) for p in client.peers
        }
        self._listeners: list[Callable[[MembershipEvent], None]] = []
        self._log = log.bind(drone_id=client.self_id)
        client.register(DroneStatus, self._on_status)
        client.on_membership(self._on_membership)

    def on_membership(self, listener: Callable[[MembershipEvent], None]) -> None:
        """Call `listener` after the view has taken a membership event into account."""
        self._listeners.append(listener)

    def alive(self) -> set[str]:
        return {p for p in self.client.peers}

    def snapshot(self, me: Participant | None, uptime_s: float) -> FleetSnapshot:
        """The view now, with this drone as `me` (None while it cannot fly)."""
        now = self.clock()
        alive = frozenset(self.client.peers)
        lost = {p: now - r.since for p, r in self.peers.items() if not r.alive and p not in alive}
        reported = {p: r.status for p, r in self.peers.items() if r.status is not None}
        return FleetSnapshot(me, alive, lost, reported, uptime_s)

    def _on_status(self, msg: DroneStatus, sender: str) -> None:
        if msg.drone_id != sender:
            self._log.warning("status_sender_mismatch", sender=sender, claims=msg.drone_id)
            return
        record = self.peers.setdefault(sender, PeerRecord(sender, True, self.clock()))
        record.status = msg

    def _on_membership(self, event: MembershipEvent) -> None:
        alive = event.kind == "joined"
        record = self.peers.setdefault(event.peer, PeerRecord(event.peer, alive, self.clock()))
        record.alive, record.since = alive, self.clock()
        self._log.info("peer_joined" if alive else "peer_lost", peer=event.peer)
        for listener in self._listeners:
            listener(event)
