"""The mission policy (agent/policy.py), pure: unit cases for each rule, and a model of a whole
fleet driven through random losses, retirements, rejections, inspections, partitions and
joins, checking after every step that no remaining work is owned by nobody while a live drone
of its group can take it, none is owned twice within a group, and stranded work is reported
exactly when no live drone of the group can take it."""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

from hypothesis import given, settings
from hypothesis import strategies as st

from agent import policy
from agent.kb.facts import (
    DroneFact,
    Facts,
    InspectionFact,
    MissionSpec,
    RejectionFact,
    Target,
    agreed_facts,
)
from agent.kb.state import MissionState
from agent.messages import DroneStatus
from agent.policy import FleetSnapshot, PolicySettings, Trigger
from auction.model import Assignment, AuctionId, Participant, sort_drones
from auction.scope import ReauctionPlan

TARGETS = tuple(Target(f"w{i}", 37.44 + i * 1e-4, -5.99) for i in range(10))
SPEC = MissionSpec.create("fleet", "policy", 1.0, 20.0, TARGETS)
GRACE_S = 6.0


def me_at(drone: str) -> Participant:
    return Participant(drone, 37.4399, -5.9901)


def state_with(*batches: Facts) -> MissionState:
    state = MissionState()
    state.merge(Facts(SPEC.mission_id, spec=SPEC))
    for batch in batches:
        state.merge(batch)
    return state


def joined(*drones: str) -> Facts:
    return Facts(SPEC.mission_id, drones=tuple(DroneFact(d, 0) for d in drones))


def allocate(plan: ReauctionPlan, epoch: int, initiator: str) -> Assignment:
    """A stand-in for the auction: the plan's work dealt round-robin to its participants."""
    ids = [p.id for p in plan.participants]
    routes: dict[str, list[str]] = {d: [] for d in ids}
    for i, w in enumerate(plan.waypoints):
        routes[ids[i % len(ids)]].append(w.id)
    return Assignment(AuctionId(epoch, initiator, epoch), {d: tuple(r) for d, r in routes.items()},
                      (), tuple(ids), (), f"digest-{epoch}", 1, "test")


def settings_for(drone: str, partition_policy: str = "conservative",
                 on_stranded: str = "wait") -> PolicySettings:
    return PolicySettings(drone_id=drone, partition_policy=partition_policy,  # type: ignore[arg-type]
                          grace_s=GRACE_S, on_stranded=on_stranded)  # type: ignore[arg-type]


def first_auction(drones: list[str]) -> MissionState:
    state = state_with(joined(*drones))
    snapshot = FleetSnapshot(me_at(drones[0]), frozenset(drones[1:]))
    plan = policy.plan_auction(state, snapshot, settings_for(drones[0]))
    assert plan is not None
    state.merge(agreed_facts(SPEC.mission_id, allocate(plan, 1, drones[0]), state.waypoints,
                             drones[0], 1.0))
    return state


# -- unit cases -------------------------------------------------------------------------------


def test_a_lost_drone_keeps_its_work_for_the_grace_under_the_conservative_policy() -> None:
    state = first_auction(["1", "2", "3"])
    lost_now = FleetSnapshot(me_at("1"), frozenset({"2"}), {"3": 1.0})
    assert policy.held_in_grace(state, lost_now, settings_for("1")) == {"3"}
    assert policy.orphans(state, lost_now, settings_for("1")) == []
    assert policy.grace_ends_in(state, lost_now, settings_for("1")) == GRACE_S - 1.0
    later = FleetSnapshot(me_at("1"), frozenset({"2"}), {"3": GRACE_S + 1})
    assert policy.orphans(state, later, settings_for("1")) == state.route_of("3", 3)
    assert policy.orphans(state, lost_now, settings_for("1", "optimistic")) == state.route_of(
        "3", 3)


def test_a_drone_never_heard_from_counts_as_lost_since_the_view_began() -> None:
    state = first_auction(["1", "2", "3"])
    young = FleetSnapshot(me_at("1"), frozenset({"2"}), uptime_s=1.0)
    old = FleetSnapshot(me_at("1"), frozenset({"2"}), uptime_s=GRACE_S + 1)
    assert policy.held_in_grace(state, young, settings_for("1")) == {"3"}
    assert policy.held_in_grace(state, old, settings_for("1")) == set()


def test_peers_bid_from_where_they_last_reported_or_from_here_if_never_heard() -> None:
    status = DroneStatus(drone_id="2", incarnation=0, mission_id="", state="", battery_pct=140.0,
                         lat=37.5, lon=-5.9, rel_alt_m=0.0, in_air=False, assigned=0,
                         inspected=0, rejected=0, distance_m=0.0, digest="", sent_at=0.0)
    snapshot = FleetSnapshot(me_at("1"), frozenset({"2", "3"}), reported={"2": status})
    two = policy.participant_of("2", snapshot, settings_for("1"))
    three = policy.participant_of("3", snapshot, settings_for("1"))
    assert two is not None and (two.lat, two.lon, two.battery_pct) == (37.5, -5.9, 100.0)
    assert three is not None and (three.lat, three.lon) == (me_at("1").lat, me_at("1").lon)
    assert policy.participant_of("3", FleetSnapshot(None, frozenset({"3"})),
                                 settings_for("1")) is None


def test_a_rejection_goes_to_another_drone_unless_nobody_else_is_left() -> None:
    state = first_auction(["1", "2"])
    w = state.route_of("1", 3)[0]
    state.merge(Facts(SPEC.mission_id, rejections=(RejectionFact(w, "1", "c1", 2.0, ("blur",)),)))
    triggers = policy.triggers_from_facts(
        Facts(SPEC.mission_id, rejections=state.rejections(w) and tuple(state.rejections(w))),
        state, settings_for("1"), now=5.0)
    assert triggers == [Trigger(f"capture of {w} rejected", 5.0, rejected=w)]
    both = FleetSnapshot(me_at("1"), frozenset({"2"}))
    decision = policy.decide(state, both, settings_for("1"), triggers)
    assert decision.auction is not None
    assert [p.id for p in decision.auction.participants] == ["2"]
    assert [x.id for x in decision.auction.waypoints] == [w]
    alone = FleetSnapshot(me_at("1"), frozenset(), {"2": 100.0})
    state.merge(Facts(SPEC.mission_id, drones=(DroneFact("2", 0, "bad camera"),)))
    decision = policy.decide(state, alone, settings_for("1"), triggers)
    assert decision.auction is not None and [p.id for p in decision.auction.participants] == ["1"]


def test_a_peer_s_rejection_is_its_own_to_report() -> None:
    state = first_auction(["1", "2"])
    new = Facts(SPEC.mission_id, rejections=(RejectionFact("w1", "2", "c", 2.0, ()),))
    assert policy.triggers_from_facts(new, state, settings_for("1"), 1.0) == []


def test_work_nobody_can_take_is_stranded_with_why_and_what_would_unblock_it() -> None:
    state = first_auction(["1", "2", "3"])
    state.merge(Facts(SPEC.mission_id, drones=(DroneFact("2", 0, "bad camera: 3 rejected"),
                                               DroneFact("3", 0, "bad camera: 3 rejected"))))
    snapshot = FleetSnapshot(me_at("3"), frozenset({"2"}), {"1": GRACE_S + 1})
    stranded = policy.stranded_work(state, snapshot, settings_for("3"))
    assert stranded is not None
    assert set(stranded.work) == set(state.remaining(3))
    assert "1 lost" in stranded.reason and "2 retired (bad camera" in stranded.reason
    assert "joining" in stranded.unblock
    decision = policy.decide(state, snapshot, settings_for("3"),
                             [Trigger("peer 1 lost", 0.0)])
    assert decision.auction is None and decision.stranded == stranded
    assert policy.periodic_trigger(state, snapshot, settings_for("3"), 0.0) is None
    assert decision.give_up == ()
    failing = policy.decide(state, snapshot, settings_for("2", on_stranded="fail"), [])
    assert failing.give_up == stranded.work  # 2 is the lowest of those that hear each other
    assert policy.decide(state, snapshot, settings_for("3", on_stranded="fail"), []).give_up == ()


def test_a_retired_drone_back_with_a_new_incarnation_is_a_join() -> None:
    state = first_auction(["1", "2"])
    state.merge(Facts(SPEC.mission_id, drones=(DroneFact("2", 0, "low battery: 20 %"),)))
    back = Facts(SPEC.mission_id, drones=(DroneFact("2", 1),))
    state.merge(back)
    assert policy.triggers_from_facts(back, state, settings_for("1"), 3.0) == [
        Trigger("drone 2 back", 3.0, joined="2")]
    first_time = Facts(SPEC.mission_id, drones=(DroneFact("3", 0),))
    state.merge(first_time)
    assert policy.triggers_from_facts(first_time, state, settings_for("1"), 3.0) == []


# -- the fleet model --------------------------------------------------------------------------


@dataclass
class Drone:
    drone_id: str
    state: MissionState
    crashed: bool = False
    lost_at: dict[str, float] = field(default_factory=dict)
    triggers: list[Trigger] = field(default_factory=list)
    agreed: list[policy.AgreedAuction] = field(default_factory=list)


class FleetModel:
    """Drones with their own knowledge; within a group every fact reaches every member at once,
    across groups nothing does until they heal. An auction is run by the group's lowest
    drone that asks for one, and its result (round-robin) reaches the whole group."""

    def __init__(self, n: int, partition_policy: str) -> None:
        self.ids = [str(i + 1) for i in range(n)]
        base = first_auction(self.ids)
        self.drones = {d: Drone(d, state_with(base.facts())) for d in self.ids}
        self.groups: list[set[str]] = [set(self.ids)]
        self.now = 10.0
        self.epoch = 1
        self.policy = partition_policy
        self.ids_seq = itertools.count(100)

    def live(self) -> list[str]:
        return [d for d in self.ids if not self.drones[d].crashed]

    def group_of(self, d: str) -> set[str]:
        return next(g for g in self.groups if d in g) & set(self.live())

    def snapshot(self, d: str) -> FleetSnapshot:
        drone = self.drones[d]
        return FleetSnapshot(me_at(d), frozenset(self.group_of(d) - {d}),
                             {p: self.now - t for p, t in drone.lost_at.items()})

    def publish(self, origin: str, facts: Facts) -> None:
        for d in self.group_of(origin):
            new = self.drones[d].state.merge(facts)
            if not new.is_empty():
                self.drones[d].triggers += policy.triggers_from_facts(
                    new, self.drones[d].state, settings_for(d, self.policy), self.now)

    def membership(self) -> None:
        """Everyone notices who is gone from and back in its group."""
        for d in self.live():
            group = self.group_of(d)
            drone = self.drones[d]
            for other in self.ids:
                if other == d:
                    continue
                if other not in group and other not in drone.lost_at:
                    drone.lost_at[other] = self.now
                    drone.triggers.append(Trigger(f"peer {other} lost", self.now))
                elif other in group and other in drone.lost_at:
                    del drone.lost_at[other]
                    drone.triggers.append(Trigger(f"peer {other} joined", self.now, joined=other))

    def merge_groups(self) -> None:
        """Anti-entropy within each group: every member ends with the union of their facts."""
        for group in self.groups:
            members = [d for d in group if not self.drones[d].crashed]
            for a in members:
                for b in members:
                    self.publish(b, self.drones[a].state.facts())

    def settle(self) -> None:
        """Let every drone decide until nobody asks for an auction."""
        self.membership()
        self.merge_groups()
        for _ in range(12):
            asked = False
            for d in sorted(self.live(), key=int):
                drone = self.drones[d]
                pending, drone.triggers = drone.triggers, []
                periodic = policy.periodic_trigger(drone.state, self.snapshot(d),
                                                   settings_for(d, self.policy), self.now)
                if periodic is not None:
                    pending.append(periodic)
                decision = policy.decide(drone.state, self.snapshot(d),
                                         settings_for(d, self.policy), pending, drone.agreed)
                if decision.auction is None:
                    continue
                asked = True
                self.epoch += 1
                assignment = allocate(decision.auction, self.epoch, d)
                started = self.now
                self.now += 0.01
                for member in self.group_of(d):
                    self.drones[member].agreed.append(policy.AgreedAuction(started, assignment))
                self.publish(d, agreed_facts(SPEC.mission_id, assignment, SPEC_IDS, d,
                                             self.now))
            if not asked:
                return
        raise AssertionError("the fleet kept asking for auctions")

    # -- events --

    def crash(self, d: str) -> None:
        if len(self.live()) > 1:
            self.drones[d].crashed = True

    def retire(self, d: str, why: str) -> None:
        self.publish(d, Facts(SPEC.mission_id, drones=(
            DroneFact(d, self.drones[d].state.incarnation(d), why),)))

    def come_back(self, d: str) -> None:
        """A retired drone back with a fresh battery (a new incarnation)."""
        state = self.drones[d].state
        if state.retired(d):
            self.publish(d, Facts(SPEC.mission_id, drones=(
                DroneFact(d, state.incarnation(d) + 1),)))

    def work(self, d: str, accepted: bool) -> None:
        state = self.drones[d].state
        route = state.route_of(d, 3)
        if not route or state.retired(d):
            return
        capture = f"c{next(self.ids_seq)}"
        if accepted:
            fact = Facts(SPEC.mission_id, inspections=(InspectionFact(route[0], d, capture,
                                                                      self.now),))
        else:
            fact = Facts(SPEC.mission_id, rejections=(RejectionFact(route[0], d, capture,
                                                                    self.now, ("blur",)),))
        self.publish(d, fact)

    def split(self, cut: int) -> None:
        live = sort_drones(self.ids)
        self.groups = [set(live[:cut]), set(live[cut:])]

    def heal(self) -> None:
        self.groups = [set(self.ids)]

    # -- what must hold --

    def check(self) -> None:
        for group in {frozenset(self.group_of(d)) for d in self.live()}:
            members = sort_drones(group)
            routes = [w for d in members for w in self.drones[members[0]].state.route_of(d, 3)]
            assert len(routes) == len(set(routes)), "work owned twice within a group"
            for d in members:
                state, snap = self.drones[d].state, self.snapshot(d)
                settings_d = settings_for(d, self.policy)
                held = policy.held_in_grace(state, snap, settings_d)
                able = policy.active_drones(state, snap, settings_d)
                stranded = policy.stranded_work(state, snap, settings_d)
                for w in state.remaining(3):
                    owner = state.assignment(w)
                    owned = owner is not None and (owner.drone_id in able
                                                   or owner.drone_id in held)
                    if able:
                        assert owned, f"{w} owned by nobody while {able} can work (at {d})"
                    else:
                        assert owned or (stranded is not None and w in stranded.work), (
                            f"{w} neither owned nor reported stranded (at {d})")
                if stranded is not None:
                    assert not able, "work reported stranded while a drone can take it"


SPEC_IDS = frozenset(t.id for t in TARGETS)

events = st.one_of(
    st.tuples(st.just("crash"), st.integers(0, 5)),
    st.tuples(st.just("retire"), st.integers(0, 5)),
    st.tuples(st.just("back"), st.integers(0, 5)),
    st.tuples(st.just("inspect"), st.integers(0, 5)),
    st.tuples(st.just("reject"), st.integers(0, 5)),
    st.tuples(st.just("split"), st.integers(1, 4)),
    st.tuples(st.just("heal"), st.just(0)),
    st.tuples(st.just("wait"), st.sampled_from([1.0, GRACE_S + 0.5])),
)


@settings(max_examples=60, deadline=None)
@given(n=st.integers(2, 5), partition_policy=st.sampled_from(["conservative", "optimistic"]),
       plan=st.lists(events, min_size=1, max_size=14))
def test_no_work_is_owned_by_nobody_while_a_live_drone_can_take_it(
    n: int, partition_policy: str, plan: list[tuple[str, float]],
) -> None:
    fleet = FleetModel(n, partition_policy)
    fleet.settle()
    fleet.check()
    for kind, arg in plan:
        d = fleet.ids[int(arg) % n] if kind not in ("split", "wait") else ""
        if kind == "crash":
            fleet.crash(d)
        elif kind == "retire" and not fleet.drones[d].crashed:
            fleet.retire(d, "bad camera")
        elif kind == "back" and not fleet.drones[d].crashed:
            fleet.come_back(d)
        elif kind in ("inspect", "reject") and not fleet.drones[d].crashed:
            fleet.work(d, accepted=kind == "inspect")
        elif kind == "split":
            fleet.split(int(arg) % n or 1)
        elif kind == "heal":
            fleet.heal()
        elif kind == "wait":
            fleet.now += arg
        fleet.settle()
        fleet.check()
