"""Frame sealing and the replay guard (both sans-IO)."""

from __future__ import annotations

import pytest

from swarmlink.envelope import FORMAT, DropReason, Envelope, FrameCodec, Rejected
from swarmlink.replay import ReplayGuard

SECRET = b"0123456789abcdef-secret"


def envelope(**overrides: object) -> Envelope:
    fields: dict[str, object] = {
        "format": FORMAT, "fleet": "f", "sender": "d1", "incarnation": 7, "seq": 1,
        "sent_at": 100.0, "to": None, "type": "test.note", "version": 1, "payload": b"\x80",
    }
    fields.update(overrides)
    return Envelope(**fields)  # type: ignore[arg-type]


def reason_of(codec: FrameCodec, frame: bytes) -> DropReason:
    with pytest.raises(Rejected) as caught:
        codec.open(frame)
    return caught.value.reason


def test_sealed_frame_opens_to_the_same_envelope() -> None:
    codec = FrameCodec(SECRET, 1024)
    env = envelope(to=("d2", "d3"))
    assert codec.open(codec.seal(env)) == env


def test_any_flipped_byte_fails_authentication() -> None:
    codec = FrameCodec(SECRET, 1024)
    frame = codec.seal(envelope())
    for i in range(len(frame)):
        tampered = bytearray(frame)
        tampered[i] ^= 0x01
        assert reason_of(codec, bytes(tampered)) is DropReason.BAD_TAG


def test_another_secret_fails_authentication() -> None:
    frame = FrameCodec(b"another-fleet-secret!", 1024).seal(envelope())
    assert reason_of(FrameCodec(SECRET, 1024), frame) is DropReason.BAD_TAG


def test_short_and_oversize_frames_are_rejected_before_anything_else() -> None:
    codec = FrameCodec(SECRET, 100)
    assert reason_of(codec, b"x" * 10) is DropReason.MALFORMED
    assert reason_of(codec, b"x" * (codec.max_frame + 1)) is DropReason.OVERSIZE
    assert reason_of(codec, codec.seal(envelope(payload=b"x" * 101))) is DropReason.OVERSIZE


def test_authentic_but_ill_formed_envelopes_are_malformed() -> None:
    codec = FrameCodec(SECRET, 1024)
    assert reason_of(codec, codec.seal(envelope(format=FORMAT + 1))) is DropReason.MALFORMED
    assert reason_of(codec, codec.seal(envelope(sender="bad/id"))) is DropReason.MALFORMED
    assert reason_of(codec, codec.seal(envelope(seq=0))) is DropReason.MALFORMED


def test_liveliness_tags_are_bound_to_drone_and_incarnation() -> None:
    codec = FrameCodec(SECRET, 1024)
    tag = codec.token_tag("d1", 5)
    assert codec.token_ok("d1", 5, tag)
    assert not codec.token_ok("d1", 6, tag)
    assert not codec.token_ok("d2", 5, tag)
    assert not FrameCodec(b"another-fleet-secret!", 1024).token_ok("d1", 5, tag)


def admit_reason(guard: ReplayGuard, *args: float) -> DropReason:
    with pytest.raises(Rejected) as caught:
        guard.admit("d1", *args)  # type: ignore[arg-type]
    return caught.value.reason


def test_guard_accepts_each_sequence_number_once_and_counts_gaps() -> None:
    guard = ReplayGuard(staleness_s=30)
    assert guard.admit("d1", 7, 5, 100.0, 100.0) == 0  # first contact mid-stream
    assert guard.admit("d1", 7, 6, 100.0, 100.0) == 0
    assert admit_reason(guard, 7, 6, 100.0, 100.0) is DropReason.DUPLICATE
    assert admit_reason(guard, 7, 2, 100.0, 100.0) is DropReason.DUPLICATE
    assert guard.admit("d1", 7, 10, 101.0, 101.0) == 3
    assert guard.position("d1") == (7, 10)


def test_a_new_incarnation_restarts_numbering_and_old_ones_are_replays() -> None:
    guard = ReplayGuard(staleness_s=30)
    guard.admit("d1", 7, 50, 100.0, 100.0)
    assert guard.admit("d1", 9, 1, 101.0, 101.0) == 0
    assert admit_reason(guard, 7, 51, 101.0, 101.0) is DropReason.OLD_INCARNATION
    assert guard.admit("d1", 9, 2, 101.0, 101.0) == 0


def test_frames_outside_the_window_are_stale_either_way() -> None:
    guard = ReplayGuard(staleness_s=30)
    assert admit_reason(guard, 7, 1, 60.0, 100.0) is DropReason.STALE
    assert admit_reason(guard, 7, 1, 140.0, 100.0) is DropReason.STALE
    assert admit_reason(guard, 7, 1, float("nan"), 100.0) is DropReason.STALE


def test_a_sender_silent_past_the_window_is_forgotten() -> None:
    """A restart with a clock that went backwards is accepted once the old life is stale."""
    guard = ReplayGuard(staleness_s=30)
    guard.admit("d1", 900, 5, 100.0, 100.0)
    assert admit_reason(guard, 800, 1, 120.0, 120.0) is DropReason.OLD_INCARNATION
    assert guard.admit("d1", 800, 1, 131.0, 131.0) == 0
