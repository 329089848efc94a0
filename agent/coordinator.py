"""The failure monitor and allocator: every disruption becomes one re-auction, and every agreed
auction becomes knowledge-base facts.

Triggers — the mission arriving, a peer lost or (re)joining, a grace period running out, a
capture rejected, this drone retiring — are collected for a short settle time and checked
against the knowledge base (once every auction already agreed is written to it) before
anything is started: only work that still needs an owner is auctioned. Every drone that
notices a fleet event starts an auction with the same epoch (one more than the highest it
knows), so the auction layer collapses the starts into one.
Agreed assignments, this drone's own auctions and its peers' alike, are written as
AssignmentFacts; the lowest member broadcasts them for drones that did not take part.

Partition policy for a lost peer's unfinished route: `optimistic` re-auctions it at once
(no hole, duplicates possible if the peer is alive on the other side of a partition);
`conservative` leaves it with its owner for `partition_grace_s` (simulated seconds) first:
no duplicate when the link comes back within the grace, but a crashed drone's route waits
that long (README, "Network partitions", has the measured trade-off). A peer that rejoins
while work remains triggers one auction over the merged fleet.
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import Callable, Collection
from dataclasses import dataclass

import structlog

from agent.config import AgentConfig
from agent.fleet import FleetView
from agent.kb.facts import AssignmentFact, AuctionRecord, Facts, FailureFact
from agent.kb.store import KnowledgeBase
from agent.sync import MissionSync
from auction.behaviour import AuctionBehaviour, AuctionEvent, AuctionFailed
from auction.events import AuctionConverged, AuctionEnded, AuctionStarted
from auction.model import Assignment, AuctionId, Participant, Waypoint, drone_order_key
from auction.registry import plugin_for_objective
from auction.scope import Scope, plan_reauction
from swarmlink import MembershipEvent

log = structlog.get_logger(__name__)

SETTLE_S = 0.3
JOIN_SETTLE_S = 1.5
CHECK_INTERVAL_S = 2.0
AUCTION_WAIT_S = 10.0
RETRY_BACKOFF_S = (1.0, 2.0, 5.0, 10.0)


@dataclass(frozen=True)
class Trigger:
    reason: str
    raised_at: float
    joined: str | None = None
    rejected: str | None = None


class Coordinator:
    """Decides when to auction, over what, among whom; records what the fleet agreed."""

    def __init__(
        self, *, config: AgentConfig, kb: KnowledgeBase, sync: MissionSync,
        behaviour: AuctionBehaviour, fleet: FleetView,
        self_state: Callable[[], Participant | None], clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.config = config
        self.drone_id = config.drone_id
        self.kb = kb
        self.sync = sync
        self.behaviour = behaviour
        self.fleet = fleet
        self.self_state = self_state
        self.clock = clock
        self.auctions_seen: list[tuple[float, Assignment]] = []
        self._triggers: list[Trigger] = []
        self._wake = asyncio.Event()
        self._started_at: dict[AuctionId, float] = {}
        self._epoch_floor = 0
        self._failures = 0
        self._record_lock = asyncio.Lock()
        self._auction_done = asyncio.Event()
        self._tasks: set[asyncio.Task[None]] = set()
        self._timers: list[asyncio.TimerHandle] = []
        self._born = clock()
        self._log = log.bind(drone_id=self.drone_id)
        behaviour.subscribe(self._on_auction_event)
        fleet.on_membership(self._on_membership)
        kb.on_change(self._on_kb_change)

    # -- time in the vehicle's clock ---------------------------------------------------------

    def _wall(self, sim_s: float) -> float:
        return sim_s / self.config.time_scale

    # -- inputs -----------------------------------------------------------------------------

    def trigger(self, reason: str, *, joined: str | None = None,
                rejected: str | None = None) -> None:
        self._triggers.append(Trigger(reason, self.clock(), joined, rejected))
        self._wake.set()

    def _on_kb_change(self, new: Facts) -> None:
        if new.spec is not None:
            self.trigger("mission start")
        elif new.drones and any(d.retired for d in new.drones):
            self.trigger("hand-off")

    def _on_membership(self, event: MembershipEvent) -> None:
        if self.kb.state.spec is None:
            return
        if event.kind == "lost":
            self.trigger(f"peer {event.peer} lost")
            grace = self._grace_wall_s()
            if grace > 0:
                loop = asyncio.get_running_loop()
                self._timers.append(loop.call_later(
                    grace + 0.1, self.trigger, f"grace for {event.peer} over"
                ))
        else:
            self.trigger(f"peer {event.peer} joined", joined=event.peer)

    def _grace_wall_s(self) -> float:
        if self.config.mission.partition_policy != "conservative":
            return 0.0
        return self._wall(self.config.mission.partition_grace_s)

    # -- the loop ---------------------------------------------------------------------------

    async def run(self) -> None:
        """Run until cancelled: settle triggers, check them, auction what needs it."""
        try:
            while True:
                with contextlib.suppress(TimeoutError):
                    await asyncio.wait_for(self._wake.wait(), CHECK_INTERVAL_S)
                self._wake.clear()
                if not self._triggers:
                    if self.kb.state.spec is not None and self._orphans():
                        self.trigger("unowned work")
                    continue
                joining = any(t.joined for t in self._triggers)
                await asyncio.sleep(JOIN_SETTLE_S if joining else SETTLE_S)
                await self._startup_settled()
                await self._join_running_auction()
                triggers, self._triggers = self._triggers, []
                needed = [t for t in triggers if self._still_needed(t)]
                self._log.info("triggers_checked", triggers=[t.reason for t in triggers],
                               needed=[t.reason for t in needed])
                if needed:
                    reason = ", ".join(dict.fromkeys(t.reason for t in needed))
                    rejected = {t.rejected for t in needed if t.rejected is not None}
                    only_rejections = all(t.rejected is not None for t in needed)
                    await self._auction(reason, rejected, reassign_only=only_rejections)
        finally:
            for timer in self._timers:
                timer.cancel()
            for task in self._tasks:
                task.cancel()
            await asyncio.gather(*self._tasks, return_exceptions=True)

    async def _startup_settled(self) -> None:
        """A freshly started agent waits for liveliness history before judging who is gone."""
        lease_s = int(self.config.swarmlink.get("lease_ms", 1000)) / 1000
        wait = self._born + lease_s + 0.5 - self.clock()
        if wait > 0:
            await asyncio.sleep(wait)

    async def _join_running_auction(self) -> None:
        """A peer's auction already under way likely answers the same event: let it finish
        first, then judge what is still needed (saves N-1 competing starts per event)."""
        if self.behaviour.running:
            self._auction_done.clear()
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._auction_done.wait(), AUCTION_WAIT_S)
        if self._tasks:  # an agreed auction not yet in the knowledge base: judge after it is
            await asyncio.wait(set(self._tasks))

    def _still_needed(self, trigger: Trigger) -> bool:
        state = self.kb.state
        if state.spec is None:
            return False
        remaining = state.remaining(self.config.mission.max_attempts)
        if not remaining:
            return False
        if trigger.joined is not None:
            return trigger.joined in self._active() and not self._covered_since(
                trigger.raised_at, member=trigger.joined)
        if trigger.rejected is not None:
            return trigger.rejected in remaining and not self._covered_since(
                trigger.raised_at, waypoint=trigger.rejected)
        return bool(self._orphans())

    def _covered_since(self, since: float, *, member: str | None = None,
                       waypoint: str | None = None) -> bool:
        """Has an auction that started after `since` agreed, with that member / waypoint?"""
        for started, assignment in self.auctions_seen:
            if started < since:
                continue
            if member is not None and member in assignment.members:
                return True
            if waypoint is not None and waypoint in assignment.waypoint_ids:
                return True
        return False

    # -- what to auction --------------------------------------------------------------------

    def _active(self) -> list[str]:
        """Drones that can take work: reachable, not retired, and this one if it is able."""
        state = self.kb.state
        drones = {p for p in self.fleet.alive() if not state.retired(p)}
        if not state.retired(self.drone_id) and self.self_state() is not None:
            drones.add(self.drone_id)
        return sorted(drones, key=drone_order_key)

    def _held_in_grace(self) -> set[str]:
        """Drones lost so recently that the conservative policy leaves their routes alone."""
        grace = self._grace_wall_s()
        if grace <= 0:
            return set()
        held = set()
        for drone in self.kb.state.drones():
            if drone == self.drone_id or self.kb.state.retired(drone):
                continue
            gone = self.fleet.lost_for(drone)
            if gone is None and drone not in self.fleet.alive():
                gone = self.clock() - self._born
            if gone is not None and gone < grace:
                held.add(drone)
        return held

    def _orphans(self) -> list[str]:
        """Remaining waypoints with no active owner (and no owner still in its grace period)."""
        state = self.kb.state
        active = set(self._active())
        held = self._held_in_grace()
        orphans = []
        for w in state.remaining(self.config.mission.max_attempts):
            owner = state.assignment(w)
            if owner is None or (owner.drone_id not in active and owner.drone_id not in held):
                orphans.append(w)
        return orphans

    def _participant(self, drone: str) -> Participant | None:
        if drone == self.drone_id:
            return self.self_state()
        status = self.fleet.status(drone)
        me = self.self_state()
        flight = self.config.flight
        if status is not None:
            return Participant(
                drone, status.lat, status.lon, 0.0, max(0.0, min(100.0, status.battery_pct)),
                flight.cruise_speed_m_s, flight.endurance_s, flight.battery_reserve_pct,
            )
        if me is not None:  # not heard from yet: it states its own position when it bids
            return Participant(drone, me.lat, me.lon, 0.0, 100.0, flight.cruise_speed_m_s,
                               flight.endurance_s, flight.battery_reserve_pct)
        return None

    def _next_epoch(self) -> int:
        return max(self.kb.state.max_epoch(), self._epoch_floor) + 1

    async def _auction(self, reason: str, rejected: Collection[str] = (), *,
                       reassign_only: bool = False) -> None:
        """Auction what needs an owner. Rejected captures are handed to other drones: their
        waypoints leave every route, and a reassignment-only auction excludes the drones
        that already failed them (unless nobody else is left)."""
        state = self.kb.state
        max_attempts = self.config.mission.max_attempts
        active = self._active()
        scope: Scope = self.config.auction.scope
        left = state.remaining(max_attempts)
        wanted = set(left)
        if reassign_only:
            scope = "orphaned"
            wanted &= set(rejected) | set(self._orphans())
            rejecters = {r.drone_id for w in rejected for r in state.rejections(w)}
            if set(active) - rejecters:
                active = [d for d in active if d not in rejecters]
        held = self._held_in_grace()
        held_wps = {w for d in held for w in state.route_of(d, max_attempts)}
        spec_wps = state.waypoints
        remaining = [
            Waypoint(w, spec_wps[w].lat, spec_wps[w].lon, 0.0)
            for w in left if w in wanted and w not in held_wps
        ]
        participants = [p for d in active if (p := self._participant(d)) is not None]
        if not remaining or not participants:
            return
        routes = {
            d: [w for w in state.route_of(d, max_attempts) if w not in rejected] for d in active
        }
        lost = {
            a.drone_id for w in left
            if (a := state.assignment(w)) is not None and a.drone_id not in active
        }
        plan = plan_reauction(scope, remaining, routes, participants, lost)
        if not plan.waypoints or not plan.participants:
            return
        self._log.info("auction_requested", reason=reason, waypoints=len(plan.waypoints),
                       participants=[p.id for p in plan.participants], scope=plan.scope)
        try:
            await self.behaviour.run_auction(
                plan.waypoints, plan.participants, reason, epoch=self._next_epoch(),
                plugin=(self.config.auction.plugin
                        or plugin_for_objective(self.config.auction.objective)),
            )
            self._failures = 0
        except AuctionFailed as exc:
            self._failures += 1
            delay = RETRY_BACKOFF_S[min(self._failures, len(RETRY_BACKOFF_S)) - 1]
            self._log.error("auction_failed", reason=reason, error=str(exc), retry_in_s=delay)
            self._timers.append(asyncio.get_running_loop().call_later(
                delay, self.trigger, f"retry after failed auction ({reason})"))
        except ValueError as exc:
            self._log.error("auction_not_started", reason=reason, error=str(exc))

    # -- what was agreed --------------------------------------------------------------------

    def _on_auction_event(self, event: AuctionEvent) -> None:
        if isinstance(event, AuctionStarted):
            self._started_at.setdefault(event.auction_id, self.clock())
        elif isinstance(event, AuctionConverged):
            aid = event.assignment.auction_id
            self._epoch_floor = max(self._epoch_floor, aid.epoch)
            started = self._started_at.get(aid, self.clock())
            self.auctions_seen.append((started, event.assignment))
            task = asyncio.ensure_future(self._record(event.assignment))
            self._tasks.add(task)
            task.add_done_callback(self._tasks.discard)
        elif isinstance(event, AuctionEnded):
            if event.status == "failed":
                self._epoch_floor = max(self._epoch_floor, event.auction_id.epoch)
            self._auction_done.set()

    async def _record(self, assignment: Assignment) -> None:
        state = self.kb.state
        if state.spec is None:
            return
        aid = assignment.auction_id
        revision = len(assignment.excluded)
        assignments = tuple(
            AssignmentFact(w, drone, str(aid), aid.epoch, aid.initiator, aid.stamp, seq, revision)
            for drone, route in assignment.routes.items() for seq, w in enumerate(route)
            if w in state.waypoints
        )
        now = time.time()
        failures = tuple(
            FailureFact(w, self.drone_id, now,
                        "no drone can reach it and return with the battery reserve")
            for w in assignment.unassigned if w in state.waypoints
        )
        # Every member writes this same record: it holds nothing that differs between them.
        record = AuctionRecord(str(aid), aid.epoch, aid.initiator, assignment.reason,
                               assignment.members, assignment.digest, aid.stamp / 1000)
        facts = Facts(state.mission_id, assignments=assignments, failures=failures,
                      auctions=(record,))
        announcer = min(assignment.members, key=drone_order_key, default=None)
        async with self._record_lock:
            if announcer == self.drone_id:
                await self.sync.publish(facts)
            else:
                await self.kb.apply(facts)
        self._auction_done.set()
        self._log.info("assignment_recorded", auction_id=str(aid), reason=assignment.reason,
                       route=list(assignment.route(self.drone_id)),
                       members=list(assignment.members), revision=revision)
