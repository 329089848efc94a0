"""Screening an incoming frame: authentic, of this fleet, not this node's, fresh (sans-IO).

Safe on a transport thread, under the node's lock: the Zenoh transport screens frames as they
arrive, so forged, stale and replayed ones are counted (`defer`, flushed on the event loop)
and dropped without ever taking a place in its inbox.

Which messages are fresh: the replay guard takes each (incarnation, number) of a sender once.
A receiver that just started knows no sender, so it also asks of a sender whose incarnation it
has not verified (see `membership`) that the message was sent after the receiver started, by
the sender's clock: a recording made before is refused (`unverified`). Once verified, the
sender's heartbeat has raised the guard's floor to its last message number, so a recording of
anything it sent before is a `duplicate`. A sender whose clock lags is heard from its
verifying heartbeat on, within a round trip of meeting. Heartbeats themselves are judged by
what they name, not by the time (see `membership`).
"""

from __future__ import annotations

import collections
import dataclasses
import math
from collections.abc import Callable

import msgspec

from swarmlink.config import SwarmLinkConfig
from swarmlink.envelope import DropReason, Envelope, FrameCodec, Rejected
from swarmlink.heartbeat import Heartbeat
from swarmlink.membership import Membership
from swarmlink.replay import ReplayGuard

_BEATS = "heartbeats"  # the replay-guard stream of a sender's heartbeats


@dataclasses.dataclass(frozen=True, slots=True)
class Admitted:
    """A frame that passed screening: authentic, of this fleet, fresh; `arrival` is monotonic.

    `skipped`: frames of the sender that never arrived before it; `news`: its incarnation was
    not known here (answer with a heartbeat); `beat`: the heartbeat it carries, if one;
    `wakes`: delivering it changes membership (the sender joins or comes back).
    """

    envelope: Envelope
    arrival: float
    skipped: int
    news: bool
    beat: Heartbeat | None
    wakes: bool


class Screen:
    """The checks every incoming frame passes before the node delivers it."""

    def __init__(self, config: SwarmLinkConfig, codec: FrameCodec, membership: Membership, *,
                 clock: Callable[[], float], monotonic: Callable[[], float]) -> None:
        self._config = config
        self._codec = codec
        self._membership = membership
        self._clock = clock
        self._monotonic = monotonic
        self._guard = ReplayGuard(config.staleness_s)
        self._beat_decoder = msgspec.msgpack.Decoder(Heartbeat)
        self._deferred: collections.Counter[tuple[str, DropReason]] = collections.Counter()
        self._deferred_detail: dict[DropReason, str] = {}
        self.started_at = math.inf  # wall clock, set when the node starts

    def admit(self, frame: bytes, key_sender: str | None) -> Admitted:
        """Authenticate and check one frame (caller holds the node's lock); raises Rejected."""
        envelope = self._codec.open(frame)
        name, sender, incarnation = envelope.type, envelope.sender, envelope.incarnation
        if envelope.fleet != self._config.fleet_id:
            raise Rejected(DropReason.WRONG_FLEET, envelope.fleet, name)
        if key_sender is not None and key_sender != sender:
            raise Rejected(DropReason.SENDER_MISMATCH, f"{key_sender} != {sender}", name)
        if sender == self._config.drone_id:
            raise Rejected(DropReason.OWN_ID, "another node uses this drone id", name)
        beat = self._decode_beat(envelope) if name == Heartbeat.TYPE else None
        membership = self._membership
        if (beat is None and envelope.sent_at < self.started_at
                and not membership.is_verified(sender, incarnation)):
            raise Rejected(DropReason.UNVERIFIED, f"{sender} incarnation {incarnation}: sent "
                           "before this node started, by a sender not yet verified", name)
        now = self._clock()
        try:
            skipped = self._guard.admit(
                (sender, _BEATS) if beat is not None else sender, incarnation, envelope.seq,
                envelope.sent_at, now,
            )
        except Rejected as rejected:
            rejected.type_name = name
            raise
        arrival = self._monotonic()
        news = membership.heard_of(sender, incarnation, arrival)
        if beat is not None:
            skipped = 0
            if membership.verify(sender, incarnation, beat):
                skipped = self._guard.raise_floor(sender, incarnation, beat.seq, now)
        wakes = membership.touch(sender, incarnation, arrival)
        return Admitted(envelope, arrival, skipped, news, beat, wakes)

    def _decode_beat(self, envelope: Envelope) -> Heartbeat:
        if envelope.version != Heartbeat.VERSION:
            raise Rejected(DropReason.BAD_VERSION, f"heartbeat v{envelope.version}",
                           envelope.type)
        try:
            return self._beat_decoder.decode(envelope.payload)
        except (msgspec.DecodeError, msgspec.ValidationError) as exc:
            raise Rejected(DropReason.INVALID, str(exc), envelope.type) from None

    def defer(self, rejected: Rejected) -> None:
        """Count a frame refused on a transport thread (caller holds the node's lock)."""
        self._deferred[(rejected.type_name, rejected.reason)] += 1
        self._deferred_detail[rejected.reason] = rejected.detail

    def take_deferred(self) -> list[tuple[Rejected, int]]:
        """What was deferred since the last call (caller holds the node's lock), with counts."""
        deferred, self._deferred = self._deferred, collections.Counter()
        details, self._deferred_detail = self._deferred_detail, {}
        return [(Rejected(reason, details.get(reason, ""), type_name), count)
                for (type_name, reason), count in deferred.items()]
