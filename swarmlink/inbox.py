"""A bounded inbox with one queue per sender, read round-robin (sans-IO; the caller locks).

Only screened frames (authentic, fresh) and checked liveliness changes reach it, so what it
bounds is authentic traffic arriving faster than the event loop reads it. Each sender may
hold at most `1/LANE_SHARE` of the whole: a sender that bursts (or a captured drone that
floods) fills its own queue and loses its own newest items, while every other sender keeps
its room and its turn.
"""

from __future__ import annotations

import collections
from typing import Generic, TypeVar

T = TypeVar("T")

LANE_SHARE = 4
MAX_LANES = 4096


class FairInbox(Generic[T]):
    """Items with a byte cost, queued per lane; `take(n)` gives up to n, one lane at a time."""

    def __init__(self, limit_bytes: int) -> None:
        self.limit_bytes = limit_bytes
        self.lane_limit_bytes = max(1, limit_bytes // LANE_SHARE)
        self._lanes: dict[str, collections.deque[tuple[T, int]]] = {}
        self._lane_bytes: dict[str, int] = {}
        self._turns: collections.deque[str] = collections.deque()
        self.bytes = 0
        self._count = 0

    def __len__(self) -> int:
        return self._count

    def put(self, lane: str, item: T, cost: int) -> bool:
        """Queue `item`; False (nothing queued) when the lane or the inbox is full."""
        held = self._lane_bytes.get(lane)
        if held is None and len(self._lanes) >= MAX_LANES:
            return False
        if self.bytes + cost > self.limit_bytes or (held or 0) + cost > self.lane_limit_bytes:
            return False
        queue = self._lanes.get(lane)
        if queue is None:
            queue = self._lanes[lane] = collections.deque()
            self._lane_bytes[lane] = 0
            self._turns.append(lane)
        queue.append((item, cost))
        self._lane_bytes[lane] += cost
        self.bytes += cost
        self._count += 1
        return True

    def take(self, most: int) -> list[T]:
        """Up to `most` items, each lane in turn giving its oldest; per lane, order is kept."""
        taken: list[T] = []
        while self._turns and len(taken) < most:
            lane = self._turns.popleft()
            queue = self._lanes[lane]
            item, cost = queue.popleft()
            taken.append(item)
            self._lane_bytes[lane] -= cost
            self.bytes -= cost
            self._count -= 1
            if queue:
                self._turns.append(lane)
            else:
                del self._lanes[lane], self._lane_bytes[lane]
        return taken

    def clear(self) -> None:
        self._lanes.clear()
        self._lane_bytes.clear()
        self._turns.clear()
        self.bytes = self._count = 0
