"""Fuzzed frames and envelopes never crash a node and are never delivered unless valid."""

from __future__ import annotations

import asyncio
import json
import random
import time
from pathlib import Path
from typing import Any

import msgspec
import pytest
import zenoh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from swarmlink import SwarmLinkConfig
from swarmlink.core import NodeCore
from swarmlink.envelope import FORMAT, Envelope
from swarmlink.heartbeat import Heartbeat
from tests.support import ProcessGroup, free_port
from tests.swarmlink.fleet import SECRET, ZenohFleet
from tests.swarmlink.msgs import Bid, Burst, Note

TYPES = ["test.note", "test.bid", "test.burst", "test.none", ""]
ids = st.sampled_from(["d1", "d2", "rx", "", "a/b", "x" * 70, "é"])
scalars = st.one_of(
    st.none(), st.booleans(), st.integers(min_value=-(2**63), max_value=2**64 - 1),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=20), st.binary(max_size=40),
)
loose = st.recursive(scalars, lambda inner: st.lists(inner, max_size=4), max_leaves=12)
payloads = st.one_of(
    st.binary(max_size=200),
    st.builds(msgspec.msgpack.encode, st.dictionaries(st.sampled_from(
        ["text", "auction", "cost", "index", "total", "x"]), loose, max_size=4)),
)
envelope_fields = st.tuples(
    st.sampled_from([FORMAT, FORMAT, 0, 2, -1]), st.sampled_from(["testfleet", "other", ""]),
    ids, st.integers(min_value=-1, max_value=2**64 - 1),
    st.integers(min_value=-1, max_value=2**64 - 1),
    st.one_of(st.just(None), st.floats()), st.one_of(st.none(), st.lists(ids, max_size=3)),
    st.sampled_from(TYPES), st.integers(min_value=-1, max_value=3), payloads,
)


def make_core() -> tuple[NodeCore, list[Any]]:
    config = SwarmLinkConfig(drone_id="rx", fleet_id="testfleet", fleet_secret=SECRET.encode())
    core = NodeCore(config, lambda _frame: None)
    delivered: list[Any] = []
    for msg_type in (Note, Bid, Burst):
        core.register(msg_type, lambda m, s: delivered.append((s, m)))
    core.start()
    return core, delivered


def outcomes(core: NodeCore) -> int:
    metrics = core.metrics
    return metrics.delivered() + metrics.dropped() + metrics.not_addressed


@settings(max_examples=300, deadline=None)
@given(frames=st.lists(st.binary(max_size=300), max_size=5))
def test_random_bytes_are_dropped_and_counted(frames: list[bytes]) -> None:
    core, delivered = make_core()
    for frame in frames:
        core.receive_frame(frame, "d1")
    assert delivered == [] and outcomes(core) == len(frames)


@settings(max_examples=400, deadline=None)
@given(fields=st.lists(envelope_fields, min_size=1, max_size=4))
def test_authentic_envelopes_with_arbitrary_fields_never_crash(
    fields: list[tuple[Any, ...]],
) -> None:
    core, delivered = make_core()
    now = time.time()
    for raw in fields:
        values = list(raw)
        if values[5] is None:
            values[5] = now
        body = msgspec.msgpack.encode(values)
        core.receive_frame(body + _tag(core, body), str(values[2]))
    assert outcomes(core) == len(fields)
    for sender, msg in delivered:  # whatever got through is a valid, checked message
        assert sender in {"d1", "d2"}
        msg.check()


def _tag(core: NodeCore, body: bytes) -> bytes:
    import hashlib
    import hmac

    return hmac.digest(core.codec._key, body, hashlib.sha256)


@settings(max_examples=200, deadline=None)
@given(
    payload=payloads, cut=st.integers(min_value=0, max_value=400),
    flip=st.integers(min_value=0, max_value=400), extra=st.binary(max_size=8),
)
def test_mutated_valid_frames_are_never_delivered(
    payload: bytes, cut: int, flip: int, extra: bytes
) -> None:
    core, delivered = make_core()
    env = Envelope(FORMAT, "testfleet", "d1", 1, 1, time.time(), None, "test.note", 1, payload)
    frame = bytearray(core.codec.seal(env))
    frame[flip % len(frame)] ^= 0x80
    mutated = bytes(frame[: max(1, len(frame) - cut % 40)]) + extra
    core.receive_frame(mutated, "d1")
    assert delivered == [] and outcomes(core) == 1


@pytest.mark.slow
async def test_fuzzed_frames_over_zenoh_never_crash_a_node_process(
    procs: ProcessGroup, tmp_path: Path
) -> None:
    fleet = ZenohFleet(procs, tmp_path)
    try:
        await fleet.add("d1")
        await fleet.add("d2")
        await fleet.until_peers("d1", {"d2"})
        conf = zenoh.Config()
        conf.insert_json5("mode", '"peer"')
        conf.insert_json5("scouting/multicast/enabled", "false")
        conf.insert_json5("listen/endpoints", json.dumps([f"tcp/127.0.0.1:{free_port()}"]))
        conf.insert_json5("connect/endpoints", json.dumps([fleet._endpoint("d1")]))
        session: Any = zenoh.open(conf)
        sent = [0]
        try:
            await asyncio.sleep(0.5)

            @settings(max_examples=150, deadline=None,
                      suppress_health_check=[HealthCheck.too_slow])
            @given(frames=st.lists(st.binary(max_size=300), min_size=1, max_size=4),
                   sender=ids.filter(lambda s: s != "" and "/" not in s and len(s) < 60))
            def blast(frames: list[bytes], sender: str) -> None:
                for frame in frames:
                    session.put(f"pvswarm/testfleet/msg/{sender}", frame,
                                congestion_control=zenoh.CongestionControl.BLOCK)
                    sent[0] += 1

            await asyncio.to_thread(blast)
        finally:
            session.close()
        summary = await fleet.until(
            "d1", lambda s: sum(sum(t["dropped"].values())
                                for t in s["metrics"]["types"].values()) >= sent[0])
        assert summary["notes"] == []
        await fleet.note("d2", "still alive")
        await fleet.until("d1", lambda s: s["notes"] == [["d2", "still alive"]])
    finally:
        await fleet.close()


SEEDED_FRAMES = 5000
SEEDED_TOKENS = 2000


def _sealed(core: NodeCore, sender: str, seq: int, type_name: str, payload: bytes, *,
            to: tuple[str, ...] | None = None, incarnation: int = 7) -> bytes:
    return core.codec.seal(Envelope(FORMAT, "testfleet", sender, incarnation, seq, time.time(),
                                    to, type_name, 1, payload))


def _mutated(rng: random.Random, frame: bytes) -> bytes:
    out = bytearray(frame)
    for _ in range(rng.randint(1, 3)):
        at = rng.randrange(len(out) + 1)
        roll = rng.random()
        if roll < 0.5 and at < len(out):
            out[at] ^= 1 << rng.randrange(8)
        elif roll < 0.7:
            del out[at:]
        else:
            out[at:at] = rng.randbytes(rng.randint(1, 12))
    return bytes(out)


def _beat_payload(rng: random.Random) -> bytes:
    heard: object = {"rx": 1} if rng.random() < 0.5 else {
        rng.choice(["rx", "d1", "", "x" * 80]): rng.choice([1, -1, 2**64 - 1, "1", None])
        for _ in range(rng.randint(0, 3))}
    fields = [rng.choice([True, False, 1, None]), rng.choice([0, 5, -1, 2**63]),
              rng.choice([1000, 99, 600_001, "1000"]), rng.choice([250, 0, 1.5]), heard]
    if rng.random() < 0.3:
        fields = fields[: rng.randrange(len(fields))]
    return msgspec.msgpack.encode(fields)


def test_thousands_of_seeded_frames_heartbeats_and_tokens_never_crash_or_forge_a_peer() -> None:
    """A seeded mutator over authentic frames (messages and heartbeats), re-sealed envelopes
    with fuzzed heartbeat payloads, replays, and liveliness keys; nothing escapes as an
    internal error and no one but the authentic, verified sender becomes a peer."""
    rng = random.Random(16)
    config = SwarmLinkConfig(drone_id="rx", fleet_id="testfleet", fleet_secret=SECRET.encode(),
                             incarnation=1)
    core = NodeCore(config, lambda _frame: None)
    core.register(Note, lambda m, s: None)
    core.start()
    beat = msgspec.msgpack.encode(Heartbeat(member=True, seq=0, lease_ms=1000,
                                            interval_ms=250, heard={"rx": 1}))
    seeds = [_sealed(core, "d1", 1, Heartbeat.TYPE, beat),
             _sealed(core, "d1", 1, "test.note", msgspec.msgpack.encode(Note(text="hi"))),
             _sealed(core, "d2", 1, "test.note", b"\x81\xa4text\xa2hi", to=("rx",))]
    seq = 1
    for n in range(SEEDED_FRAMES):
        roll = rng.random()
        if roll < 0.4:
            frame = _mutated(rng, rng.choice(seeds))
        elif roll < 0.7:
            seq += 1
            frame = _sealed(core, rng.choice(["d1", "d3"]), seq, Heartbeat.TYPE,
                            _beat_payload(rng), incarnation=rng.choice([7, 7, 8]))
        elif roll < 0.85:
            frame = rng.choice(seeds)  # a replay
        else:
            frame = rng.randbytes(rng.randint(0, 120))
        core.receive_frame(frame, rng.choice(["d1", "d2", "d3", None]) if n % 7 else "")
    tag = core.codec.token_tag("d9", 5)
    for _ in range(SEEDED_TOKENS):
        key = rng.choice([f"pvswarm/testfleet/alive/d9/5/{tag}",
                          f"pvswarm/testfleet/alive/d1/7/{core.codec.token_tag('d1', 7)}",
                          f"pvswarm/testfleet/alive/d4/{rng.randrange(10**20)}/{'ab' * 16}",
                          "pvswarm/testfleet/alive/" + rng.randbytes(20).hex(),
                          "pvswarm/testfleet/alive/" + "x/" * rng.randint(0, 5)])
        core.token_changed(rng.random() < 0.5, key)
    metrics = core.metrics
    assert metrics.dropped("internal_error") == 0
    assert metrics.delivered() + metrics.dropped() + metrics.not_addressed + (
        metrics.heartbeats.delivered) == SEEDED_FRAMES
    assert core.peers <= {"d1", "d3"}  # the two authentic senders (the fuzzer holds the key)
    assert "d9" not in core.peers and "d4" not in core.peers  # tokens alone make no peer
