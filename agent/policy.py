"""The mission policy, sans-IO: what to auction, when and among whom, from what a drone knows.

Inputs are the merged mission state (`agent/kb/state.py`), this drone's view of the fleet at
one moment (`FleetSnapshot`: who is reachable, who was lost how long ago, what each peer last
reported), the settings, the pending triggers and the auctions already agreed. The output is
a `Decision`: the auction to run (`auction.scope.ReauctionPlan`), the work nobody can take
(`Stranded`, with why and what would unblock it) and, when the mission is configured to end
then, the work to give up. No clock, no I/O: `agent/coordinator.py` feeds it and acts on it.

Rules:
- Active drones (can take work): reachable peers that have not retired, and this drone while
  it can fly and has not retired.
- A lost drone keeps its unfinished work for `grace_s` under the conservative partition policy
  (it may be alive on the other side of a partition); the optimistic one has no grace.
- Orphans: remaining work whose owner is neither active nor in its grace. They are auctioned
  among the active drones; with no active drone (or none whose position is known) they are
  stranded: reported at once, never re-tried in a loop, and taken up when a drone joins.
- A trigger still needs an auction if its cause is not settled yet: a join the fleet has not
  auctioned with the joiner since, a rejected capture not re-auctioned since, any other event
  only while orphans exist. Rejections only: the rejected work goes to drones other than the
  ones that failed it (unless nobody else is left), the rest of the routes stay.
- Sorties (`swap_time_s` > 0: batteries are swapped on the ground): a drone's range is not one
  battery, so a participant states a range no route reaches (`SORTIE_RANGE_S`) and the
  executor cuts its route into sorties (`agent.sorties`). A drone landing for a swap keeps
  its route: with a fresh battery it can fly all of it, and its later sorties were priced in
  when the fleet agreed the routes. Back from the swap it asks for an auction of the
  remaining work only when its plan no longer holds (it came back early: its battery ran
  down faster than the model), or when work has no active owner.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Literal

from agent.config import AgentConfig
from agent.kb.facts import Facts
from agent.kb.state import MissionState
from agent.messages import DroneStatus
from agent.vehicle import Telemetry
from agent.work import promise_reserve_pct, work_items, work_speed_m_s
from auction.model import Assignment, Participant, drone_order_key, sort_drones
from auction.scope import ReauctionPlan, Scope, plan_reauction

PartitionPolicy = Literal["conservative", "optimistic"]
OnStranded = Literal["wait", "fail"]

JOIN_UNBLOCKS = "a drone joining the fleet (a new or restarted drone, or a lost one coming back)"


@dataclass(frozen=True)
class PolicySettings:
    """The configuration the policy reads; `grace_s` is in the coordinator's (wall) seconds."""

    drone_id: str
    max_attempts: int = 3
    partition_policy: PartitionPolicy = "conservative"
    grace_s: float = 60.0
    scope: Scope = "remaining"
    on_stranded: OnStranded = "wait"
    speed_m_s: float = 8.0
    endurance_s: float = 1200.0
    reserve_pct: float = 25.0
    swap_time_s: float = 0.0

    @classmethod
    def from_config(cls, config: AgentConfig) -> PolicySettings:
        mission, flight = config.mission, config.flight
        return cls(
            drone_id=config.drone_id, max_attempts=mission.max_attempts,
            partition_policy=mission.partition_policy,
            grace_s=mission.partition_grace_s / config.time_scale,
            scope=config.auction.scope, on_stranded=mission.on_stranded,
            speed_m_s=flight.cruise_speed_m_s, endurance_s=flight.endurance_s,
            reserve_pct=flight.battery_reserve_pct, swap_time_s=flight.swap_time_s,
        )

    @property
    def grace(self) -> float:
        """Seconds a lost drone keeps its work (0 under the optimistic policy)."""
        return self.grace_s if self.partition_policy == "conservative" else 0.0


@dataclass(frozen=True)
class FleetSnapshot:
    """This drone's view of the fleet at one moment (built by `agent.fleet.FleetView`).

    `me` is this drone as an auction participant, None while it cannot fly; `alive` the
    reachable peers; `lost_for_s` how long ago each lost peer was lost; `reported` each
    peer's latest status; `uptime_s` how long this view has existed (a drone of the mission
    never heard from counts as lost that long).
    """

    me: Participant | None
    alive: frozenset[str] = frozenset()
    lost_for_s: Mapping[str, float] = field(default_factory=dict)
    reported: Mapping[str, DroneStatus] = field(default_factory=dict)
    uptime_s: float = math.inf


@dataclass(frozen=True)
class Trigger:
    """Something that may call for an auction; `raised_at` on the coordinator's clock."""

    reason: str
    raised_at: float
    joined: str | None = None
    rejected: str | None = None
    swapped: str | None = None
    """A drone back from a battery swap; `rebalance`: its plan no longer holds."""
    rebalance: bool = False


@dataclass(frozen=True)
class AgreedAuction:
    """An auction this drone saw agreed, and when it (or this drone's part in it) started."""

    started_at: float
    assignment: Assignment


@dataclass(frozen=True)
class Stranded:
    """Work no live drone can take now, why, and what would unblock it."""

    work: tuple[str, ...]
    reason: str
    unblock: str = JOIN_UNBLOCKS

    def describe(self) -> str:
        return f"{len(self.work)} stranded: {self.reason}; waiting for {self.unblock}"


@dataclass(frozen=True)
class Decision:
    """What the coordinator does now."""

    needed: tuple[Trigger, ...] = ()
    auction: ReauctionPlan | None = None
    reason: str = ""
    stranded: Stranded | None = None
    give_up: tuple[str, ...] = ()


# -- who can work -----------------------------------------------------------------------------


def active_drones(state: MissionState, fleet: FleetSnapshot, settings: PolicySettings
                  ) -> list[str]:
    """Drones that can take work: reachable, not retired, and this one if it is able."""
    drones = {p for p in fleet.alive if not state.retired(p)}
    if not state.retired(settings.drone_id) and fleet.me is not None:
        drones.add(settings.drone_id)
    return sorted(drones, key=drone_order_key)


def lost_for(drone: str, fleet: FleetSnapshot) -> float | None:
    """Seconds since the drone was lost (never heard of: since the view began); None if it
    is reachable."""
    if drone in fleet.alive:
        return None
    return fleet.lost_for_s.get(drone, fleet.uptime_s)


def held_in_grace(state: MissionState, fleet: FleetSnapshot, settings: PolicySettings
                  ) -> set[str]:
    """Drones lost so recently that the conservative policy leaves their work alone."""
    grace = settings.grace
    if grace <= 0:
        return set()
    held = set()
    for drone in state.drones():
        if drone == settings.drone_id or state.retired(drone):
            continue
        gone = lost_for(drone, fleet)
        if gone is not None and gone < grace:
            held.add(drone)
    return held


def grace_ends_in(state: MissionState, fleet: FleetSnapshot, settings: PolicySettings
                  ) -> float | None:
    """Seconds until the first grace of a drone holding remaining work ends (None: none)."""
    ends = [settings.grace - gone for d in held_in_grace(state, fleet, settings)
            if state.route_of(d, settings.max_attempts)
            and (gone := lost_for(d, fleet)) is not None]
    return min(ends, default=None)


def orphans(state: MissionState, fleet: FleetSnapshot, settings: PolicySettings) -> list[str]:
    """Remaining work with no active owner (and no owner still in its grace period)."""
    active = set(active_drones(state, fleet, settings))
    held = held_in_grace(state, fleet, settings)
    out = []
    for w in state.remaining(settings.max_attempts):
        owner = state.assignment(w)
        if owner is None or (owner.drone_id not in active and owner.drone_id not in held):
            out.append(w)
    return out


# -- participants -----------------------------------------------------------------------------


SORTIE_RANGE_S = 1e6
"""The endurance a participant states when batteries are swapped: no route reaches it."""


@dataclass(frozen=True)
class Terms:
    """What a participant states for the work: one speed and the reserve it keeps; with
    `sorties` a range of many batteries (full, no reserve, `SORTIE_RANGE_S`)."""

    speed_m_s: float
    reserve_pct: float
    sorties: bool = False

    def battery(self, pct: float) -> float:
        return 100.0 if self.sorties else _percent(pct)

    def endurance(self, endurance_s: float) -> float:
        return SORTIE_RANGE_S if self.sorties else endurance_s


def participant_terms(state: MissionState, settings: PolicySettings) -> Terms:
    """The cruise speed and the configured reserve for points; for passes the slowest pass
    speed and the reserve plus the executor's landing margin (`agent.work`), so that a route
    the auction deems within the battery is one the executor keeps instead of handing off."""
    sorties = settings.swap_time_s > 0
    if not state.passes:
        return Terms(settings.speed_m_s, 0.0 if sorties else settings.reserve_pct, sorties)
    speed = work_speed_m_s(state, state.remaining(settings.max_attempts), settings.speed_m_s)
    if sorties:
        return Terms(speed, 0.0, sorties)
    return Terms(speed, promise_reserve_pct(settings.reserve_pct, settings.endurance_s))


def participant_from_telemetry(drone_id: str, t: Telemetry, settings: PolicySettings,
                               terms: Terms | None = None) -> Participant | None:
    """This drone as an auction participant (on `terms`, default the cruise speed and the
    configured reserve), or None while it cannot fly."""
    if not (t.connected and t.has_position and math.isfinite(t.battery_pct)):
        return None
    terms = terms or Terms(settings.speed_m_s, settings.reserve_pct)
    home = (t.home_lat, t.home_lon, 0.0) if t.has_home else None
    return Participant(drone_id, t.lat, t.lon, 0.0, terms.battery(t.battery_pct),
                       terms.speed_m_s, terms.endurance(settings.endurance_s),
                       terms.reserve_pct, home)


def participant_of(drone: str, fleet: FleetSnapshot, settings: PolicySettings,
                   terms: Terms | None = None) -> Participant | None:
    """A drone as an auction participant: this one as it is, a peer as it last reported (not
    heard from yet: at this drone's position; it states its own when it bids)."""
    me = fleet.me
    terms = terms or Terms(settings.speed_m_s, settings.reserve_pct)
    if drone == settings.drone_id:
        return me
    status = fleet.reported.get(drone)
    if status is not None:
        return Participant(drone, status.lat, status.lon, 0.0,
                           terms.battery(status.battery_pct), terms.speed_m_s,
                           terms.endurance(settings.endurance_s), terms.reserve_pct)
    if me is not None:
        return Participant(drone, me.lat, me.lon, 0.0, 100.0, terms.speed_m_s,
                           terms.endurance(settings.endurance_s), terms.reserve_pct)
    return None


def _percent(value: float) -> float:
    return max(0.0, min(100.0, value))


# -- triggers ---------------------------------------------------------------------------------


def triggers_from_facts(new: Facts, state: MissionState, settings: PolicySettings,
                        now: float) -> list[Trigger]:
    """What newly merged facts call for: a mission arriving, a drone handing off, this drone's
    own capture rejected, a retired drone back with a new incarnation."""
    if new.spec is not None:
        return [Trigger("mission start", now)]
    out = []
    if any(d.retired for d in new.drones):
        out.append(Trigger("hand-off", now))
    for back in sorted({d.drone_id for d in new.drones if not d.retired and _rejoined(d.drone_id,
                                                                                  d.incarnation,
                                                                                  state)}):
        if back != settings.drone_id:
            out.append(Trigger(f"drone {back} back", now, joined=back))
    for rejection in new.rejections:
        if rejection.drone_id == settings.drone_id:
            out.append(Trigger(f"capture of {rejection.waypoint_id} rejected", now,
                               rejected=rejection.waypoint_id))
    return out


def _rejoined(drone: str, incarnation: int, state: MissionState) -> bool:
    """A drone whose latest incarnation is `incarnation` and that had retired before it."""
    return (state.incarnation(drone) == incarnation and not state.retired(drone)
            and state.was_retired(drone))


def still_needed(trigger: Trigger, state: MissionState, fleet: FleetSnapshot,
                 settings: PolicySettings, agreed: Sequence[AgreedAuction]) -> bool:
    """Does `trigger` still call for an auction, given what is known and agreed now?"""
    if state.spec is None:
        return False
    remaining = state.remaining(settings.max_attempts)
    if not remaining:
        return False
    if trigger.joined is not None:
        return trigger.joined in active_drones(state, fleet, settings) and not _covered_since(
            agreed, trigger.raised_at, member=trigger.joined)
    if trigger.rejected is not None:
        return trigger.rejected in remaining and not _covered_since(
            agreed, trigger.raised_at, work=trigger.rejected)
    if trigger.swapped is not None and trigger.rebalance:
        return trigger.swapped in active_drones(state, fleet, settings) and not _covered_since(
            agreed, trigger.raised_at, member=trigger.swapped)
    return bool(orphans(state, fleet, settings))


def _covered_since(agreed: Iterable[AgreedAuction], since: float, *, member: str | None = None,
                   work: str | None = None) -> bool:
    """Has an auction that started at or after `since` agreed, with that member / work?"""
    for auction in agreed:
        if auction.started_at < since:
            continue
        if member is not None and member in auction.assignment.members:
            return True
        if work is not None and work in auction.assignment.waypoint_ids:
            return True
    return False


# -- what to auction --------------------------------------------------------------------------


def plan_auction(state: MissionState, fleet: FleetSnapshot, settings: PolicySettings, *,
                 rejected: Collection[str] = (), reassign_only: bool = False
                 ) -> ReauctionPlan | None:
    """The auction of whatever needs an owner, or None when there is nothing to auction or
    nobody to auction it to. Rejected work leaves every route; a reassignment-only auction
    excludes the drones that already failed it (unless nobody else is left)."""
    max_attempts = settings.max_attempts
    active = active_drones(state, fleet, settings)
    scope: Scope = settings.scope
    left = state.remaining(max_attempts)
    wanted = set(left)
    if reassign_only:
        scope = "orphaned"
        wanted &= set(rejected) | set(orphans(state, fleet, settings))
        rejecters = {r.drone_id for w in rejected for r in state.rejections(w)}
        if set(active) - rejecters:
            active = [d for d in active if d not in rejecters]
    held = held_in_grace(state, fleet, settings)
    held_work = {w for d in held for w in state.route_of(d, max_attempts)}
    remaining = work_items(state, [w for w in left if w in wanted and w not in held_work])
    terms = participant_terms(state, settings)
    participants = [p for d in active
                    if (p := participant_of(d, fleet, settings, terms)) is not None]
    if not remaining or not participants:
        return None
    routes = {d: [w for w in state.route_of(d, max_attempts) if w not in rejected]
              for d in active}
    lost = {a.drone_id for w in left
            if (a := state.assignment(w)) is not None and a.drone_id not in active}
    plan = plan_reauction(scope, remaining, routes, participants, lost)
    if not plan.waypoints or not plan.participants:
        return None
    return plan


def stranded_work(state: MissionState, fleet: FleetSnapshot, settings: PolicySettings
                  ) -> Stranded | None:
    """Orphaned work when no live drone can take it, with why; None when someone can."""
    if state.spec is None:
        return None
    work = orphans(state, fleet, settings)
    active = active_drones(state, fleet, settings)
    if not work or any(participant_of(d, fleet, settings) is not None for d in active):
        return None
    return Stranded(tuple(work), _why_nobody(state, fleet, settings, active))


def _why_nobody(state: MissionState, fleet: FleetSnapshot, settings: PolicySettings,
                active: Sequence[str]) -> str:
    reasons = []
    me = settings.drone_id
    for drone in sort_drones(set(state.drones()) | set(fleet.alive) | {me}):
        if drone == me and fleet.me is None and drone not in state.drones():
            continue  # an observer (the operator), not a drone of the mission
        retired = state.retired(drone)
        if retired:
            reasons.append(f"{drone} retired ({retired})")
        elif drone in active:
            reasons.append(f"{drone}: position unknown")
        elif drone == me:
            if fleet.me is None:
                reasons.append(f"{drone} cannot fly (no link, position or battery reading)")
        elif drone not in fleet.alive:
            reasons.append(f"{drone} lost")
    return "no live drone can take it: " + ", ".join(reasons)


def gives_up_here(fleet: FleetSnapshot, settings: PolicySettings) -> bool:
    """Of the drones that can hear each other, the lowest records stranded work as failed."""
    return min({settings.drone_id, *fleet.alive}, key=drone_order_key) == settings.drone_id


def periodic_trigger(state: MissionState, fleet: FleetSnapshot, settings: PolicySettings,
                     now: float) -> Trigger | None:
    """With no event pending: orphaned work that someone could take (stranded work is
    reported once, not re-tried)."""
    if state.spec is None or stranded_work(state, fleet, settings) is not None:
        return None
    return Trigger("unowned work", now) if orphans(state, fleet, settings) else None


def decide(state: MissionState, fleet: FleetSnapshot, settings: PolicySettings,
           triggers: Sequence[Trigger], agreed: Sequence[AgreedAuction] = ()) -> Decision:
    """What to do about the pending `triggers`, given what is known and agreed now."""
    if state.spec is None:
        return Decision()
    stranded = stranded_work(state, fleet, settings)
    give_up: tuple[str, ...] = ()
    if stranded is not None and settings.on_stranded == "fail" and gives_up_here(fleet, settings):
        give_up = stranded.work
    needed = tuple(t for t in triggers if still_needed(t, state, fleet, settings, agreed))
    if not needed or stranded is not None:
        return Decision(needed, None, "", stranded, give_up)
    reason = ", ".join(dict.fromkeys(t.reason for t in needed))
    rejected = {t.rejected for t in needed if t.rejected is not None}
    only_rejections = all(t.rejected is not None for t in needed)
    plan = plan_auction(state, fleet, settings, rejected=rejected, reassign_only=only_rejections)
    return Decision(needed, plan, reason, None, give_up)
