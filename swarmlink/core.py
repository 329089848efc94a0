"""What every node does whatever moves its frames: seal, admit, decode, dispatch, track peers.

A transport (Zenoh or in-process) gives the core a `transmit(frame)` function
and feeds it, on the event loop, the frames and liveliness changes it sees.
"""

from __future__ import annotations

import time
from collections.abc import Awaitable, Callable, Collection
from typing import Any, Literal

import msgspec

from swarmlink.config import SwarmLinkConfig
from swarmlink.dispatch import Callback, Lanes
from swarmlink.envelope import FORMAT, DropReason, Envelope, FrameCodec, Rejected
from swarmlink.membership import MembershipEvent, MembershipTable, Token, parse_token
from swarmlink.messages import Message, MessageRegistry, UnknownMessageType, type_key
from swarmlink.metrics import UNKNOWN_TYPE, RateLimitedLog, SwarmLinkMetrics, default_logger
from swarmlink.replay import ReplayGuard

MembershipCallback = Callable[[MembershipEvent], Awaitable[None] | None]
_State = Literal["new", "running", "halted", "stopped"]


class NodeCore:
    """Transport-independent state of one node; every method runs on the node's event loop."""

    def __init__(
        self,
        config: SwarmLinkConfig,
        transmit: Callable[[bytes], None],
        *,
        clock: Callable[[], float] = time.time,
    ) -> None:
        self.config = config
        self.self_id = config.drone_id
        self.incarnation = (
            config.incarnation if config.incarnation is not None else time.time_ns() // 1000
        )
        self.registry = MessageRegistry()
        self.codec = FrameCodec(config.fleet_secret, config.max_payload)
        self.table = MembershipTable(self.self_id)
        self.metrics = SwarmLinkMetrics(lambda: self.table.peers)
        self.log = default_logger(drone_id=self.self_id, fleet_id=config.fleet_id)
        self._limited = RateLimitedLog(self.log)
        self._guard = ReplayGuard(config.staleness_s)
        self._lanes = Lanes(self._callback_failed)
        self._handlers: dict[tuple[str, int], tuple[Callback, ...]] = {}
        self._membership_handlers: tuple[Callback, ...] = ()
        self._transmit = transmit
        self._clock = clock
        self._seq = 0
        self.state: _State = "new"

    # -- behaviour side -------------------------------------------------------------------

    def register(self, msg_type: type[Message], callback: Callback) -> None:
        if not callable(callback):
            raise TypeError("callback must be callable")
        self.registry.add(msg_type)
        key = type_key(msg_type)
        self._handlers[key] = (*self._handlers.get(key, ()), callback)

    def on_membership(self, callback: MembershipCallback) -> None:
        if not callable(callback):
            raise TypeError("callback must be callable")
        self._membership_handlers = (*self._membership_handlers, callback)

    def forward(
        self, msg_type: type[Message], msg: Message, peers: Collection[str] | None = None
    ) -> None:
        """Seal `msg` with the next sequence number and hand it to the transport."""
        if self.state != "running":
            if self.state == "halted":
                return
            raise RuntimeError(f"swarmlink node {self.self_id} is not running")
        name, version = type_key(msg_type)
        if type(msg) is not msg_type:
            raise TypeError(f"forward({msg_type.__name__}, ...) got a {type(msg).__name__}")
        to = self._destinations(peers)
        if to == ():
            return
        self.registry.validate(msg)
        payload = self.registry.encode(msg)
        if len(payload) > self.config.max_payload:
            raise ValueError(
                f"{name} payload is {len(payload)} bytes, over max_payload "
                f"{self.config.max_payload}"
            )
        self._seq += 1
        envelope = Envelope(
            FORMAT, self.config.fleet_id, self.self_id, self.incarnation, self._seq,
            self._clock(), to, name, version, payload,
        )
        frame = self.codec.seal(envelope)
        self.metrics.of(name).sent += 1
        self._transmit(frame)

    def _destinations(self, peers: Collection[str] | None) -> tuple[str, ...] | None:
        if peers is None:
            return None
        if isinstance(peers, str | bytes):
            raise TypeError("peers must be a collection of drone ids, not a single string")
        ids = set(peers)
        for peer in ids:
            if not isinstance(peer, str) or not peer:
                raise ValueError(f"bad peer id {peer!r}")
        ids.discard(self.self_id)
        return tuple(sorted(ids))

    # -- transport side -------------------------------------------------------------------

    @property
    def own_token(self) -> Token | None:
        """The liveliness token this node declares; operators declare none."""
        if not self.config.is_drone:
            return None
        tag = self.codec.token_tag(self.self_id, self.incarnation)
        return Token(self.self_id, self.incarnation, tag)

    def start(self) -> None:
        if self.state != "new":
            raise RuntimeError("a swarmlink node can be started once")
        self.state = "running"

    def halt(self) -> None:
        """Stop at once, as a killed process would: nothing more is sent or delivered."""
        self.state = "halted"
        self._lanes.halt()

    async def close(self) -> None:
        self.state = "stopped"
        await self._lanes.close()

    async def idle(self) -> None:
        """Wait until no async callback is running."""
        await self._lanes.idle()

    @property
    def busy(self) -> bool:
        return self._lanes.busy

    def receive_frame(self, frame: bytes, key_sender: str | None = None) -> None:
        """Admit one frame from the transport; anything wrong is counted and logged, not raised."""
        if self.state != "running":
            return
        try:
            self._admit(frame, key_sender)
        except Rejected as rejected:
            self._drop(rejected)
        except Exception as exc:  # a bug here must cost one frame, never the node
            self._drop(Rejected(DropReason.INTERNAL, repr(exc)))

    def _admit(self, frame: bytes, key_sender: str | None) -> None:
        envelope = self.codec.open(frame)
        name = envelope.type
        if envelope.fleet != self.config.fleet_id:
            raise Rejected(DropReason.WRONG_FLEET, envelope.fleet, name)
        if key_sender is not None and key_sender != envelope.sender:
            raise Rejected(DropReason.SENDER_MISMATCH, f"{key_sender} != {envelope.sender}", name)
        if envelope.sender == self.self_id:
            raise Rejected(DropReason.OWN_ID, "another node uses this drone id", name)
        now = self._clock()
        try:
            skipped = self._guard.admit(
                envelope.sender, envelope.incarnation, envelope.seq, envelope.sent_at, now
            )
        except Rejected as rejected:
            rejected.type_name = name
            raise
        self.metrics.last_seen[envelope.sender] = now
        if skipped:
            self.metrics.gaps[envelope.sender] += skipped
            self._limited.warning(
                f"gap:{envelope.sender}", "swarmlink.gap", peer=envelope.sender,
                missing=skipped, seq=envelope.seq,
            )
        if envelope.to is not None and self.self_id not in envelope.to:
            self.metrics.not_addressed += 1
            return
        handlers = self._handlers.get((name, envelope.version))
        if handlers is None:
            reason = (
                DropReason.BAD_VERSION if self.registry.knows_name(name)
                else DropReason.UNKNOWN_TYPE
            )
            raise Rejected(reason, f"{name} v{envelope.version}", name)
        try:
            msg = self.registry.decode(name, envelope.version, envelope.payload)
        except (msgspec.DecodeError, msgspec.ValidationError, ValueError,
                UnknownMessageType) as exc:
            raise Rejected(DropReason.INVALID, str(exc), name) from None
        self.metrics.of(name).delivered += 1
        self._lanes.submit(envelope.sender, handlers, (msg, envelope.sender))

    def dropped_unread(self, count: int) -> None:
        """`count` frames the transport had to drop before reading them (its inbox was full)."""
        self._drop(Rejected(DropReason.OVERLOAD, f"{count} frames over the inbox limit"), count)

    def _drop(self, rejected: Rejected, count: int = 1) -> None:
        type_name = rejected.type_name
        known = self.registry.knows_name(type_name)
        counters = self.metrics.of(type_name if known else UNKNOWN_TYPE)
        counters.dropped[rejected.reason.value] += count
        self._limited.warning(
            f"drop:{rejected.reason.value}", "swarmlink.dropped",
            reason=rejected.reason.value, type=type_name[:128], detail=rejected.detail[:200],
        )

    def token_changed(self, alive: bool, key: str) -> None:
        """A liveliness token under the fleet's prefix appeared (alive) or disappeared."""
        if self.state != "running":
            return
        token = parse_token(self.config, key)
        if token is None or not self.codec.token_ok(token.drone_id, token.incarnation, token.tag):
            self.metrics.bad_tokens += 1
            self._limited.warning("token", "swarmlink.bad_token", key=key[:200])
            return
        if token.drone_id == self.self_id:
            if token.incarnation != self.incarnation and alive:
                self._limited.warning(
                    "own_id", "swarmlink.duplicate_drone_id", incarnation=token.incarnation
                )
            return
        if alive:
            self.metrics.last_seen[token.drone_id] = self._clock()
            events = self.table.appeared(token.drone_id, token.incarnation)
        else:
            events = self.table.disappeared(token.drone_id, token.incarnation)
        self._emit(events)

    def links_lost(self) -> None:
        """This node lost every link at once (its own session or process stalled)."""
        self._emit(self.table.clear())

    def _emit(self, events: list[MembershipEvent]) -> None:
        for event in events:
            self.metrics.membership_events += 1
            self.log.info(f"swarmlink.peer_{event.kind}", peer=event.peer)
            self._lanes.submit(event.peer, self._membership_handlers, (event,))

    def _callback_failed(self, exc: BaseException, callback: Callback) -> None:
        self.metrics.callback_errors += 1
        name = getattr(callback, "__qualname__", repr(callback))
        self._limited.warning(
            f"callback:{name}", "swarmlink.callback_failed", callback=name, error=repr(exc),
            exc_info=exc,
        )

    def stats(self) -> dict[str, Any]:
        """Metrics snapshot plus queue figures."""
        snapshot = self.metrics.snapshot()
        snapshot["callback_backlog"] = self._lanes.backlog()
        snapshot["incarnation"] = self.incarnation
        snapshot["seq"] = self._seq
        return snapshot
