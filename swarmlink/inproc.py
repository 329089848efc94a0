"""In-process transport: many nodes on one event loop, with the Zenoh node's semantics and faults.

Frames go through the same seal / admit / dispatch path as over Zenoh; only the
wire is replaced. Each (sender, receiver) pair is a FIFO link, so per-sender
order holds, while delay jitter interleaves different senders' frames. Loss is
modelled as TCP does it under Zenoh: a lost frame is retransmitted after
`retransmit_s` and the frames behind it wait. Membership follows liveliness:
a peer that stops cleanly is lost at once, a killed one after `kill_detect_s`,
a frozen or partitioned one after its own lease. Frames that cannot reach
their receiver (partition, frozen or killed node) are dropped, which the
receiver later sees as a sequence gap. Nodes beat as over Zenoh (membership
needs their heartbeats); a frozen node does nothing until thawed. Periodic
heartbeats take the base delay only (no jitter or loss, so they leave the
random model of the other frames alone) and `settle` does not wait for them.
"""

from __future__ import annotations

import asyncio
import collections
import random
import time
from collections.abc import Callable, Collection, Iterable
from typing import Any, Literal

from swarmlink.config import SwarmLinkConfig
from swarmlink.core import NodeCore
from swarmlink.membership import token_key
from swarmlink.node import BaseNode

DEFAULT_SECRET = b"pvswarm in-process fleet secret"
_Gone = Literal["stopped", "killed"]


class InProcNode(BaseNode):
    """A node attached to an InProcNetwork; same interface as SwarmLinkNode."""

    def __init__(self, network: InProcNetwork, config: SwarmLinkConfig) -> None:
        super().__init__(NodeCore(config, self._transmit, clock=network.clock,
                                  transmit_beat=self._transmit_beat, wake=self._wake))
        self._network = network
        self.gone: _Gone | None = None
        self.frozen_at: float | None = None
        self.attached = False
        self._poll_handle: asyncio.Handle | None = None
        self._poll_due = float("inf")

    @property
    def core(self) -> NodeCore:
        return self._core

    def _transmit(self, frame: bytes) -> None:
        self._network._route(self, frame)

    def _transmit_beat(self, frame: bytes) -> None:
        self._network._route(self, frame, background=True)

    def _wake(self) -> None:
        if self._poll_handle is not None:
            self._poll_handle.cancel()
        loop = asyncio.get_running_loop()
        self._poll_due = loop.time()
        self._poll_handle = loop.call_soon(self.poll)

    def poll(self) -> None:
        """Let the core beat and expire peers, then re-arm for its next deadline."""
        if self._poll_handle is not None:
            self._poll_handle.cancel()
        self._poll_handle = None
        if not self.attached or self.frozen_at is not None:
            return  # a frozen node is polled again when it is thawed
        loop = asyncio.get_running_loop()
        now = loop.time()
        late = now - self._poll_due  # the loop was busy: no frame moved meanwhile either
        stalled = late if late > self._core.interval_s else 0.0
        wake = self._core.poll(now, stalled_s=stalled)
        self._poll_due = wake
        if wake != float("inf"):
            self._poll_handle = loop.call_at(wake, self.poll)

    async def start(self) -> None:
        self._core.start()
        self._network._attach(self)
        self.poll()

    async def stop(self) -> None:
        if self.attached:
            self._network._detach(self, "stopped")
        if self._poll_handle is not None:
            self._poll_handle.cancel()
        await self._core.close()


class _Link:
    __slots__ = ("last_due", "queue", "timer")

    def __init__(self) -> None:
        self.queue: collections.deque[tuple[float, bytes, bool]] = collections.deque()
        self.timer: asyncio.TimerHandle | None = None
        self.last_due = 0.0


_Pair = tuple[InProcNode, InProcNode]


class InProcNetwork:
    """A simulated fleet network; `network.node(drone_id)` makes nodes that talk over it."""

    def __init__(
        self,
        *,
        fleet_id: str = "fleet",
        fleet_secret: bytes = DEFAULT_SECRET,
        seed: int = 0,
        delay_s: float = 0.0,
        jitter_s: float = 0.0,
        loss: float = 0.0,
        retransmit_s: float = 0.02,
        kill_detect_s: float = 0.0,
        clock: Callable[[], float] = time.time,
    ) -> None:
        self.fleet_id = fleet_id
        self.fleet_secret = fleet_secret
        self.clock = clock
        self.kill_detect_s = kill_detect_s
        self.stats: collections.Counter[str] = collections.Counter()
        self._rng = random.Random(seed)
        self._delay_s, self._jitter_s = delay_s, jitter_s
        self._loss, self._retransmit_s = loss, retransmit_s
        self._nodes: list[InProcNode] = []
        self._known: list[InProcNode] = []
        self._links: dict[_Pair, _Link] = {}
        self._told: set[_Pair] = set()
        self._pending: dict[_Pair, tuple[bool, asyncio.TimerHandle]] = {}
        self._groups: dict[str, int] | None = None
        self._taps: list[Callable[[str, bytes], None]] = []

    # -- building ---------------------------------------------------------------------------

    def node(self, drone_id: str, **overrides: Any) -> InProcNode:
        """A node of this network; `overrides` are SwarmLinkConfig fields (role, lease_ms, ...)."""
        overrides.setdefault("fleet_id", self.fleet_id)
        overrides.setdefault("fleet_secret", self.fleet_secret)
        return InProcNode(self, SwarmLinkConfig(drone_id=drone_id, **overrides))

    @property
    def running(self) -> list[InProcNode]:
        return list(self._nodes)

    # -- faults -----------------------------------------------------------------------------

    def set_delay(self, delay_s: float, jitter_s: float = 0.0) -> None:
        """Every frame takes delay_s plus a uniform 0..jitter_s (per-link order is kept)."""
        self._delay_s, self._jitter_s = delay_s, jitter_s

    def set_loss(self, loss: float, retransmit_s: float | None = None) -> None:
        """Each frame is lost with probability `loss` and retransmitted `retransmit_s` later."""
        if not 0.0 <= loss < 1.0:
            raise ValueError("loss must be in [0, 1)")
        self._loss = loss
        if retransmit_s is not None:
            self._retransmit_s = retransmit_s

    def partition(self, groups: Iterable[Collection[str]]) -> None:
        """Split the network: nodes talk only within their group; unnamed nodes talk to nobody."""
        mapping: dict[str, int] = {}
        for index, group in enumerate(groups):
            for drone_id in group:
                mapping[drone_id] = index
        self._groups = mapping
        self._resync()

    def heal(self) -> None:
        self._groups = None
        self._resync()

    def kill(self, drone_id: str) -> None:
        """End a node abruptly (like SIGKILL): peers see it lost after `kill_detect_s`."""
        for node in self._matching(drone_id):
            node.core.halt()
            self._detach(node, "killed")

    def freeze(self, drone_id: str) -> None:
        """Stall a node (like SIGSTOP): its frames stop, peers lose it after its lease."""
        for node in self._matching(drone_id):
            if node.frozen_at is None:
                node.frozen_at = self._loop().time()
                for pair in [p for p in self._pending if p[0] is node]:
                    self._pending.pop(pair)[1].cancel()
        self._resync()

    def thaw(self, drone_id: str) -> None:
        """Resume a frozen node; after a freeze longer than its lease it rejoins afresh."""
        loop = self._loop()
        for node in self._matching(drone_id):
            if node.frozen_at is None:
                continue
            if loop.time() - node.frozen_at >= node.config.lease_ms / 1000:
                self._told = {pair for pair in self._told if pair[0] is not node}
                node.core.links_lost()
            node.frozen_at = None
            node.poll()
        self._resync()

    def inject(self, drone_id: str, frame: bytes, *, key_sender: str | None = None) -> None:
        """Deliver a raw frame to every running node with this id (a rogue's view of the wire)."""
        for node in self._matching(drone_id):
            self._loop().call_soon(node.core.receive_frame, frame, key_sender)

    def tap(self, callback: Callable[[str, bytes], None]) -> None:
        """Call `callback(sender_id, frame)` for every frame a node sends (a passive listener)."""
        self._taps.append(callback)

    async def settle(self, timeout_s: float = 10.0) -> None:
        """Wait until no frame or membership change is in flight and no callback is running."""
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        quiet_rounds = 0
        while quiet_rounds < 3:
            busy = (
                any(not background for link in self._links.values()
                    for _, _, background in link.queue)
                or bool(self._pending)
                or any(node.core.busy for node in self._nodes if node.frozen_at is None)
            )
            quiet_rounds = 0 if busy else quiet_rounds + 1
            if busy and loop.time() > deadline:
                raise TimeoutError("in-process network did not settle")
            await asyncio.sleep(0.0005 if busy else 0)

    # -- node side --------------------------------------------------------------------------

    def _loop(self) -> asyncio.AbstractEventLoop:
        return asyncio.get_running_loop()

    def _matching(self, drone_id: str) -> list[InProcNode]:
        return [node for node in self._nodes if node.self_id == drone_id]

    def _attach(self, node: InProcNode) -> None:
        node.attached = True
        self._nodes.append(node)
        if node not in self._known:
            self._known.append(node)
        self._resync()

    def _detach(self, node: InProcNode, how: _Gone) -> None:
        if not node.attached:
            return
        node.attached = False
        node.gone = how
        self._nodes.remove(node)
        for pair in [p for p in self._links if node in p]:
            link = self._links.pop(pair)
            if link.timer is not None:
                link.timer.cancel()
            self.stats["dropped"] += len(link.queue)
        for pair in [p for p in self._pending if p[0] is node]:
            self._pending.pop(pair)[1].cancel()
        self._told = {pair for pair in self._told if pair[0] is not node}
        self._resync()

    def _same_fleet(self, a: InProcNode, b: InProcNode) -> bool:
        return (a.config.key_prefix, a.config.fleet_id) == (b.config.key_prefix, b.config.fleet_id)

    def _reachable(self, a: InProcNode, b: InProcNode) -> bool:
        if not (a.attached and b.attached) or a.frozen_at is not None or b.frozen_at is not None:
            return False
        if not self._same_fleet(a, b):
            return False
        if self._groups is None:
            return True
        group_a, group_b = self._groups.get(a.self_id), self._groups.get(b.self_id)
        return group_a is not None and group_a == group_b

    # -- frames -----------------------------------------------------------------------------

    def _route(self, src: InProcNode, frame: bytes, background: bool = False) -> None:
        for tap in self._taps:
            tap(src.self_id, frame)
        loop = self._loop()
        now = loop.time()
        for dst in self._nodes:
            if dst is src:
                continue
            if not self._reachable(src, dst):
                if self._same_fleet(src, dst):
                    self.stats["dropped"] += 1
                continue
            delay = self._delay_s
            if self._jitter_s and not background:
                delay += self._rng.uniform(0.0, self._jitter_s)
            if self._loss and not background and self._rng.random() < self._loss:
                delay += self._retransmit_s
                self.stats["retransmitted"] += 1
            link = self._links.get((src, dst))
            if link is None:
                link = self._links[(src, dst)] = _Link()
            due = max(now + delay, link.last_due)
            link.last_due = due
            link.queue.append((due, frame, background))
            self.stats["routed"] += 1
            if link.timer is None:
                link.timer = loop.call_at(due, self._deliver, src, dst)

    def _deliver(self, src: InProcNode, dst: InProcNode) -> None:
        link = self._links.get((src, dst))
        if link is None:
            return
        link.timer = None
        loop = self._loop()
        now = loop.time()
        while link.queue and link.queue[0][0] <= now:
            _, frame, _ = link.queue.popleft()
            if self._reachable(src, dst):
                self.stats["delivered"] += 1
                dst.core.receive_frame(frame, src.self_id)
            else:
                self.stats["dropped"] += 1
        if link.queue:
            link.timer = loop.call_at(link.queue[0][0], self._deliver, src, dst)

    # -- membership -------------------------------------------------------------------------

    def _resync(self) -> None:
        """Schedule the liveliness changes that make every observer's view match reachability."""
        loop = self._loop()
        observers = [n for n in self._nodes if n.frozen_at is None]
        for observer in observers:
            for subject in self._known:
                if subject is observer or subject.core.own_token is None:
                    continue
                if not self._same_fleet(observer, subject):
                    continue
                pair = (observer, subject)
                want = self._reachable(observer, subject)
                told = pair in self._told
                pending = self._pending.get(pair)
                effective = pending[0] if pending is not None else told
                if want == effective:
                    continue
                if pending is not None:
                    self._pending.pop(pair)[1].cancel()
                if want != told:
                    delay = 0.0 if want else self._loss_delay(subject)
                    handle = loop.call_later(delay, self._tell, observer, subject, want)
                    self._pending[pair] = (want, handle)

    def _loss_delay(self, subject: InProcNode) -> float:
        if subject.gone == "stopped":
            return 0.0
        if subject.gone == "killed":
            return self.kill_detect_s
        return subject.config.lease_ms / 1000

    def _tell(self, observer: InProcNode, subject: InProcNode, alive: bool) -> None:
        pair = (observer, subject)
        self._pending.pop(pair, None)
        token = subject.core.own_token
        if token is None or not observer.attached:
            return
        if alive:
            self._told.add(pair)
        else:
            self._told.discard(pair)
        observer.core.token_changed(alive, token_key(observer.config, token))
