"""The Auction Behavior: the sans-IO core wired to a SwarmLinkClient on one asyncio loop.

Every input reaches the core synchronously inside a SwarmLink callback, so a bidder is fully
set up inside the StartAuction callback before any later message of that sender is handled
(the paper's ordering constraint); outputs are forwarded at once. One timer handle, owned
and cancelled on stop, delivers the core's ticks.
"""

from __future__ import annotations

import asyncio
import collections
import time
from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass, field

import structlog

from auction.core import AuctionCore
from auction.events import (
    Abort,
    AuctionConverged,
    AuctionEnded,
    AuctionStarted,
    CoreInput,
    CoreOutput,
    PeerJoined,
    PeerLost,
    Received,
    Send,
    StartLocal,
    Tick,
)
from auction.messages import AuctionDigest, AuctionMessage, AuctionQuery, Bid, StartAuction
from auction.model import Assignment, AuctionId, Participant, Waypoint
from auction.plugin import CostRegistry, PluginRegistry
from auction.registry import DEFAULT_COST, DEFAULT_PLUGIN
from auction.run import CoreConfig
from auction.sortie_clock import SortieTerms
from swarmlink.client import SwarmLinkClient
from swarmlink.membership import MembershipEvent

AuctionEvent = AuctionStarted | AuctionConverged | AuctionEnded
EventCallback = Callable[[AuctionEvent], None]


class AuctionFailed(RuntimeError):
    """An auction ended without an agreed assignment (timeout, no members, disagreement)."""

    def __init__(self, ended: AuctionEnded) -> None:
        super().__init__(f"auction {ended.auction_id} failed: {ended.detail}")
        self.ended = ended


@dataclass
class AuctionMetrics:
    """Messages this drone forwarded and received, by type name; auctions it took part in."""

    sent: collections.Counter[str] = field(default_factory=collections.Counter)
    received: collections.Counter[str] = field(default_factory=collections.Counter)
    send_errors: int = 0
    auctions: int = 0

    @property
    def messages_sent(self) -> int:
        return sum(self.sent.values())


@dataclass
class _Waiter:
    target: AuctionId
    future: asyncio.Future[Assignment]


class AuctionBehaviour:
    """One drone's Auction Behavior over `client`.

    `my_state()` (optional) returns this drone's own current state when a peer starts an
    auction, fresher than what the initiator put in its StartAuction. `min_epoch` is the
    highest auction epoch this drone knew before (e.g. from its knowledge base).
    """

    def __init__(
        self,
        client: SwarmLinkClient,
        *,
        config: CoreConfig | None = None,
        plugins: PluginRegistry | None = None,
        costs: CostRegistry | None = None,
        min_epoch: int = 0,
        my_state: Callable[[], Participant | None] | None = None,
        wall_ms: Callable[[], int] = lambda: time.time_ns() // 1_000_000,
    ) -> None:
        self.client = client
        self.drone_id = client.self_id
        self.core = AuctionCore(self.drone_id, config=config, plugins=plugins, costs=costs,
                                min_epoch=min_epoch)
        self.metrics = AuctionMetrics()
        self._my_state = my_state
        self._wall_ms = wall_ms
        self._subscribers: list[EventCallback] = []
        self._waiters: list[_Waiter] = []
        self._loop: asyncio.AbstractEventLoop | None = None
        self._timer: asyncio.TimerHandle | None = None
        self._timer_at: float | None = None
        self._running = False
        self.log = structlog.get_logger("auction").bind(drone_id=self.drone_id)
        client.register(StartAuction, self._on_message)
        client.register(Bid, self._on_message)
        client.register(AuctionDigest, self._on_message)
        client.register(AuctionQuery, self._on_message)
        client.on_membership(self._on_membership)

    # ---- lifecycle ------------------------------------------------------------------------

    async def start(self) -> None:
        self._loop = asyncio.get_running_loop()
        self._running = True
        for peer in sorted(self.client.peers):
            self._feed(PeerJoined(self._now(), peer))

    async def stop(self) -> None:
        self.close()

    def close(self) -> None:
        """Stop at once (also from inside a callback): no more inputs, no timer, waiters
        cancelled."""
        self._running = False
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None
        for waiter in self._waiters:
            if not waiter.future.done():
                waiter.future.cancel()
        self._waiters.clear()

    async def __aenter__(self) -> AuctionBehaviour:
        await self.start()
        return self

    async def __aexit__(self, *exc_info: object) -> None:
        await self.stop()

    # ---- what the agent uses --------------------------------------------------------------

    def subscribe(self, callback: EventCallback) -> None:
        """Call `callback(event)` for every auction this drone joins (its own and its peers'):
        AuctionStarted, AuctionConverged (also revisions), AuctionEnded."""
        self._subscribers.append(callback)

    @property
    def running(self) -> bool:
        """Whether an auction (this drone's or a peer's) is under way here."""
        run = self.core.current
        return run is not None and run.active

    @property
    def assignment(self) -> Assignment | None:
        """The agreed assignment of the current auction, if any."""
        return self.core.assignment

    async def run_auction(
        self,
        waypoints: Sequence[Waypoint],
        participants: Sequence[Participant],
        reason: str = "",
        *,
        plugin: str = DEFAULT_PLUGIN,
        cost: str = DEFAULT_COST,
        origin: tuple[float, float, float] | None = None,
        epoch: int | None = None,
        sorties: SortieTerms | None = None,
    ) -> Assignment:
        """Start an auction over `waypoints` among `participants` (with their current positions
        and batteries) and return the agreed assignment.

        If a concurrent auction wins (same epoch, lower initiator id) or a newer one supersedes
        this one, its assignment is returned: compare `assignment.auction_id` and
        `assignment.waypoint_ids` with what was asked. `epoch`: see StartLocal (default: newer
        than any seen). Raises ValueError for a bad request and AuctionFailed when the auction
        ends without agreement.
        """
        if not self._running:
            raise RuntimeError("the auction behaviour is not started")
        loop = asyncio.get_running_loop()
        out = self.core.handle(StartLocal(
            self._now(), waypoints, participants, reason=reason, plugin=plugin, cost=cost,
            origin=origin, stamp=self._wall_ms(), epoch=epoch, sorties=sorties,
        ))
        first, rest = out[0], out[1:]
        if isinstance(first, AuctionEnded):  # an auction that takes precedence is on already
            assert first.superseded_by is not None
            target = first.superseded_by
            current = self.core.current
            if current is not None and current.id == target:
                if current.phase == "agreed" and current.assignment is not None:
                    return current.assignment
                if current.phase == "failed":
                    raise AuctionFailed(AuctionEnded(target, "failed", "it already failed"))
        else:
            assert isinstance(first, Send) and isinstance(first.message, StartAuction)
            target = first.message.auction
            try:
                self.client.forward(StartAuction, first.message, self._recipients(first.to))
            except (ValueError, RuntimeError) as exc:
                self._dispatch(rest + self.core.handle(Abort(self._now(), f"not sent: {exc}")))
                raise ValueError(f"cannot send the auction: {exc}") from exc
            self.metrics.sent[StartAuction.TYPE] += 1
        waiter = _Waiter(target, loop.create_future())
        self._waiters.append(waiter)
        try:
            self._dispatch(rest)
            return await waiter.future
        finally:
            if waiter in self._waiters:
                self._waiters.remove(waiter)

    # ---- SwarmLink callbacks --------------------------------------------------------------

    def _on_message(self, msg: AuctionMessage, sender: str) -> None:
        self.metrics.received[msg.TYPE] += 1
        state = self._my_state() if self._my_state is not None and isinstance(
            msg, StartAuction) else None
        self._feed(Received(self._now(), msg, sender, state))

    def _on_membership(self, event: MembershipEvent) -> None:
        now = self._now()
        self._feed(PeerJoined(now, event.peer) if event.kind == "joined"
                   else PeerLost(now, event.peer))

    # ---- plumbing -------------------------------------------------------------------------

    def _now(self) -> float:
        loop = self._loop or asyncio.get_running_loop()
        return loop.time()

    def _feed(self, event: CoreInput) -> None:
        if not self._running:
            return
        self._dispatch(self.core.handle(event))

    def _dispatch(self, outputs: list[CoreOutput]) -> None:
        for out in outputs:
            if isinstance(out, Send):
                self._send(out)
            else:
                self._deliver(out)
        self._schedule()

    def _recipients(self, to: Collection[str] | None) -> Collection[str]:
        """Auctions are between drones: a broadcast goes to the drone peers, not operators."""
        return self.client.peers if to is None else to

    def _send(self, out: Send) -> None:
        msg = out.message
        try:
            self.client.forward(type(msg), msg, self._recipients(out.to))
        except (ValueError, RuntimeError) as exc:
            self.metrics.send_errors += 1
            self.log.warning("auction_send_failed", type=msg.TYPE, error=str(exc))
            return
        self.metrics.sent[msg.TYPE] += 1

    def _deliver(self, event: AuctionEvent) -> None:
        if isinstance(event, AuctionStarted):
            self.metrics.auctions += 1
        for waiter in list(self._waiters):
            self._advance_waiter(waiter, event)
        for callback in list(self._subscribers):
            try:
                callback(event)
            except Exception:  # a subscriber's bug must not break the protocol
                self.log.exception("auction_subscriber_failed")

    def _advance_waiter(self, waiter: _Waiter, event: AuctionEvent) -> None:
        if waiter.future.done():
            return
        if isinstance(event, AuctionConverged):
            if event.assignment.auction_id == waiter.target:
                waiter.future.set_result(event.assignment)
        elif isinstance(event, AuctionEnded) and event.auction_id == waiter.target:
            if event.superseded_by is not None:
                waiter.target = event.superseded_by
            else:
                waiter.future.set_exception(AuctionFailed(event))

    def _schedule(self) -> None:
        deadline = self.core.next_deadline()
        if deadline == self._timer_at or self._loop is None:
            return
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None
        self._timer_at = deadline
        if deadline is not None:
            self._timer = self._loop.call_at(deadline, self._on_timer)

    def _on_timer(self) -> None:
        self._timer = None
        self._timer_at = None
        self._feed(Tick(self._now()))
        self._schedule()
