"""Node counters: per message type sent / delivered / dropped by reason; peers; last seen."""

from __future__ import annotations

import dataclasses
import time
from collections import Counter
from collections.abc import Callable
from typing import Any

import structlog

UNKNOWN_TYPE = "?"


@dataclasses.dataclass
class TypeCounters:
    """Counters for one message type name (all versions); bytes are whole sealed frames."""

    sent: int = 0
    delivered: int = 0
    bytes_sent: int = 0
    dropped: Counter[str] = dataclasses.field(default_factory=Counter)


@dataclasses.dataclass
class HeartbeatCounters:
    """Heartbeats sent (frames and bytes) and delivered; kept apart from the message types."""

    sent: int = 0
    bytes_sent: int = 0
    delivered: int = 0


class SwarmLinkMetrics:
    """Live counters of one node; `snapshot()` gives a JSON-ready copy for status and logs.

    Frames rejected before their type is authenticated (bad tag, oversize,
    malformed) are counted under the type name "?". Heartbeats count in `heartbeats`,
    not in `sent()`/`delivered()`; refused ones count in `dropped()` like any frame.
    Transport threads add to these counters too, so readers copy before iterating.
    """

    def __init__(self, peers: Callable[[], frozenset[str]]) -> None:
        self._peers = peers
        self.by_type: dict[str, TypeCounters] = {}
        self.heartbeats = HeartbeatCounters()
        self.last_seen: dict[str, float] = {}
        self.gaps: Counter[str] = Counter()
        self.not_addressed = 0
        self.callback_errors = 0
        self.send_errors = 0
        self.bad_tokens = 0
        self.membership_events = 0

    def of(self, type_name: str) -> TypeCounters:
        counters = self.by_type.get(type_name)
        if counters is None:
            counters = self.by_type[type_name] = TypeCounters()
        return counters

    @property
    def peers(self) -> frozenset[str]:
        return self._peers()

    def sent(self, type_name: str | None = None) -> int:
        return self._total(type_name, lambda c: c.sent)

    def delivered(self, type_name: str | None = None) -> int:
        return self._total(type_name, lambda c: c.delivered)

    def dropped(self, reason: str | None = None, type_name: str | None = None) -> int:
        """Frames dropped for `reason` (all reasons when None), of one type or all."""
        return self._total(
            type_name,
            lambda c: sum(list(c.dropped.values())) if reason is None else c.dropped[reason],
        )

    def _total(self, type_name: str | None, pick: Callable[[TypeCounters], int]) -> int:
        if type_name is not None:
            counters = self.by_type.get(type_name)
            return 0 if counters is None else pick(counters)
        return sum(pick(c) for c in list(self.by_type.values()))

    def snapshot(self) -> dict[str, Any]:
        return {
            "peers": sorted(self.peers),
            "last_seen": dict(self.last_seen),
            "types": {
                name: {"sent": c.sent, "delivered": c.delivered, "bytes_sent": c.bytes_sent,
                       "dropped": dict(c.dropped)}
                for name, c in sorted(list(self.by_type.items()))
            },
            "heartbeats": dataclasses.asdict(self.heartbeats),
            "gaps": dict(self.gaps),
            "not_addressed": self.not_addressed,
            "callback_errors": self.callback_errors,
            "send_errors": self.send_errors,
            "bad_tokens": self.bad_tokens,
            "membership_events": self.membership_events,
        }


class RateLimitedLog:
    """Emits at most one warning per key per interval, reporting how many were suppressed."""

    def __init__(
        self,
        logger: Any,
        interval_s: float = 5.0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self._log = logger
        self._interval = interval_s
        self._clock = clock
        self._last: dict[str, float] = {}
        self._suppressed: Counter[str] = Counter()

    def warning(self, limit_key: str, event: str, **fields: Any) -> bool:
        now = self._clock()
        last = self._last.get(limit_key)
        if last is not None and now - last < self._interval:
            self._suppressed[limit_key] += 1
            return False
        self._last[limit_key] = now
        suppressed = self._suppressed.pop(limit_key, 0)
        self._log.warning(event, suppressed=suppressed, **fields)
        return True


def default_logger(**bind: Any) -> Any:
    return structlog.get_logger("swarmlink").bind(**bind)
