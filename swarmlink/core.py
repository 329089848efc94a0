"""What every node does whatever moves its frames: seal, screen, deliver, beat, track peers.

A transport (Zenoh or in-process) gives the core a `transmit(frame)` function and a `wake()`
function (call `poll` soon), feeds it the frames and liveliness changes it sees, and calls
`poll(now)` again at the time each `poll` returns. An incoming frame goes through two steps:
`screen.admit` (see `screen`; on a transport thread if need be, under `lock`) and `deliver`
(membership events, decoding, dispatch; on the event loop).
"""

from __future__ import annotations

import functools
import math
import threading
import time
from collections.abc import Awaitable, Callable, Collection
from typing import Any, Literal

import msgspec

from swarmlink.config import SwarmLinkConfig
from swarmlink.dispatch import Callback, Lanes
from swarmlink.envelope import FORMAT, DropReason, Envelope, FrameCodec, Rejected
from swarmlink.heartbeat import Heartbeat, interval_ms
from swarmlink.membership import Membership, MembershipEvent, Token, parse_token
from swarmlink.messages import Message, MessageRegistry, UnknownMessageType, type_key
from swarmlink.metrics import UNKNOWN_TYPE, RateLimitedLog, SwarmLinkMetrics, default_logger
from swarmlink.screen import Admitted, Screen

MembershipCallback = Callable[[MembershipEvent], Awaitable[None] | None]
_State = Literal["new", "running", "halted", "stopped"]


class NodeCore:
    """Transport-independent state of one node.

    Every method runs on the node's event loop except `check_token`, which a transport
    thread may call, as it may call `screen` while holding `lock`.
    """

    def __init__(
        self,
        config: SwarmLinkConfig,
        transmit: Callable[[bytes], None],
        *,
        clock: Callable[[], float] = time.time,
        monotonic: Callable[[], float] = time.monotonic,
        transmit_beat: Callable[[bytes], None] | None = None,
        wake: Callable[[], None] = lambda: None,
    ) -> None:
        """`transmit_beat` carries periodic heartbeats (default: `transmit`)."""
        self.config = config
        self.self_id = config.drone_id
        self.incarnation = (
            config.incarnation if config.incarnation is not None else time.time_ns() // 1000
        )
        self.lock = threading.Lock()
        self.registry = MessageRegistry()
        self.codec = FrameCodec(config.fleet_secret, config.max_payload)
        self.interval_s = interval_ms(config.lease_ms) / 1000
        self.membership = Membership(
            self.self_id, self.incarnation, forget_s=config.staleness_s, nudge_s=self.interval_s
        )
        self.metrics = SwarmLinkMetrics(lambda: self.membership.peers)
        self.log = default_logger(drone_id=self.self_id, fleet_id=config.fleet_id)
        self._limited = RateLimitedLog(self.log)
        self._lanes = Lanes(self._callback_failed)
        self._handlers: dict[tuple[str, int], tuple[Callback, ...]] = {}
        self._membership_handlers: tuple[Callback, ...] = ()
        self._transmit = transmit
        self._transmit_beat = transmit_beat or transmit
        self._clock = clock
        self._monotonic = monotonic
        self._seq = 0
        self._beat_seq = 0
        self._next_beat = -math.inf
        self._beat_wanted = False
        self._wake = wake
        self.screen = Screen(config, self.codec, self.membership, clock=clock,
                             monotonic=monotonic)
        self.state: _State = "new"

    # -- behaviour side -------------------------------------------------------------------

    def register(self, msg_type: type[Message], callback: Callback) -> None:
        if not callable(callback):
            raise TypeError("callback must be callable")
        if type_key(msg_type)[0] == Heartbeat.TYPE:
            raise TypeError(f"{Heartbeat.TYPE} is SwarmLink's own message type")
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
        if self._beat_wanted:
            self._beat(periodic=False)  # what this node heard of is named before it speaks
        payload = self.registry.encode(msg)
        if len(payload) > self.config.max_payload:
            raise ValueError(
                f"{name} payload is {len(payload)} bytes, over max_payload "
                f"{self.config.max_payload}"
            )
        self._seq += 1
        frame = self._seal(name, version, payload, to, self._seq)
        counters = self.metrics.of(name)
        counters.sent += 1
        counters.bytes_sent += len(frame)
        self._transmit(frame)

    def _seal(
        self, name: str, version: int, payload: bytes, to: tuple[str, ...] | None, seq: int
    ) -> bytes:
        envelope = Envelope(
            FORMAT, self.config.fleet_id, self.self_id, self.incarnation, seq, self._clock(),
            to, name, version, payload,
        )
        return self.codec.seal(envelope)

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

    # -- heartbeats and time ----------------------------------------------------------------

    def _want_beat(self) -> None:
        """Beat soon, and in any case before the next message: many reasons make one beat."""
        if not self._beat_wanted:
            self._beat_wanted = True
            self._wake()

    def _beat(self, *, periodic: bool) -> None:
        """Send a heartbeat naming every node this one has heard of (trimmed to max_payload)."""
        self._beat_wanted = False
        with self.lock:
            heard = self.membership.heard(self._monotonic())
        lease_ms = self.config.lease_ms
        while True:
            beat = Heartbeat(member=self.config.is_drone, seq=self._seq, lease_ms=lease_ms,
                             interval_ms=interval_ms(lease_ms), heard=heard)
            payload = self.registry.encode(beat)
            if len(payload) <= self.config.max_payload or not heard:
                break
            heard = dict(list(heard.items())[: len(heard) // 2])
        self._beat_seq += 1
        frame = self._seal(Heartbeat.TYPE, Heartbeat.VERSION, payload, None, self._beat_seq)
        self.metrics.heartbeats.sent += 1
        self.metrics.heartbeats.bytes_sent += len(frame)
        (self._transmit_beat if periodic else self._transmit)(frame)

    def poll(self, now: float, *, stalled_s: float = 0.0) -> float:
        """Beat if due, lose peers whose evidence ran out; returns when to be polled next.

        `stalled_s`: how long the transport itself could deliver nothing (in-process, where
        the network is the event loop); that time does not count against the peers.
        """
        if self.state != "running":
            return math.inf
        if stalled_s > 0:
            with self.lock:
                self.membership.postpone(stalled_s)
        if self._beat_wanted:
            self._beat(periodic=False)
        elif now >= self._next_beat:
            self._beat(periodic=True)
            self._next_beat = now + self.interval_s
        with self.lock:
            events = self.membership.expire(now)
            next_expiry = self.membership.next_expiry()
        self._emit(events)
        return min(self._next_beat, next_expiry)

    # -- transport side -------------------------------------------------------------------

    @functools.cached_property
    def own_token(self) -> Token | None:
        """The liveliness token this node declares; operators declare none."""
        if not self.config.is_drone:
            return None
        tag = self.codec.token_tag(self.self_id, self.incarnation)
        return Token(self.self_id, self.incarnation, tag)

    def start(self) -> None:
        if self.state != "new":
            raise RuntimeError("a swarmlink node can be started once")
        self.screen.started_at = self._clock()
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
        """An async callback is running or a heartbeat is about to be sent."""
        return self._lanes.busy or self._beat_wanted

    @property
    def peers(self) -> frozenset[str]:
        with self.lock:
            return self.membership.peers

    def receive_frame(self, frame: bytes, key_sender: str | None = None) -> None:
        """Screen and deliver one frame; anything wrong is counted and logged, not raised."""
        if self.state != "running":
            return
        try:
            with self.lock:
                admitted = self.screen.admit(frame, key_sender)
        except Rejected as rejected:
            self._drop(rejected)
            return
        except Exception as exc:  # a bug here must cost one frame, never the node
            self._drop(Rejected(DropReason.INTERNAL, repr(exc)))
            return
        self.deliver(admitted)

    def flush_drops(self) -> None:
        """Count and log, on the loop, what transport threads refused since the last flush."""
        with self.lock:
            deferred = self.screen.take_deferred()
        for rejected, count in deferred:
            self._drop(rejected, count)

    def deliver(self, admitted: Admitted) -> None:
        """Verify, decode and dispatch a screened frame; anything wrong is counted and logged."""
        if self.state != "running":
            return
        try:
            self._deliver(admitted)
        except Rejected as rejected:
            self._drop(rejected)
        except Exception as exc:  # a bug here must cost one frame, never the node
            self._drop(Rejected(DropReason.INTERNAL, repr(exc)))

    def _deliver(self, admitted: Admitted) -> None:
        envelope, sender, name = admitted.envelope, admitted.envelope.sender, admitted.envelope.type
        if admitted.wakes:
            with self.lock:
                events = self.membership.evidence(sender, envelope.incarnation, admitted.arrival)
            self._emit(events)
        if admitted.news or admitted.wakes:
            # Named before anything else this node sends once it heard of it; and a peer that
            # (re)joins here hears back at once: both ends see each other within a round trip.
            self._want_beat()
        self.metrics.last_seen[sender] = self._clock()
        if admitted.skipped:
            self.metrics.gaps[sender] += admitted.skipped
            self._limited.warning(
                f"gap:{sender}", "swarmlink.gap", peer=sender, missing=admitted.skipped,
                seq=envelope.seq,
            )
        if admitted.beat is not None:
            self.metrics.heartbeats.delivered += 1
            return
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
        self._lanes.submit(sender, handlers, (msg, sender))

    def dropped_unread(self, count: int) -> None:
        """`count` frames the transport had to drop before reading them (its inbox was full)."""
        self._drop(Rejected(DropReason.OVERLOAD, f"{count} frames over the inbox limit"), count)

    def _drop(self, rejected: Rejected, count: int = 1) -> None:
        type_name = rejected.type_name
        known = self.registry.knows_name(type_name) or type_name == Heartbeat.TYPE
        counters = self.metrics.of(type_name if known else UNKNOWN_TYPE)
        counters.dropped[rejected.reason.value] += count
        self._limited.warning(
            f"drop:{rejected.reason.value}", "swarmlink.dropped",
            reason=rejected.reason.value, type=type_name[:128], detail=rejected.detail[:200],
        )

    def check_token(self, key: str) -> Token | None:
        """The token a liveliness key names if its tag is right (thread-safe), else None."""
        token = parse_token(self.config, key)
        if token is None or not self.codec.token_ok(token.drone_id, token.incarnation, token.tag):
            return None
        return token

    def bad_tokens(self, count: int, key: str) -> None:
        self.metrics.bad_tokens += count
        self._limited.warning("token", "swarmlink.bad_token", key=key[:200])

    def token_changed(self, alive: bool, key: str) -> None:
        """A liveliness key under the fleet's prefix appeared (alive) or disappeared."""
        if self.state != "running":
            return
        token = self.check_token(key)
        if token is None:
            self.bad_tokens(1, key)
            return
        self.token_event(alive, token)

    def token_event(self, alive: bool, token: Token) -> None:
        """A checked token appeared or disappeared: a hint, see `membership`."""
        if self.state != "running":
            return
        if token.drone_id == self.self_id:
            if token.incarnation != self.incarnation and alive:
                self._limited.warning(
                    "own_id", "swarmlink.duplicate_drone_id", incarnation=token.incarnation
                )
            return
        with self.lock:
            if alive:
                answer = self.membership.token_appeared(
                    token.drone_id, token.incarnation, self._monotonic()
                )
                events = []
            else:
                answer = False
                events = self.membership.token_gone(token.drone_id, token.incarnation)
        if answer:
            self._want_beat()
        self._emit(events)

    def links_lost(self) -> None:
        """This node lost every link at once (its own session or process stalled)."""
        with self.lock:
            events = self.membership.clear()
        self._emit(events)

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
        self.flush_drops()
        snapshot = self.metrics.snapshot()
        snapshot["callback_backlog"] = self._lanes.backlog()
        snapshot["incarnation"] = self.incarnation
        snapshot["seq"] = self._seq
        return snapshot
