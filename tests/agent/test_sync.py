"""Knowledge bases stay in step: published facts reach peers; after a partition, anti-entropy
brings every replica to the same digest."""

from __future__ import annotations

import asyncio
import time
from pathlib import Path

from agent.kb.facts import DroneFact, Facts, InspectionFact, MissionSpec, Target
from agent.kb.state import BUCKET_NAMES, MissionState
from agent.kb.store import KnowledgeBase
from agent.messages import MissionStart, StateDigest
from agent.sync import (
    REQUEST_BACKOFF_S,
    SPEC_BUCKET,
    MissionSync,
    buckets_to_ask,
    reply_facts,
    split_facts,
)
from swarmlink import InProcNetwork
from tests.support import eventually

SPEC = MissionSpec.create(
    "fleet", "t", 1.0, 20.0, tuple(Target(f"w{i}", 37.0, -5.0 + i * 1e-4) for i in range(400))
)


def inspection(i: int, drone: str = "1") -> InspectionFact:
    return InspectionFact(f"w{i}", drone, f"c{drone}-{i}", float(i), (("sharpness", 0.9),))


async def test_facts_and_missions_propagate_and_partitions_heal(tmp_path: Path) -> None:
    network = InProcNetwork()
    nodes = [network.node(d, lease_ms=200) for d in ("1", "2", "3")]
    kbs = [KnowledgeBase(tmp_path / f"kb{i}.sqlite") for i in range(3)]
    syncs = [
        MissionSync(n.client(), kb, digest_interval_s=0.1)
        for n, kb in zip(nodes, kbs, strict=True)
    ]
    operator = network.node("op", role="operator")
    for node in (*nodes, operator):
        await node.start()
    for sync in syncs:
        await sync.start()
    try:
        operator.client().forward(MissionStart, MissionStart(spec=SPEC))
        assert await eventually(lambda: all(kb.state.mission_id == SPEC.mission_id for kb in kbs))

        await syncs[0].publish(Facts(SPEC.mission_id, inspections=(inspection(1),)))
        assert await eventually(lambda: all(kb.state.inspections("w1") for kb in kbs))

        network.partition([{"1", "2"}, {"3"}])
        many = tuple(inspection(i) for i in range(2, 300))
        await syncs[0].publish(Facts(SPEC.mission_id, inspections=many))
        await syncs[2].publish(Facts(SPEC.mission_id, inspections=(inspection(350, "3"),)))
        assert await eventually(lambda: kbs[1].state.digest() == kbs[0].state.digest())
        assert kbs[2].state.digest() != kbs[0].state.digest()

        network.heal()
        assert await eventually(lambda: len({kb.state.digest() for kb in kbs}) == 1, 10)
        assert kbs[0].state.inspections("w350") and kbs[2].state.inspections("w299")
    finally:
        for sync in syncs:
            await sync.stop()
        for node in (*nodes, operator):
            await node.stop()
        for kb in kbs:
            kb.close()


def test_large_batches_are_split_without_losing_a_fact() -> None:
    facts = Facts(SPEC.mission_id, spec=SPEC, inspections=tuple(inspection(i) for i in range(400)))
    chunks = list(split_facts(facts, per_message=150))
    assert chunks[0].spec == SPEC
    assert [len(c.inspections) for c in chunks[1:]] == [150, 150, 100]
    assert {f for c in chunks for f in c.inspections} == set(facts.inspections)


def test_a_peer_of_the_same_mission_gets_a_differing_meta_bucket_without_the_spec() -> None:
    ours, theirs = MissionState(SPEC), MissionState(SPEC)
    ours.merge(Facts(SPEC.mission_id, drones=(DroneFact("2", 1),), inspections=(inspection(7),)))
    digest = StateDigest(SPEC.mission_id, SPEC.issued_at, theirs.digest(),
                         theirs.bucket_digests())
    wanted = buckets_to_ask(ours, digest)
    assert "meta" in wanted and SPEC_BUCKET not in wanted and len(wanted) == 2
    reply = reply_facts(theirs, wanted)
    assert reply.spec is None
    theirs.merge(Facts(SPEC.mission_id, drones=(DroneFact("3", 0),)))
    assert reply_facts(theirs, wanted).drones == (DroneFact("3", 0),)


def test_a_peer_without_the_mission_asks_for_the_spec_and_gets_it() -> None:
    lacking, holder = MissionState(), MissionState(SPEC)
    digest = StateDigest(SPEC.mission_id, SPEC.issued_at, holder.digest(),
                         holder.bucket_digests())
    wanted = buckets_to_ask(lacking, digest)
    assert SPEC_BUCKET in wanted and set(BUCKET_NAMES) <= set(wanted)
    lacking.merge(reply_facts(holder, wanted))
    assert lacking.digest() == holder.digest()
    # a drone of the release before asked for every bucket, without naming the spec
    assert reply_facts(holder, sorted(BUCKET_NAMES)).spec == SPEC


def test_a_peer_on_an_older_mission_is_not_asked() -> None:
    newer = MissionSpec.create("fleet", "t", 2.0, 20.0, SPEC.waypoints)
    old = MissionState(SPEC)
    digest = StateDigest(SPEC.mission_id, SPEC.issued_at, old.digest(), old.bucket_digests())
    assert buckets_to_ask(MissionState(newer), digest) == []


async def test_a_node_behind_asks_one_peer_a_second_however_many_differ(tmp_path: Path) -> None:
    network = InProcNetwork()
    behind = network.node("1", lease_ms=200)
    peers = [network.node(str(i), lease_ms=200) for i in range(2, 7)]
    kb = KnowledgeBase(tmp_path / "kb.sqlite")
    await kb.apply(Facts(SPEC.mission_id, spec=SPEC))
    sync = MissionSync(behind.client(), kb, digest_interval_s=10.0)
    ahead = MissionState(SPEC)
    ahead.merge(Facts(SPEC.mission_id, inspections=tuple(inspection(i) for i in range(50))))
    digest = StateDigest(SPEC.mission_id, SPEC.issued_at, ahead.digest(), ahead.bucket_digests())
    for node in (behind, *peers):
        await node.start()
    await sync.start()
    try:
        started = time.monotonic()
        while time.monotonic() - started < 2.0:  # five peers ahead, none answering
            for peer in peers:
                peer.client().forward(StateDigest, digest, ["1"])
            await asyncio.sleep(0.05)
        asked = behind.metrics.sent("mission.facts_request")
        assert 1 <= asked <= (time.monotonic() - started) / REQUEST_BACKOFF_S + 1
    finally:
        await sync.stop()
        for node in (behind, *peers):
            await node.stop()
        kb.close()
