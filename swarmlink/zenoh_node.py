"""SwarmLinkNode: one Zenoh peer session per drone, carrying every frame of that node.

Wiring, and why:
* One publisher per node, on `<prefix>/<fleet>/msg/<drone>`, carries every
  frame the node sends, broadcast or directed (the envelope names the
  receivers; the others skip the frame after checking it). One reliable stream
  per sender is what makes per-sender order hold across message types and
  across broadcast and directed sends, and lets sequence numbers reveal gaps.
* Congestion control is BLOCK: under a burst Zenoh waits for queue space
  rather than dropping. A blocking put must not stall the event loop, so
  frames go, in order, through a sender thread; only a lone frame that cannot
  wait behind anything is put directly (see `sender`).
* Zenoh runs callbacks on its own threads. There each frame is *screened* at
  once (tag, fleet, sender, freshness: `screen`), so forged,
  stale and replayed frames are counted and dropped without ever being queued,
  however fast they come and even while the event loop is busy. What passes
  goes into a fair inbox, one queue per sender (`inbox`), drained on the event
  loop (woken with `call_soon_threadsafe`, in bounded batches so a burst cannot
  starve other work), where frames are verified, decoded and handed to the
  behaviours. The inbox holds at most `INBOX_LIMIT_BYTES`, one sender at most a
  quarter of it: frames beyond (an authentic sender faster than the loop reads)
  are dropped unread and counted as `overload`, and they cost that sender only.
* Membership: the node beats (see `heartbeat`, `membership`) on a timer on the
  loop; it declares one liveliness token and watches the fleet's tokens with
  history, as hints (a late joiner answers every drone at once) and as the
  fast loss signal. The link lease is set from `lease_ms`: a frozen node is
  seen lost after the lease it announces itself.
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import Callable
from typing import Any

import zenoh

from swarmlink.config import SwarmLinkConfig
from swarmlink.core import NodeCore
from swarmlink.envelope import DropReason, Rejected
from swarmlink.inbox import FairInbox
from swarmlink.membership import Token, fleet_prefix, token_key, token_selector
from swarmlink.node import BaseNode
from swarmlink.screen import Admitted
from swarmlink.sender import FrameSender
from swarmlink.zenoh_config import build_zenoh_config, prepare_runtime

_DRAIN_BATCH = 256
INBOX_LIMIT_BYTES = 64 * 2**20
_ITEM_OVERHEAD = 128  # what an inbox entry costs beyond its frame's bytes, roughly
_FLUSH_TIMEOUT_S = 2.0
_Item = Admitted | tuple[bool, Token]


class SwarmLinkNode(BaseNode):
    """The Zenoh transport: `async with SwarmLinkNode(config) as node:`."""

    def __init__(
        self,
        config: SwarmLinkConfig,
        *,
        clock: Callable[[], float] = time.time,
        direct_send: bool = True,
    ) -> None:
        """`direct_send=False` sends every frame through the sender thread (for measurements)."""
        super().__init__(NodeCore(config, self._transmit, clock=clock, wake=self._wake))
        self._direct_send = direct_send
        self._prefix = fleet_prefix(config)
        self._msg_head = f"{self._prefix}/msg/"
        self._loop: asyncio.AbstractEventLoop | None = None
        self._session: Any = None
        self._entities: list[Any] = []
        self._sender: FrameSender | None = None
        self._lock = self._core.lock  # screening and queueing are one step
        self._inbox: FairInbox[_Item] = FairInbox(INBOX_LIMIT_BYTES)
        self._overflowed = 0
        self._bad_tokens: tuple[int, str] = (0, "")
        self._drain_scheduled = False
        self._accepting = False
        self._poll_handle: asyncio.Handle | None = None

    @property
    def send_queue_depth(self) -> int:
        return 0 if self._sender is None else self._sender.depth()

    def stats(self) -> dict[str, Any]:
        snapshot = super().stats()
        snapshot["send_queue"] = self.send_queue_depth
        if self._sender is not None:
            snapshot["direct_puts"] = self._sender.direct_puts
            snapshot["threaded_puts"] = self._sender.threaded_puts
            snapshot["slow_direct_puts"] = self._sender.slow_direct_puts
        snapshot["inbox"] = len(self._inbox)
        return snapshot

    async def start(self) -> None:
        """Open the session and declare everything; raises ConnectionError if Zenoh refuses."""
        self._loop = asyncio.get_running_loop()
        prepare_runtime()
        zconf = build_zenoh_config(self.config)
        self._core.start()
        try:
            self._session = await asyncio.to_thread(zenoh.open, zconf)
            self._declare()
        except BaseException as exc:
            await self.stop()
            if isinstance(exc, zenoh.ZError):
                raise ConnectionError(f"swarmlink {self.self_id}: Zenoh: {exc}") from None
            raise
        self._core.log.info(
            "swarmlink.started", incarnation=self.incarnation, role=self.config.role,
            listen=list(self.config.listen), connect=list(self.config.connect),
        )

    def _declare(self) -> None:
        session = self._session
        publisher = session.declare_publisher(
            f"{self._msg_head}{self.self_id}",
            congestion_control=zenoh.CongestionControl.BLOCK,
            express=self.config.express,
            allowed_destination=zenoh.Locality.REMOTE,
        )
        self._entities.append(publisher)
        self._sender = FrameSender(
            publisher.put, self._send_failed, drain_s=self.config.lease_ms / 1000,
            direct=self._direct_send, on_slow_put=self._slow_put,
        )
        self._accepting = True
        self._entities.append(
            session.declare_subscriber(
                f"{self._msg_head}*", self._on_sample, allowed_origin=zenoh.Locality.REMOTE
            )
        )
        self._entities.append(
            session.liveliness().declare_subscriber(
                token_selector(self.config), self._on_token, history=True
            )
        )
        token = self._core.own_token
        if token is not None:
            self._entities.append(
                session.liveliness().declare_token(token_key(self.config, token))
            )
        self._poll()

    def _wake(self) -> None:
        """The core wants `poll` soon (on the loop: the core runs there)."""
        if self._loop is None:
            return
        if self._poll_handle is not None:
            self._poll_handle.cancel()
        self._poll_handle = self._loop.call_soon(self._poll)

    def _poll(self) -> None:
        """Beat and expire peers as the core asks; re-armed for the core's next deadline."""
        self._poll_handle = None
        if not self.running or self._loop is None:
            return
        now = time.monotonic()
        wake = self._core.poll(now)
        if wake != float("inf"):
            self._poll_handle = self._loop.call_later(max(0.0, wake - now), self._poll)

    async def stop(self) -> None:
        """Flush queued frames, withdraw the token, close the session, cancel callbacks."""
        await self._core.close()
        if self._poll_handle is not None:
            self._poll_handle.cancel()
            self._poll_handle = None
        if self._sender is not None:
            await asyncio.to_thread(self._sender.close, _FLUSH_TIMEOUT_S)
            self._sender = None
        with self._lock:
            self._accepting = False
            self._inbox.clear()
        entities, self._entities = self._entities, []
        session, self._session = self._session, None
        if session is not None:
            await asyncio.to_thread(self._close_session, session, entities)
            self._core.log.info("swarmlink.stopped")

    @staticmethod
    def _close_session(session: Any, entities: list[Any]) -> None:
        for entity in reversed(entities):
            with contextlib.suppress(zenoh.ZError):
                entity.undeclare()
        session.close()

    def _transmit(self, frame: bytes) -> None:
        if self._sender is not None:
            self._sender.send(frame)

    def _send_failed(self, exc: BaseException) -> None:
        """Runs on the sender thread."""
        self._call_on_loop(self._count_send_error, repr(exc))

    def _slow_put(self, seconds: float) -> None:
        self._core.log.warning("swarmlink.slow_put", seconds=round(seconds, 4))

    def _count_send_error(self, error: str) -> None:
        self.metrics.send_errors += 1
        self._core.log.warning("swarmlink.send_failed", error=error)

    def _call_on_loop(self, callback: Callable[..., None], *args: Any) -> None:
        loop = self._loop
        if loop is None:
            return
        with contextlib.suppress(RuntimeError):  # a closed loop: the node is gone
            loop.call_soon_threadsafe(callback, *args)

    # -- Zenoh threads ----------------------------------------------------------------------

    def _on_sample(self, sample: Any) -> None:
        frame = sample.payload.to_bytes()
        key = str(sample.key_expr)
        head = self._msg_head
        sender = key[len(head):] if key.startswith(head) else ""
        core = self._core
        with self._lock:
            if not self._accepting:
                return
            try:
                admitted = core.screen.admit(frame, sender)
            except Rejected as rejected:
                core.screen.defer(rejected)
            except Exception as exc:  # a bug here must cost one frame, never the node
                core.screen.defer(Rejected(DropReason.INTERNAL, repr(exc)))
            else:
                if not self._inbox.put(sender, admitted, len(frame) + _ITEM_OVERHEAD):
                    self._overflowed += 1
            self._schedule_drain_locked()

    def _on_token(self, sample: Any) -> None:
        alive = sample.kind == zenoh.SampleKind.PUT
        key = str(sample.key_expr)
        token = self._core.check_token(key)
        with self._lock:
            if not self._accepting:
                return
            if token is None:
                self._bad_tokens = (self._bad_tokens[0] + 1, key)
            elif not self._inbox.put(token.drone_id, (alive, token), _ITEM_OVERHEAD):
                self._overflowed += 1
            self._schedule_drain_locked()

    def _schedule_drain_locked(self) -> None:
        if not self._drain_scheduled:
            self._drain_scheduled = True
            self._call_on_loop(self._drain)

    # -- event loop -------------------------------------------------------------------------

    def _drain(self) -> None:
        with self._lock:
            batch = self._inbox.take(_DRAIN_BATCH)
            overflowed, self._overflowed = self._overflowed, 0
            (bad_tokens, bad_key), self._bad_tokens = self._bad_tokens, (0, "")
            more = len(self._inbox) > 0
            if not more:
                self._drain_scheduled = False
        core = self._core
        core.flush_drops()
        if overflowed:
            core.dropped_unread(overflowed)
        if bad_tokens:
            core.bad_tokens(bad_tokens, bad_key)
        for item in batch:
            if isinstance(item, Admitted):
                core.deliver(item)
            else:
                core.token_event(*item)
        if more and self._loop is not None:
            self._loop.call_soon(self._drain)
