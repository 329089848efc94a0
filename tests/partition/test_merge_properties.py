"""The knowledge-base merge under partitions: two sides diverge, each running its own auctions,
inspections and rejections, and then meet again in any order.

A random program drives five replicas split 3|2: every step happens on one replica and
reaches some (not necessarily all) of its own side's replicas, like broadcasts under loss.
After the heal the replicas exchange state in a random order, whole or bucket by bucket as
anti-entropy does, and must all end in one state — the one a single replica holding every
fact would have.
"""

from __future__ import annotations

import random
from dataclasses import dataclass, field

from hypothesis import given, settings
from hypothesis import strategies as st

from agent.kb.facts import (
    AssignmentFact,
    AuctionRecord,
    Facts,
    InspectionFact,
    MissionSpec,
    RejectionFact,
    Target,
)
from agent.kb.state import MissionState, WaypointState

WAYPOINTS = tuple(Target(id=f"w{i}", lat=37.0 + i * 1e-4, lon=-5.0) for i in range(12))
SPEC = MissionSpec.create("fleet", "partition", 1000.0, 20.0, WAYPOINTS)
MID = SPEC.mission_id
SIDES = (("1", "2", "3"), ("4", "5"))
DRONES = tuple(d for side in SIDES for d in side)
MAX_ATTEMPTS = 3


@dataclass
class Replica:
    drone_id: str
    state: MissionState = field(default_factory=lambda: MissionState(SPEC))
    made: list[Facts] = field(default_factory=list)


def side_of(drone_id: str) -> tuple[str, ...]:
    return next(side for side in SIDES if drone_id in side)


def auction(view: MissionState, rng: random.Random, members: tuple[str, ...], *,
            initiator: str, waypoints: list[str], reason: str) -> Facts:
    """An agreed auction as the coordinator records it: one epoch past what `view` knows."""
    epoch = view.max_epoch() + 1
    stamp = rng.randrange(1000)
    auction_id = f"{epoch}-{initiator}-{stamp}"
    seq: dict[str, int] = {}
    facts = []
    for w in waypoints:
        drone = rng.choice(members)
        seq[drone] = seq.get(drone, -1) + 1
        facts.append(AssignmentFact(w, drone, auction_id, epoch, initiator, stamp, seq[drone]))
    record = AuctionRecord(auction_id, epoch, initiator, reason, members, "d", stamp / 1000)
    return Facts(MID, assignments=tuple(facts), auctions=(record,))


def make(replica: Replica, facts: Facts) -> Facts:
    replica.state.merge(facts)
    replica.made.append(facts)
    return facts


def run_program(rng: random.Random, steps: int, optimistic: bool) -> list[Replica]:
    """Start together, split 3|2, diverge for `steps` events; return the replicas unhealed."""
    replicas = {d: Replica(d) for d in DRONES}
    start = auction(replicas["1"].state, rng, DRONES, initiator="1",
                    waypoints=[w.id for w in WAYPOINTS], reason="start")
    for r in replicas.values():
        r.state.merge(start)
    replicas["1"].made.append(start)
    for step in range(steps):
        actor = replicas[rng.choice(DRONES)]
        side = side_of(actor.drone_id)
        view = actor.state
        remaining = view.remaining(MAX_ATTEMPTS)
        kind = rng.choice(("auction", "inspect", "inspect", "inspect", "reject"))
        facts: Facts | None = None
        if kind == "auction" and remaining:
            # optimistic: the other side's work too; conservative (after its grace): the same
            # waypoints, but only some steps into the partition
            wanted = remaining if optimistic or step > steps // 2 else [
                w for w in remaining
                if (a := view.assignment(w)) is None or a.drone_id in side]
            if wanted:
                facts = auction(view, rng, side, initiator=rng.choice(side), waypoints=wanted,
                                reason="peer lost")
        elif kind == "inspect" and remaining:
            route = view.route_of(actor.drone_id, MAX_ATTEMPTS)
            w = route[0] if route and rng.random() < 0.8 else rng.choice(remaining)
            facts = Facts(MID, inspections=(InspectionFact(
                w, actor.drone_id, f"c-{actor.drone_id}-{step}", float(step)),))
        elif kind == "reject" and remaining:
            facts = Facts(MID, rejections=(RejectionFact(
                rng.choice(remaining), actor.drone_id, f"r-{actor.drone_id}-{step}",
                float(step), ("motion blur",)),))
        if facts is None:
            continue
        make(actor, facts)
        for peer in side:  # broadcast within the side, some copies lost
            if peer != actor.drone_id and rng.random() < 0.7:
                replicas[peer].state.merge(facts)
    return list(replicas.values())


def everything(replicas: list[Replica]) -> MissionState:
    """The state of one replica that heard every fact, in the order they were made."""
    state = MissionState(SPEC)
    for r in replicas:
        for facts in r.made:
            state.merge(facts)
    return state


def anti_entropy(receiver: MissionState, sender: MissionState) -> None:
    """What MissionSync does: compare bucket digests, fetch only the buckets that differ."""
    mine = receiver.bucket_digests()
    wanted = [b for b, d in sender.bucket_digests().items() if mine.get(b) != d]
    if wanted:
        receiver.merge(sender.facts(wanted))


def heal(replicas: list[Replica], rng: random.Random, by_bucket: bool) -> None:
    """Two rounds of one-way exchanges between every ordered pair, each in a random order
    (one would do: every replica hears every other at least once, and states only grow)."""
    states = [r.state for r in replicas]
    pairs = [(a, b) for a in states for b in states if a is not b]
    for _ in range(2):
        rng.shuffle(pairs)
        for a, b in pairs:
            if by_bucket:
                anti_entropy(a, b)
            else:
                a.merge(b.facts())


programs = st.tuples(st.randoms(use_true_random=False), st.integers(5, 40), st.booleans())


@settings(max_examples=120, deadline=None)
@given(programs, st.randoms(use_true_random=False), st.booleans())
def test_sides_merge_in_any_order_to_the_state_of_all_facts(
    program: tuple[random.Random, int, bool], order: random.Random, by_bucket: bool,
) -> None:
    replicas = run_program(*program)
    heal(replicas, order, by_bucket)
    reference = everything(replicas)
    assert {r.state.digest() for r in replicas} == {reference.digest()}


@settings(max_examples=120, deadline=None)
@given(programs, st.randoms(use_true_random=False))
def test_no_accepted_capture_is_undone_and_a_drone_thought_dead_keeps_its_work(
    program: tuple[random.Random, int, bool], order: random.Random,
) -> None:
    replicas = run_program(*program)
    inspected_before = {
        (w, r.drone_id) for r in replicas for w in r.state.waypoints
        if r.state.status(w, MAX_ATTEMPTS).state is WaypointState.INSPECTED
    }
    made = [f for r in replicas for facts in r.made for f in facts.inspections]
    heal(replicas, order, by_bucket=True)
    merged = replicas[0].state
    for w, _ in inspected_before:
        assert merged.status(w, MAX_ATTEMPTS).state is WaypointState.INSPECTED
    for fact in made:  # above all the other side's, made while this side thought it dead
        assert fact in merged.inspections(fact.waypoint_id)
        assert fact.drone_id in merged.status(fact.waypoint_id, MAX_ATTEMPTS).inspected_by
    assert all(not merged.retired(d) for d in DRONES)


@settings(max_examples=120, deadline=None)
@given(programs, st.randoms(use_true_random=False))
def test_the_highest_claim_of_either_side_owns_each_waypoint(
    program: tuple[random.Random, int, bool], order: random.Random,
) -> None:
    replicas = run_program(*program)
    claims: dict[str, list[AssignmentFact]] = {}
    for r in replicas:
        for facts in r.made:
            for a in facts.assignments:
                claims.setdefault(a.waypoint_id, []).append(a)
    heal(replicas, order, by_bucket=False)
    for w, made in claims.items():
        assert replicas[0].state.assignment(w) == max(made, key=AssignmentFact.version)


@settings(max_examples=80, deadline=None)
@given(programs, st.randoms(use_true_random=False))
def test_one_auction_over_the_merged_fleet_supersedes_both_sides_claims(
    program: tuple[random.Random, int, bool], rng: random.Random,
) -> None:
    replicas = run_program(*program)
    heal(replicas, rng, by_bucket=True)
    merged = replicas[0].state
    remaining = merged.remaining(MAX_ATTEMPTS)
    rejoin = auction(merged, rng, DRONES, initiator=rng.choice(DRONES), waypoints=remaining,
                     reason="peer joined")
    new = merged.merge(rejoin)
    assert set(new.assignments) == set(rejoin.assignments)
    for r in replicas[1:]:  # what the announcer broadcasts is enough for everyone
        r.state.merge(new)
        assert r.state.digest() == merged.digest()
    routes = [w for d in DRONES for w in merged.route_of(d, MAX_ATTEMPTS)]
    assert sorted(routes) == sorted(remaining)


@settings(max_examples=80, deadline=None)
@given(programs, st.randoms(use_true_random=False))
def test_what_a_merge_reports_new_rebuilds_the_merged_state(
    program: tuple[random.Random, int, bool], rng: random.Random,
) -> None:
    replicas = run_program(*program)
    a, b = replicas[0].state, replicas[-1].state  # one replica of each side
    copy_of_a = MissionState(SPEC)
    copy_of_a.merge(a.facts())
    new = a.merge(b.facts())
    copy_of_a.merge(new)
    assert copy_of_a.digest() == a.digest()
    assert a.merge(b.facts()).is_empty()
