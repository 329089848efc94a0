"""Point missions are the same bytes as before passes existed: the mission id, the facts on the
wire, the digests peers compare and the SQLite rows of an old knowledge base. The golden
values were produced by the code before coverage missions were added."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import msgspec
import pytest

from agent.kb.facts import (
    AssignmentFact,
    CoverageFact,
    DroneFact,
    Facts,
    InspectionFact,
    MissionSpec,
    RejectionFact,
    Target,
)
from agent.kb.state import MissionState
from agent.kb.store import SCHEMA, KnowledgeBase
from agent.messages import MissionStart
from tests.agent.plans import coverage_mission, small_plan

WAYPOINTS = tuple(Target(f"w{i}", 37.0 + i * 1e-4, -5.0, 20.0 if i == 0 else None,
                         "r1" if i < 2 else "") for i in range(3))
SPEC = MissionSpec.create("fleet", "golden", 1000.0, 20.0, WAYPOINTS)
FACTS = Facts(SPEC.mission_id,
              assignments=(AssignmentFact("w0", "1", "1/1/0", 1, "1", 0, 0),),
              inspections=(InspectionFact("w0", "1", "c1", 10.0, (("sharpness", 0.9),)),),
              rejections=(RejectionFact("w1", "2", "c2", 11.0, ("motion blur",)),),
              drones=(DroneFact("1", 0),))
GOLDEN_MISSION_ID = "ee11a0fe679831cc"
GOLDEN_DIGEST = "cf667c8fe3390ec7074fdb85e7c3aead"
GOLDEN_FACTS = (
    "88aa6d697373696f6e5f6964b065653131613066653637393833316363a473706563c0ab61737369676e6d"
    "656e74739188ab776179706f696e745f6964a27730a864726f6e655f6964a131aa61756374696f6e5f6964"
    "a5312f312f30a565706f636801a9696e69746961746f72a131a57374616d7000a373657100a87265766973"
    "696f6e00ab696e7370656374696f6e739185ab776179706f696e745f6964a27730a864726f6e655f6964a1"
    "31aa636170747572655f6964a26331a26174cb4024000000000000a673636f7265739192a973686172706e"
    "657373cb3feccccccccccccdaa72656a656374696f6e739185ab776179706f696e745f6964a27731a86472"
    "6f6e655f6964a132aa636170747572655f6964a26332a26174cb4026000000000000a7726561736f6e7391"
    "ab6d6f74696f6e20626c7572a86661696c7572657390a861756374696f6e7390a664726f6e65739183a864"
    "726f6e655f6964a131ab696e6361726e6174696f6e00a772657469726564a0")
GOLDEN_INSPECTION_ROW = (
    "85ab776179706f696e745f6964a27730a864726f6e655f6964a131aa636170747572655f6964a26331a261"
    "74cb4024000000000000a673636f7265739192a973686172706e657373cb3feccccccccccccd")


def test_a_point_mission_keeps_its_id_wire_bytes_and_digest() -> None:
    assert SPEC.mission_id == GOLDEN_MISSION_ID
    SPEC.check()
    assert msgspec.msgpack.encode(FACTS).hex() == GOLDEN_FACTS
    state = MissionState(SPEC)
    state.merge(FACTS)
    assert state.digest() == GOLDEN_DIGEST
    assert msgspec.msgpack.decode(bytes.fromhex(GOLDEN_FACTS), type=Facts) == FACTS


def test_an_old_knowledge_base_loads(tmp_path: Path) -> None:
    path = tmp_path / "kb.sqlite"
    with sqlite3.connect(path) as db:
        db.executescript(SCHEMA)
        db.execute("INSERT INTO mission VALUES (0, ?)",
                   (msgspec.msgpack.encode(Facts(SPEC.mission_id, spec=SPEC)),))
        db.execute("INSERT INTO facts VALUES ('inspections', 'k', ?)",
                   (bytes.fromhex(GOLDEN_INSPECTION_ROW),))
    kb = KnowledgeBase(path)
    try:
        assert kb.state.mission_id == GOLDEN_MISSION_ID
        assert kb.state.status("w0", 3).inspected_by == ("1",)
        assert kb.state.remaining(3) == ["w1", "w2"]
    finally:
        kb.close()


class PassesUnknown(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """Facts as a drone that predates passes declares them."""

    mission_id: str
    spec: object = None
    assignments: tuple[object, ...] = ()
    inspections: tuple[object, ...] = ()
    rejections: tuple[object, ...] = ()
    failures: tuple[object, ...] = ()
    auctions: tuple[object, ...] = ()
    drones: tuple[object, ...] = ()


def test_a_drone_that_predates_passes_reads_point_facts_but_not_coverage() -> None:
    msgspec.msgpack.decode(msgspec.msgpack.encode(FACTS), type=PassesUnknown)
    covered = Facts(SPEC.mission_id, coverage=(CoverageFact("w0", "1", "f", 1, 1.0),))
    with pytest.raises(msgspec.ValidationError, match="coverage"):
        msgspec.msgpack.decode(msgspec.msgpack.encode(covered), type=PassesUnknown)


def test_a_coverage_mission_names_its_passes_in_its_id() -> None:
    plan = small_plan()
    spec = coverage_mission(plan)
    spec.check()
    assert set(spec.passes) == {p.id for p in plan.passes}
    other = MissionSpec.create("fleet", spec.name, spec.issued_at, spec.altitude_m,
                               spec.waypoints)
    assert other.mission_id != spec.mission_id  # the passes are part of what it names
    again = msgspec.msgpack.decode(msgspec.msgpack.encode(MissionStart(spec=spec)),
                                   type=MissionStart)
    again.check()
    assert again.spec == spec


def test_passes_a_drone_should_not_fly_are_refused() -> None:
    spec = coverage_mission(small_plan())
    assert not isinstance(spec.coverage, msgspec.UnsetType)
    first = spec.coverage.passes[0]
    bent = msgspec.structs.replace(first, captures=first.captures + 3)
    broken = msgspec.structs.replace(spec.coverage, passes=(bent, *spec.coverage.passes[1:]))
    forged = MissionSpec.create(spec.fleet_id, spec.name, spec.issued_at, spec.altitude_m,
                                spec.waypoints, coverage=broken)
    with pytest.raises(ValueError, match=r"ends are .* apart"):
        forged.check()
    stray = msgspec.structs.replace(first, id="nowhere")
    lost = MissionSpec.create(spec.fleet_id, spec.name, spec.issued_at, spec.altitude_m,
                              spec.waypoints, coverage=msgspec.structs.replace(
                                  spec.coverage, passes=(stray,)))
    with pytest.raises(ValueError, match="not one of the mission's waypoints"):
        lost.check()
