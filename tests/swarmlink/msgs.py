"""Message types the SwarmLink tests exchange, and the recorder that keeps what a node saw."""

from __future__ import annotations

import asyncio
import dataclasses
import time
from typing import Annotated, Any

import msgspec

from swarmlink import MembershipEvent, Message, SwarmLinkClient


class Note(Message, frozen=True):
    """A small message; `text` is what tests look for."""

    TYPE = "test.note"
    text: Annotated[str, msgspec.Meta(max_length=1000)]


class Burst(Message, frozen=True):
    """Item `index` of a burst of `total` (per-sender order and completeness checks)."""

    TYPE = "test.burst"
    index: Annotated[int, msgspec.Meta(ge=0)]
    total: Annotated[int, msgspec.Meta(ge=1)]


class Start(Message, frozen=True):
    """Stands in for StartAuction: an async handler that must finish before the next Bid."""

    TYPE = "test.start"
    auction: str


class Bid(Message, frozen=True):
    TYPE = "test.bid"
    auction: str
    cost: float

    def check(self) -> None:
        if self.cost < 0:
            raise ValueError("cost must not be negative")


@dataclasses.dataclass
class BurstState:
    count: int = 0
    last: int = -1
    in_order: bool = True


class Recorder:
    """Registers for every test type and keeps notes, bursts, auctions and membership events."""

    def __init__(self, client: SwarmLinkClient) -> None:
        self.client = client
        self.notes: list[tuple[str, str]] = []
        self.events: list[tuple[str, str, float]] = []
        self.bursts: dict[str, BurstState] = {}
        self.auction_log: list[str] = []
        self.ready_auctions: set[str] = set()
        self.changed = asyncio.Event()
        client.register(Note, self.on_note)
        client.register(Burst, self.on_burst)
        client.register(Start, self.on_start)
        client.register(Bid, self.on_bid)
        client.on_membership(self.on_membership)

    def _touch(self) -> None:
        self.changed.set()

    def on_note(self, msg: Note, sender: str) -> None:
        self.notes.append((sender, msg.text))
        self._touch()

    def on_burst(self, msg: Burst, sender: str) -> None:
        state = self.bursts.setdefault(sender, BurstState())
        if msg.index != state.last + 1:
            state.in_order = False
        state.last = msg.index
        state.count += 1
        if msg.index == msg.total - 1:
            self._touch()

    async def on_start(self, msg: Start, sender: str) -> None:
        await asyncio.sleep(0.02)  # set-up that yields to the loop, like loading a KB
        self.ready_auctions.add(msg.auction)
        self.auction_log.append(f"start:{sender}:{msg.auction}")
        self._touch()

    def on_bid(self, msg: Bid, sender: str) -> None:
        ready = msg.auction in self.ready_auctions
        self.auction_log.append(f"bid:{sender}:{msg.auction}:{'ready' if ready else 'EARLY'}")
        self._touch()

    def on_membership(self, event: MembershipEvent) -> None:
        self.events.append((event.kind, event.peer, time.time()))
        self._touch()

    def summary(self) -> dict[str, Any]:
        return {
            "notes": [list(note) for note in self.notes],
            "events": [list(event) for event in self.events],
            "bursts": {k: dataclasses.asdict(v) for k, v in self.bursts.items()},
            "auction_log": self.auction_log,
            "peers": sorted(self.client.peers),
        }
