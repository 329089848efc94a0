"""The durable knowledge base survives a restart with every committed fact."""

from __future__ import annotations

import sqlite3
from pathlib import Path

from agent.kb.facts import AssignmentFact, Facts, InspectionFact, MissionSpec, Target
from agent.kb.store import KnowledgeBase

SPEC = MissionSpec.create(
    "fleet", "t", 1.0, 20.0, tuple(Target(f"w{i}", 37.0, -5.0 + i * 1e-4) for i in range(3))
)


async def test_committed_facts_survive_a_reopen(tmp_path: Path) -> None:
    kb = KnowledgeBase(tmp_path / "kb.sqlite")
    await kb.apply(Facts(SPEC.mission_id, spec=SPEC))
    new = await kb.apply(Facts(
        SPEC.mission_id,
        assignments=(AssignmentFact("w0", "1", "a1", 1, "1", 0, 0),
                     AssignmentFact("w1", "1", "a1", 1, "1", 0, 1)),
        inspections=(InspectionFact("w0", "1", "cap-1", 10.0, (("sharpness", 0.9),)),),
    ))
    assert len(new.assignments) == 2 and len(new.inspections) == 1
    moved = AssignmentFact("w1", "2", "a2", 2, "2", 0, 0)
    await kb.apply(Facts(SPEC.mission_id, assignments=(moved,)))
    digest = kb.state.digest()
    await kb.set_local("incarnation", b"3")
    kb.close()

    reopened = KnowledgeBase(tmp_path / "kb.sqlite")
    assert reopened.state.digest() == digest
    assert reopened.state.route_of("2", 3) == ["w1"]
    assert await reopened.get_local("incarnation") == b"3"
    reopened.close()


async def test_a_new_mission_replaces_the_stored_one(tmp_path: Path) -> None:
    kb = KnowledgeBase(tmp_path / "kb.sqlite")
    await kb.apply(Facts(SPEC.mission_id, spec=SPEC,
                         inspections=(InspectionFact("w0", "1", "c", 1.0),)))
    newer = MissionSpec.create("fleet", "t2", 2.0, 20.0, SPEC.waypoints)
    await kb.apply(Facts(newer.mission_id, spec=newer))
    kb.close()
    reopened = KnowledgeBase(tmp_path / "kb.sqlite")
    assert reopened.state.mission_id == newer.mission_id
    assert reopened.state.remaining(3) == ["w0", "w1", "w2"]
    reopened.close()


async def test_an_unreadable_row_is_logged_and_skipped(tmp_path: Path) -> None:
    path = tmp_path / "kb.sqlite"
    kb = KnowledgeBase(path)
    await kb.apply(Facts(SPEC.mission_id, spec=SPEC,
                         inspections=(InspectionFact("w0", "1", "c", 1.0),)))
    kb.close()
    with sqlite3.connect(path) as db:
        db.execute("INSERT INTO facts VALUES ('inspections', 'junk', x'c1ffee')")
    reopened = KnowledgeBase(path)
    assert reopened.state.status("w0", 3).inspected_by == ("1",)
    reopened.close()
