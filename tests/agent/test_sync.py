"""Knowledge bases stay in step: published facts reach peers; after a partition, anti-entropy
brings every replica to the same digest."""

from __future__ import annotations

from pathlib import Path

from agent.kb.facts import Facts, InspectionFact, MissionSpec, Target
from agent.kb.store import KnowledgeBase
from agent.messages import MissionStart
from agent.sync import MissionSync, split_facts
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
