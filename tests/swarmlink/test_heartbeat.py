"""Heartbeats at the core (sans-IO): who is verified, what a recording is worth, what beats cost."""

from __future__ import annotations

import msgspec
import pytest

from swarmlink import SwarmLinkConfig
from swarmlink.core import NodeCore
from swarmlink.envelope import Envelope
from swarmlink.heartbeat import Heartbeat
from tests.swarmlink.fleet import SECRET
from tests.swarmlink.msgs import Note


class Wire:
    """A core whose frames are kept, with a clock the test moves (wall = 1000 + now)."""

    def __init__(self, drone_id: str, incarnation: int, now: float = 0.0, **kw: object) -> None:
        self.sent: list[bytes] = []
        self.now = now
        config = SwarmLinkConfig(drone_id=drone_id, fleet_id="testfleet",
                                 fleet_secret=SECRET.encode(), incarnation=incarnation, **kw)
        self.core = NodeCore(config, self.sent.append, clock=lambda: 1000.0 + self.now,
                             monotonic=lambda: self.now)
        self.notes: list[tuple[str, str]] = []
        self.core.register(Note, lambda m, s: self.notes.append((s, m.text)))
        self.core.start()

    def take(self) -> list[bytes]:
        frames, self.sent[:] = list(self.sent), []
        return frames

    def hear(self, frames: list[bytes], sender: str) -> None:
        for frame in frames:
            self.core.receive_frame(frame, sender)

    def types(self, frames: list[bytes]) -> list[str]:
        return [msgspec.msgpack.decode(f[:-32], type=Envelope).type for f in frames]


def meet(a: Wire, b: Wire) -> None:
    """Exchange frames until neither has anything more to say."""
    a.core.poll(a.now)
    b.core.poll(b.now)
    for _ in range(4):
        b.hear(a.take(), a.core.self_id)
        b.core.poll(b.now)
        a.hear(b.take(), b.core.self_id)
        a.core.poll(a.now)


def test_two_nodes_verify_each_other_within_a_few_beats() -> None:
    a, b = Wire("a", 1), Wire("b", 2)
    meet(a, b)
    assert a.core.peers == {"b"} and b.core.peers == {"a"}
    assert a.core.metrics.heartbeats.sent <= 3 and a.core.metrics.sent() == 0


def test_a_recording_played_to_a_restarted_receiver_is_refused_whether_or_not_its_sender_lives(
) -> None:
    a, b = Wire("a", 1), Wire("b", 2)
    meet(a, b)
    for n in range(5):
        a.core.forward(Note, Note(text=f"n{n}"))
    recording = a.take()
    b.hear(recording, "a")
    assert len(b.notes) == 5
    a.now = 5.0
    restarted = Wire("b", 3, now=5.0)  # same drone, new incarnation, remembers nothing
    restarted.hear(recording, "a")  # the sender may be dead: sent before the restart
    assert restarted.notes == [] and restarted.core.peers == frozenset()
    assert restarted.core.metrics.dropped("unverified") == 5
    meet(a, restarted)  # the live sender proves itself, and says it sent up to n4 before
    restarted.hear(recording, "a")
    assert restarted.notes == [] and restarted.core.metrics.dropped("duplicate") == 5
    a.core.forward(Note, Note(text="live"))
    restarted.hear(a.take(), "a")
    assert restarted.notes == [("a", "live")] and restarted.core.peers == {"a"}


def test_a_sender_not_yet_verified_is_heard_when_it_sent_after_the_receiver_started() -> None:
    """At a fleet's start, messages sent before the first heartbeats still get through."""
    a, b = Wire("a", 1), Wire("b", 2)
    a.core.forward(Note, Note(text="early"))
    b.hear(a.take(), "a")
    assert b.notes == [("a", "early")] and b.core.peers == frozenset()


def test_a_node_names_a_newcomer_in_a_beat_before_its_next_message() -> None:
    a, b = Wire("a", 1), Wire("b", 2)
    meet(a, b)
    c = Wire("c", 3)
    c.core.poll(0.0)
    a.hear(c.take(), "c")  # a hears of c's incarnation
    a.core.forward(Note, Note(text="after"))
    frames = a.take()
    assert a.types(frames) == [Heartbeat.TYPE, Note.TYPE]
    beat = msgspec.msgpack.decode(
        msgspec.msgpack.decode(frames[0][:-32], type=Envelope).payload, type=Heartbeat)
    assert beat.heard == {"b": 2, "c": 3}
    c.hear(frames, "a")
    assert c.notes == [("a", "after")]


def test_a_silent_peer_is_lost_after_its_lease_and_one_beat() -> None:
    a, b = Wire("a", 1, lease_ms=1000), Wire("b", 2, lease_ms=1000)
    meet(a, b)
    lost_at = None
    for step in range(1, 40):
        a.now = step * 0.05
        a.core.poll(a.now)
        a.take()
        if "b" not in a.core.peers:
            lost_at = a.now
            break
    assert lost_at is not None and 1.25 <= lost_at <= 1.35


def test_heartbeats_shrink_to_fit_max_payload_and_are_not_a_behaviours_type() -> None:
    a = Wire("a", 1, max_payload=100)
    for n in range(20):
        a.core.membership.heard_of(f"drone-with-a-long-name-{n:02d}", 10**15 + n, 0.0)
    a.core.poll(0.0)
    (frame,) = a.take()
    envelope = msgspec.msgpack.decode(frame[:-32], type=Envelope)
    assert 0 < len(envelope.payload) <= 100
    assert len(msgspec.msgpack.decode(envelope.payload, type=Heartbeat).heard) >= 1
    with pytest.raises(TypeError, match="own message type"):
        a.core.register(Heartbeat, lambda m, s: None)
