"""Coverage facts in the knowledge-base join: flights' coverage merges in any order to the same
state, a flight's highest restatement is its word, covered cells are never undone, a pass is
inspected exactly when every cell is covered, what is left of it is the stretch between its
first and last uncovered cells, and the store keeps one row per flight."""

from __future__ import annotations

from pathlib import Path

from hypothesis import given, settings
from hypothesis import strategies as st

from agent.coverage import from_ranges, to_ranges
from agent.kb.facts import CoverageFact, Facts, RejectionFact
from agent.kb.state import MissionState, WaypointState
from agent.kb.store import KnowledgeBase
from tests.agent.plans import coverage_mission, small_plan

SPEC = coverage_mission(small_plan(rows=3))
PASSES = SPEC.passes
IDS = sorted(PASSES)
CELLS = PASSES[IDS[0]].captures

cells = st.sets(st.integers(0, CELLS - 1), max_size=CELLS).map(to_ranges)
coverage_facts = st.builds(
    CoverageFact, waypoint_id=st.sampled_from(IDS), drone_id=st.sampled_from(["1", "2"]),
    flight=st.sampled_from(["f1", "f2"]), seq=st.integers(1, 4), at=st.just(1.0),
    cells=cells, shots=cells,
)
batches = st.lists(coverage_facts, max_size=6).map(
    lambda facts: Facts(SPEC.mission_id, coverage=tuple(facts)))


def state_of(*batches: Facts) -> MissionState:
    state = MissionState(SPEC)
    for batch in batches:
        state.merge(batch)
    return state


@settings(max_examples=150, deadline=None)
@given(batches, batches, batches)
def test_coverage_merges_in_any_order_to_one_state(a: Facts, b: Facts, c: Facts) -> None:
    assert state_of(a, b, c).digest() == state_of(c, a, b).digest() == state_of(b, c, a).digest()
    assert state_of(a, a).digest() == state_of(a).digest()
    replica = MissionState(SPEC)
    replica.merge(MissionState(SPEC).merge(a))
    assert replica.digest() == state_of(a).digest()


@settings(max_examples=100, deadline=None)
@given(st.lists(batches, min_size=1, max_size=4))
def test_bucket_digests_kept_between_coverage_merges_are_recomputed_where_touched(
        steps: list[Facts]) -> None:
    state = MissionState(SPEC)
    for batch in steps:
        state.bucket_digests()
        state.merge(batch)
    assert state.bucket_digests() == state_of(*steps).bucket_digests()


@settings(max_examples=150, deadline=None)
@given(batches)
def test_the_stretch_left_runs_from_the_first_to_the_last_uncovered_cell(a: Facts) -> None:
    state = state_of(a)
    for pass_id in IDS:
        current: dict[tuple[str, str], CoverageFact] = {}
        for fact in a.covered:
            if fact.waypoint_id == pass_id:
                key = (fact.drone_id, fact.flight)
                if key not in current or current[key].version() < fact.version():
                    current[key] = fact
        covered = set().union(*(from_ranges(f.cells) for f in current.values()))
        missing = sorted(set(range(CELLS)) - covered)
        assert state.covered_cells(pass_id) == frozenset(covered)
        assert state.remaining_stretch(pass_id) == ((missing[0], missing[-1]) if missing
                                                    else None)
        inspected = state.status(pass_id, 3).state is WaypointState.INSPECTED
        assert inspected == (not missing)


def test_a_flight_restating_its_coverage_keeps_its_highest_word() -> None:
    pass_id = IDS[0]
    first = CoverageFact(pass_id, "1", "f1", 1, 1.0, cells=((0, 3),))
    later = CoverageFact(pass_id, "1", "f1", 2, 2.0, cells=((0, 7),))
    for order in ((first, later), (later, first)):
        state = state_of(Facts(SPEC.mission_id, coverage=order))
        assert state.coverage(pass_id) == (later,)
        assert state.remaining_stretch(pass_id) == (8, CELLS - 1)


def test_flights_of_two_drones_together_cover_a_pass() -> None:
    pass_id = IDS[0]
    state = state_of(Facts(SPEC.mission_id, coverage=(
        CoverageFact(pass_id, "1", "f1", 1, 1.0, cells=((0, 5),)),
        CoverageFact(pass_id, "2", "f7", 3, 2.0, cells=((6, CELLS - 1),)))))
    status = state.status(pass_id, 3)
    assert status.state is WaypointState.INSPECTED and status.inspected_by == ("1", "2")
    assert (status.cells, status.cells_covered) == (CELLS, CELLS)
    assert pass_id not in state.remaining(3)


def test_a_pass_whose_attempts_all_failed_is_reported_failed_with_where() -> None:
    pass_id = IDS[0]
    gaps = tuple(RejectionFact(pass_id, d, f"{d}-flight", 1.0,
                               ("motion blur", f"cells 4-6 of {pass_id} not covered"))
                 for d in ("1", "2", "3"))
    state = state_of(Facts(SPEC.mission_id, rejections=gaps, coverage=(
        CoverageFact(pass_id, "1", "f", 1, 1.0, cells=((0, 3), (7, CELLS - 1))),)))
    status = state.status(pass_id, 3)
    assert status.state is WaypointState.FAILED
    assert f"cells 4-6 of {pass_id} not covered" in status.reasons


async def test_the_store_keeps_one_row_per_flight_and_reloads_it(tmp_path: Path) -> None:
    pass_id = IDS[0]
    kb = KnowledgeBase(tmp_path / "kb.sqlite")
    await kb.apply(Facts(SPEC.mission_id, spec=SPEC))
    for seq in range(1, 6):
        await kb.apply(Facts(SPEC.mission_id, coverage=(
            CoverageFact(pass_id, "1", "f1", seq, float(seq), cells=((0, seq),)),)))
    digest = kb.state.digest()
    rows = kb._db.execute("SELECT COUNT(*) FROM facts WHERE kind = 'coverage'").fetchone()[0]
    kb.close()
    assert rows == 1
    reopened = KnowledgeBase(tmp_path / "kb.sqlite")
    try:
        assert reopened.state.digest() == digest
        assert reopened.state.remaining_stretch(pass_id) == (6, CELLS - 1)
    finally:
        reopened.close()
