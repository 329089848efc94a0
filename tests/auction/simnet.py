"""A deterministic simulated fleet of auction cores: per-sender FIFO links, random
interleaving across senders, kills that cut a dying drone's outgoing traffic at random points,
loss notices after random delays, and simulated time for timeouts."""

from __future__ import annotations

import random
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

from auction.core import AuctionCore, CoreConfig
from auction.events import (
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
from auction.messages import MESSAGE_TYPES, AuctionMessage
from auction.model import Assignment
from swarmlink.messages import MessageRegistry

DELIVERY_S = 1e-5


@dataclass
class NodeLog:
    outputs: list[tuple[float, CoreOutput]] = field(default_factory=list)
    lost_seen: dict[str, float] = field(default_factory=dict)

    def converged(self) -> list[tuple[float, Assignment]]:
        return [(t, o.assignment) for t, o in self.outputs if isinstance(o, AuctionConverged)]

    def latest(self) -> Assignment | None:
        got = self.converged()
        return got[-1][1] if got else None

    def ended(self) -> list[AuctionEnded]:
        return [o for _, o in self.outputs if isinstance(o, AuctionEnded)]

    def started(self) -> list[AuctionStarted]:
        return [o for _, o in self.outputs if isinstance(o, AuctionStarted)]


class SimNet:
    def __init__(
        self,
        ids: Iterable[str],
        rng: random.Random,
        *,
        config: CoreConfig | None = None,
        loss_delay_s: tuple[float, float] = (0.0, 1.5),
        roundtrip: bool = True,
        absent: Iterable[str] = (),
    ) -> None:
        self.ids = list(ids)
        self.rng = rng
        self.now = 0.0
        self.cores = {i: AuctionCore(i, config=config) for i in self.ids}
        self.logs = {i: NodeLog() for i in self.ids}
        self.alive = set(self.ids) - set(absent)
        self.killed_at: dict[str, float] = {}
        self.links: dict[tuple[str, str], deque[AuctionMessage]] = {}
        self._busy: list[tuple[str, str]] = []  # links with something in flight
        self.timers: list[tuple[float, str, CoreInput]] = []
        self.loss_delay_s = loss_delay_s
        self.sent = 0
        self.delivered = 0
        self.registry = MessageRegistry()
        for t in MESSAGE_TYPES:
            self.registry.add(t)
        self.roundtrip = roundtrip
        for a in self.alive:
            for b in self.alive:
                if a != b:
                    self.feed(a, PeerJoined(self.now, b))

    # ---- driving nodes -------------------------------------------------------------------

    def feed(self, node: str, event: CoreInput) -> None:
        if node not in self.alive:
            return
        if isinstance(event, PeerLost):
            self.logs[node].lost_seen[event.peer] = self.now
        outputs = self.cores[node].handle(event)
        for out in outputs:
            self.logs[node].outputs.append((self.now, out))
            if isinstance(out, Send):
                self._send(node, out)

    def start(self, node: str, request: StartLocal) -> None:
        self.feed(node, request)

    def _send(self, src: str, send: Send) -> None:
        self.sent += 1
        targets = send.to if send.to is not None else self.alive - {src}
        for dst in sorted(targets):
            if dst in self.alive and dst != src:
                q = self.links.setdefault((src, dst), deque())
                if not q:
                    self._busy.append((src, dst))
                q.append(send.message)

    def kill(self, node: str, *, cut: bool = True) -> None:
        """`node` dies; each of its links keeps a random prefix of what was in flight (all of
        it when not `cut`)."""
        if node not in self.alive:
            return
        self.alive.discard(node)
        self.killed_at[node] = self.now
        for (src, dst), q in list(self.links.items()):
            if dst == node:
                del self.links[(src, dst)]
            elif src == node and cut:
                keep = self.rng.randint(0, len(q))
                while len(q) > keep:
                    q.pop()
        lo, hi = self.loss_delay_s
        for other in self.alive:
            self.timers.append((self.now + self.rng.uniform(lo, hi), other, PeerLost(0.0, node)))

    # ---- the event loop ------------------------------------------------------------------

    def step(self) -> bool:
        """Deliver one message, or advance time to the next timer; False when nothing is left."""
        due = [t for t in self.timers if t[0] <= self.now]
        if due:
            self._fire(min(due, key=lambda t: t[0]))
            return True
        busy = self._busy
        while busy:
            k = self.rng.randrange(len(busy))
            src, dst = busy[k]
            q = self.links.get((src, dst))
            if not q:  # emptied by a kill or by hand
                busy[k] = busy[-1]
                busy.pop()
                continue
            msg = q.popleft()
            if not q:
                busy[k] = busy[-1]
                busy.pop()
            if self.roundtrip:
                msg = self.registry.decode(msg.TYPE, msg.VERSION, self.registry.encode(msg))  # type: ignore[assignment]
            self.now += DELIVERY_S
            self.delivered += 1
            self.feed(dst, Received(self.now, msg, src))
            return True
        deadlines = [(d, n) for n in self.alive
                     if (d := self.cores[n].next_deadline()) is not None]
        nexts = [t[0] for t in self.timers] + [d for d, _ in deadlines]
        if not nexts:
            return False
        self.now = max(self.now, min(nexts))
        for d, n in deadlines:
            if d <= self.now:
                self.feed(n, Tick(self.now))
        return True

    def _fire(self, timer: tuple[float, str, CoreInput]) -> None:
        self.timers.remove(timer)
        _, node, event = timer
        if isinstance(event, PeerLost):
            event = PeerLost(self.now, event.peer)
        self.feed(node, event)

    def run(self, *, max_steps: int = 5_000_000,
            before_step: Callable[[SimNet], None] | None = None) -> int:
        steps = 0
        while steps < max_steps:
            if before_step is not None:
                before_step(self)
            if not self.step():
                return steps
            steps += 1
        raise AssertionError(f"no quiescence after {max_steps} steps (t={self.now:.2f}s)")

    # ---- views for assertions --------------------------------------------------------------

    def step_until(self, predicate: Callable[[SimNet], bool], max_steps: int = 1_000_000) -> None:
        for _ in range(max_steps):
            if predicate(self):
                return
            if not self.step():
                break
        if not predicate(self):
            raise AssertionError("the awaited situation never came")

    def queued(self, src: str, dst: str) -> deque[AuctionMessage]:
        """The messages in flight from src to dst (edit in place to drop or alter them)."""
        if (src, dst) not in self._busy:
            self._busy.append((src, dst))
        return self.links.setdefault((src, dst), deque())

    def survivors(self) -> list[str]:
        return [i for i in self.ids if i in self.alive]

    def final_assignments(self) -> dict[str, Assignment | None]:
        return {i: self.logs[i].latest() for i in self.survivors()}
