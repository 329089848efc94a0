"""The knowledge-base join: any order of merging gives the same state, and nothing is undone."""

from __future__ import annotations

import msgspec
from hypothesis import given, settings
from hypothesis import strategies as st

from agent.kb.facts import (
    AssignmentFact,
    AuctionRecord,
    DroneFact,
    Facts,
    FailureFact,
    InspectionFact,
    MissionSpec,
    RejectionFact,
    Target,
)
from agent.kb.state import MissionState, WaypointState

WAYPOINTS = tuple(Target(id=f"w{i}", lat=37.0 + i * 1e-4, lon=-5.0) for i in range(8))
SPEC = MissionSpec.create("fleet", "test", 1000.0, 20.0, WAYPOINTS)
DRONES = ["1", "2", "3"]

wp_ids = st.sampled_from([w.id for w in WAYPOINTS])
drones = st.sampled_from(DRONES)
times = st.floats(0, 1e4, allow_nan=False)

assignments = st.builds(
    AssignmentFact, waypoint_id=wp_ids, drone_id=drones,
    auction_id=st.sampled_from(["a1", "a2", "a3"]), epoch=st.integers(0, 4),
    initiator=drones, stamp=st.integers(0, 2), seq=st.integers(0, 5), revision=st.integers(0, 1),
)
inspections = st.builds(
    InspectionFact, waypoint_id=wp_ids, drone_id=drones,
    capture_id=st.sampled_from(["c1", "c2", "c3", "c4"]), at=times,
    scores=st.just((("sharpness", 0.8),)),
)
rejections = st.builds(
    RejectionFact, waypoint_id=wp_ids, drone_id=drones,
    capture_id=st.sampled_from(["r1", "r2", "r3"]), at=times, reasons=st.just(("motion blur",)),
)
failures = st.builds(FailureFact, waypoint_id=wp_ids, drone_id=drones, at=times,
                     reason=st.just("attempts exhausted"))
auctions = st.builds(
    AuctionRecord, auction_id=st.sampled_from(["a1", "a2"]), epoch=st.integers(0, 4),
    initiator=drones, reason=st.just("start"), participants=st.just(("1", "2")),
    digest=st.just("d"), at=times,
)
drone_facts = st.builds(DroneFact, drone_id=drones, incarnation=st.integers(0, 2),
                        retired=st.sampled_from(["", "low battery"]))


@st.composite
def fact_batches(draw: st.DrawFn) -> Facts:
    return Facts(
        mission_id=SPEC.mission_id,
        spec=draw(st.sampled_from([SPEC, None])),
        assignments=tuple(draw(st.lists(assignments, max_size=6))),
        inspections=tuple(draw(st.lists(inspections, max_size=3))),
        rejections=tuple(draw(st.lists(rejections, max_size=3))),
        failures=tuple(draw(st.lists(failures, max_size=1))),
        auctions=tuple(draw(st.lists(auctions, max_size=2))),
        drones=tuple(draw(st.lists(drone_facts, max_size=3))),
    )


def state_of(*batches: Facts) -> MissionState:
    state = MissionState(SPEC)
    for batch in batches:
        state.merge(batch)
    return state


@settings(max_examples=150, deadline=None)
@given(fact_batches(), fact_batches())
def test_merge_is_commutative(a: Facts, b: Facts) -> None:
    assert state_of(a, b).digest() == state_of(b, a).digest()


@settings(max_examples=150, deadline=None)
@given(fact_batches(), fact_batches(), fact_batches())
def test_merge_is_associative_across_replicas(a: Facts, b: Facts, c: Facts) -> None:
    left = state_of(a, b)
    left.merge(state_of(c).facts())
    right = state_of(a)
    right.merge(state_of(b, c).facts())
    assert left.digest() == right.digest()


@settings(max_examples=100, deadline=None)
@given(fact_batches())
def test_merge_is_idempotent_and_reports_nothing_new_the_second_time(a: Facts) -> None:
    state = state_of(a)
    before = state.digest()
    again = state.merge(a)
    assert state.digest() == before
    assert again.is_empty()


@settings(max_examples=100, deadline=None)
@given(fact_batches(), fact_batches())
def test_an_accepted_capture_is_never_undone(a: Facts, b: Facts) -> None:
    state = state_of(a)
    inspected = {w.id for w in WAYPOINTS if state.status(w.id, 3).state is WaypointState.INSPECTED}
    state.merge(b)
    for waypoint_id in inspected:
        assert state.status(waypoint_id, 3).state is WaypointState.INSPECTED


@settings(max_examples=100, deadline=None)
@given(st.lists(fact_batches(), min_size=1, max_size=4))
def test_digests_kept_between_merges_are_those_of_the_state_built_at_once(
        batches: list[Facts]) -> None:
    state = MissionState(SPEC)
    for batch in batches:
        state.bucket_digests()  # read between merges: only what a merge touched is redone
        state.merge(batch)
    fresh = state_of(*batches)
    assert state.bucket_digests() == fresh.bucket_digests()
    assert state.digest() == fresh.digest()
    everything = state.facts([str(i) for i in range(16)] + ["meta"])
    assert msgspec.msgpack.encode(everything) == msgspec.msgpack.encode(state.facts())


@settings(max_examples=100, deadline=None)
@given(fact_batches())
def test_merge_returns_exactly_the_new_facts(a: Facts) -> None:
    state = MissionState(SPEC)
    new = state.merge(a)
    replica = MissionState(SPEC)
    replica.merge(new)
    assert replica.digest() == state.digest()


def test_highest_auction_version_owns_the_waypoint() -> None:
    old = AssignmentFact("w0", "1", "a1", epoch=1, initiator="10", stamp=0, seq=0)
    newer = AssignmentFact("w0", "2", "a2", epoch=2, initiator="10", stamp=0, seq=4)
    lower = AssignmentFact("w0", "3", "a3", epoch=2, initiator="2", stamp=0, seq=0)
    for order in ([old, newer, lower], [lower, old, newer]):
        state = state_of(Facts(SPEC.mission_id, assignments=tuple(order)))
        current = state.assignment("w0")
        assert current is not None and current.drone_id == "3"


def test_rejections_up_to_the_limit_fail_the_waypoint() -> None:
    rejects = tuple(
        RejectionFact("w1", "1", f"c{i}", at=float(i), reasons=("glare",)) for i in range(3)
    )
    state = state_of(Facts(SPEC.mission_id, rejections=rejects[:2]))
    assert state.status("w1", max_attempts=3).state is WaypointState.UNASSIGNED
    state.merge(Facts(SPEC.mission_id, rejections=rejects[2:]))
    status = state.status("w1", max_attempts=3)
    assert status.state is WaypointState.FAILED and status.reasons == ("glare",)
    assert "w1" not in state.remaining(max_attempts=3)


def test_a_newer_mission_supersedes_the_old_one_whole() -> None:
    state = state_of(Facts(SPEC.mission_id, inspections=(InspectionFact("w0", "1", "c", 1.0),)))
    newer = MissionSpec.create("fleet", "again", 2000.0, 20.0, WAYPOINTS[:2])
    state.merge(Facts(newer.mission_id, spec=newer))
    assert state.mission_id == newer.mission_id
    assert state.remaining(3) == ["w0", "w1"]
    stale = state.merge(Facts(SPEC.mission_id, spec=SPEC))
    assert stale.is_empty() and state.mission_id == newer.mission_id


def test_route_follows_auction_order_and_skips_done_work() -> None:
    facts = Facts(
        SPEC.mission_id,
        assignments=(
            AssignmentFact("w3", "1", "a1", 1, "1", 0, seq=1),
            AssignmentFact("w2", "1", "a1", 1, "1", 0, seq=0),
            AssignmentFact("w5", "1", "a2", 2, "2", 0, seq=0),
            AssignmentFact("w4", "2", "a1", 1, "1", 0, seq=2),
        ),
        inspections=(InspectionFact("w2", "1", "c1", 5.0),),
    )
    assert state_of(facts).route_of("1", max_attempts=3) == ["w3", "w5"]


def test_retirement_applies_to_the_latest_incarnation_only() -> None:
    state = state_of(Facts(SPEC.mission_id, drones=(DroneFact("2", 0, "low battery"),)))
    assert state.retired("2") == "low battery"
    state.merge(Facts(SPEC.mission_id, drones=(DroneFact("2", 1),)))
    assert state.retired("2") == ""


def test_spec_with_a_forged_id_is_rejected() -> None:
    forged = MissionSpec("deadbeef", "fleet", "x", 1.0, 20.0, WAYPOINTS)
    try:
        Facts("deadbeef", spec=forged).check()
    except ValueError as exc:
        assert "mission_id" in str(exc)
    else:
        raise AssertionError("forged spec accepted")
