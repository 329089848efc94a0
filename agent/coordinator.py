"""The coordinator: the I/O shell around the mission policy (`agent/policy.py`). It collects
triggers, asks the policy what to do, runs the auctions it asks for and records every agreed
auction in the knowledge base.

Triggers come from two places only: the knowledge base (a mission arriving, a drone handing
off, this drone's capture rejected, a retired drone back: `policy.triggers_from_facts`) and
the swarm link's membership (a peer lost or joined, its grace over). They are collected for
a short settle time, and judged once every auction already agreed is recorded, so only work
that still needs an owner is auctioned. Every drone that notices a fleet event starts an
auction with the same epoch (one more than the highest it knows), so the auction layer
collapses the starts into one. Drones judge an event in the order of their ids, a
little apart, so the first's auction is usually under way when the others look, and they
join it (`agent.pacing.stagger_s`); a drone asks for auctions no more often than
`agent.pacing.AuctionPacer` allows (the first at once, then spaced, twice as far each time).

How an agreed auction reaches the executor (the one path, every step owned):
  AuctionBehaviour emits AuctionConverged -> `_on_auction_event` puts the Assignment on the
  `_agreed` queue -> the `record-agreements` task (owned by `run`) turns it into facts
  (`kb.facts.agreed_facts`) -> the lowest member publishes them (`MissionSync.publish`:
  stored, then broadcast for drones that did not take part), the others store them
  (`KnowledgeBase.apply`) -> `MissionState.merge` -> `KnowledgeBase.on_change` listeners ->
  the executor's change event wakes its leg, which reads its new route (`route_of`).

Partition policy for a lost peer's unfinished route: `optimistic` re-auctions it at once;
`conservative` leaves it with its owner for `partition_grace_s` (simulated seconds) first
(README, "Network partitions", has the measured trade-off). Work no live drone can take is
reported stranded once (`on_stranded`, the drone's status) and, with `[mission] on_stranded
= "fail"`, recorded as failed so the mission ends; otherwise it waits for a drone to join.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable

import structlog

from agent import policy
from agent.clock import SYSTEM_CLOCK, wait_event
from agent.config import AgentConfig
from agent.fleet import FleetView
from agent.kb.facts import Facts, FailureFact, agreed_facts
from agent.kb.store import KnowledgeBase
from agent.pacing import AuctionPacer, stagger_s
from agent.policy import AgreedAuction, Decision, PolicySettings, Stranded, Trigger
from agent.sorties import auction_terms
from agent.sync import MissionSync
from auction.behaviour import AuctionBehaviour, AuctionEvent, AuctionFailed
from auction.events import AuctionConverged, AuctionEnded, AuctionStarted
from auction.model import Assignment, AuctionId, Participant, drone_order_key
from auction.registry import plugin_for_objective
from auction.scope import ReauctionPlan
from swarmlink import MembershipEvent

log = structlog.get_logger(__name__)

SETTLE_S = 0.3  # triggers are collected this long before they are judged
JOIN_SETTLE_S = 1.5  # ... and this long when a peer joined (its digest and status arrive)
CHECK_INTERVAL_S = 2.0  # with no trigger, look for unowned or stranded work this often
AUCTION_POLL_S = 10.0  # while a peer's auction is under way, look at it again this often
RETRY_BACKOFF_S = (1.0, 2.0, 5.0, 10.0)  # after the n-th failed auction in a row
GRACE_MARGIN_S = 0.1  # the grace trigger fires this long after the grace ends
DEFAULT_LEASE_MS = 1000  # SwarmLink's liveliness lease when the config sets none
STARTUP_SETTLE_S = 0.5  # after one lease from start, liveliness history is in


class Coordinator:
    """Decides when to auction, over what, among whom; records what the fleet agreed."""

    def __init__(
        self, *, config: AgentConfig, kb: KnowledgeBase, sync: MissionSync,
        behaviour: AuctionBehaviour, fleet: FleetView,
        self_state: Callable[[], Participant | None], clock: Callable[[], float] = time.monotonic,
        on_stranded: Callable[[Stranded | None], None] | None = None,
    ) -> None:
        self.config = config
        self.settings = PolicySettings.from_config(config)
        self.drone_id = config.drone_id
        self.kb = kb
        self.sync = sync
        self.behaviour = behaviour
        self.fleet = fleet
        self.self_state = self_state
        self.clock = clock
        self.on_stranded = on_stranded
        self.stranded: Stranded | None = None
        self.auctions_seen: list[AgreedAuction] = []
        self._triggers: list[Trigger] = []
        self._wake = asyncio.Event()
        self._agreed: asyncio.Queue[Assignment] = asyncio.Queue()
        self._started_at: dict[AuctionId, float] = {}
        self._epoch_floor = 0
        self._failures = 0
        self._auction_done = asyncio.Event()
        self._timers: list[asyncio.TimerHandle] = []
        self._born = clock()
        self.pacer = AuctionPacer()
        self._log = log.bind(drone_id=self.drone_id)
        behaviour.subscribe(self._on_auction_event)
        fleet.on_membership(self._on_membership)
        kb.on_change(self._on_kb_change)

    # -- inputs -----------------------------------------------------------------------------

    def trigger(self, reason: str, *, joined: str | None = None,
                rejected: str | None = None) -> None:
        self._add(Trigger(reason, self.clock(), joined, rejected))

    def back_from_swap(self, early: bool) -> None:
        """This drone has a fresh battery: re-auction if its plan no longer holds (`early`:
        it came back before its sortie's end) or work has no active owner."""
        self._add(Trigger("back from a battery swap" + (" (came back early)" if early else ""),
                          self.clock(), swapped=self.drone_id, rebalance=early))

    def _add(self, trigger: Trigger) -> None:
        self._triggers.append(trigger)
        self._wake.set()

    def _on_kb_change(self, new: Facts) -> None:
        for trigger in policy.triggers_from_facts(new, self.kb.state, self.settings,
                                                  self.clock()):
            self._add(trigger)

    def _on_membership(self, event: MembershipEvent) -> None:
        if self.kb.state.spec is None:
            return
        if event.kind == "lost":
            self.trigger(f"peer {event.peer} lost")
            grace = self.settings.grace
            if grace > 0:
                loop = asyncio.get_running_loop()
                self._timers.append(loop.call_later(
                    grace + GRACE_MARGIN_S, self.trigger, f"grace for {event.peer} over"
                ))
        else:
            self.trigger(f"peer {event.peer} joined", joined=event.peer)

    def snapshot(self) -> policy.FleetSnapshot:
        return self.fleet.snapshot(self.self_state(), self.clock() - self._born)

    # -- the loop ---------------------------------------------------------------------------

    async def run(self) -> None:
        """Run until cancelled: decide on triggers, and record every agreed auction."""
        try:
            async with asyncio.TaskGroup() as tasks:
                tasks.create_task(self._record_agreements(), name="record-agreements")
                tasks.create_task(self._decide_forever(), name="decide")
        finally:
            for timer in self._timers:
                timer.cancel()

    async def _decide_forever(self) -> None:
        while True:
            await wait_event(SYSTEM_CLOCK, self._wake, CHECK_INTERVAL_S)
            self._wake.clear()
            if not self._triggers:
                await self._periodic_check()
                continue
            joining = any(t.joined for t in self._triggers)
            await asyncio.sleep((JOIN_SETTLE_S if joining else SETTLE_S) + self._stagger_s())
            await self._startup_settled()
            await self._join_running_auction()
            triggers, self._triggers = self._triggers, []
            decision = policy.decide(self.kb.state, self.snapshot(), self.settings, triggers,
                                     self.auctions_seen)
            self._log.info("triggers_checked", triggers=[t.reason for t in triggers],
                           needed=[t.reason for t in decision.needed])
            wait = self.pacer.wait_s(self.clock()) if decision.auction is not None else 0.0
            if wait > 0:  # judged again, with whatever arrives meanwhile, after the spacing
                self._log.info("auction_paced", wait_s=round(wait, 2), reason=decision.reason)
                self._triggers[:0] = triggers
                await asyncio.sleep(wait)
                self._wake.set()
                continue
            await self._act(decision)

    async def _periodic_check(self) -> None:
        state = self.kb.state
        if state.spec is None:
            return
        snapshot = self.snapshot()
        await self._act(policy.decide(state, snapshot, self.settings, ()))
        periodic = policy.periodic_trigger(state, snapshot, self.settings, self.clock())
        if periodic is not None:
            self._add(periodic)

    def _stagger_s(self) -> float:
        return stagger_s(self.drone_id, self.fleet.alive())

    async def _startup_settled(self) -> None:
        """A freshly started agent waits for liveliness history before judging who is gone."""
        lease_s = int(self.config.swarmlink.get("lease_ms", DEFAULT_LEASE_MS)) / 1000
        wait = self._born + lease_s + STARTUP_SETTLE_S - self.clock()
        if wait > 0:
            await asyncio.sleep(wait)

    async def _join_running_auction(self) -> None:
        """A peer's auction already under way likely answers the same event: let it end
        first (agreed or failed: the core bounds it by `auction_timeout_s`), then judge what
        is still needed. Starting another meanwhile restarts every member's rounds: with a
        10 s limit here, a 20-drone fleet on a starved CPU had the lowest drone supersede an
        auction 13 s in, and each restart starved the fleet further."""
        deadline = SYSTEM_CLOCK.monotonic() + self.config.auction.auction_timeout_s
        while self.behaviour.running and (left := deadline - SYSTEM_CLOCK.monotonic()) > 0:
            self._auction_done.clear()
            await wait_event(SYSTEM_CLOCK, self._auction_done, min(left, AUCTION_POLL_S))
        await self._agreed.join()  # every agreed auction in the knowledge base first

    # -- acting on a decision ---------------------------------------------------------------

    async def _act(self, decision: Decision) -> None:
        self._note_stranded(decision.stranded)
        if decision.give_up:
            state = self.kb.state
            assert decision.stranded is not None
            now = time.time()
            reason = f"stranded: {decision.stranded.reason}"
            await self.sync.publish(Facts(state.mission_id, failures=tuple(
                FailureFact(w, self.drone_id, now, reason) for w in decision.give_up)))
            self._log.warning("stranded_work_given_up", work=list(decision.give_up),
                              reason=reason)
        if decision.auction is not None:
            await self._auction(decision.reason, decision.auction)

    def _note_stranded(self, stranded: Stranded | None) -> None:
        """Report stranded work once when it appears or changes, and when it is taken up."""
        if stranded == self.stranded:
            return
        if stranded is not None:
            self._log.warning("work_stranded", work=list(stranded.work), reason=stranded.reason,
                              unblock=stranded.unblock)
        else:
            self._log.info("stranded_work_unblocked")
        self.stranded = stranded
        if self.on_stranded is not None:
            self.on_stranded(stranded)

    def _next_epoch(self) -> int:
        return max(self.kb.state.max_epoch(), self._epoch_floor) + 1

    async def _auction(self, reason: str, plan: ReauctionPlan) -> None:
        self.pacer.started(self.clock())
        self._log.info("auction_requested", reason=reason, waypoints=len(plan.waypoints),
                       participants=[p.id for p in plan.participants], scope=plan.scope)
        try:
            await self.behaviour.run_auction(
                plan.waypoints, plan.participants, reason, epoch=self._next_epoch(),
                plugin=(self.config.auction.plugin
                        or plugin_for_objective(self.config.auction.objective)),
                sorties=auction_terms(self.config.flight, self.kb.state),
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
            self.auctions_seen.append(AgreedAuction(started, event.assignment))
            self._agreed.put_nowait(event.assignment)
        elif isinstance(event, AuctionEnded):
            if event.status == "failed":
                self._epoch_floor = max(self._epoch_floor, event.auction_id.epoch)
            self._auction_done.set()

    async def _record_agreements(self) -> None:
        while True:
            assignment = await self._agreed.get()
            try:
                await self._record(assignment)
            finally:
                self._agreed.task_done()

    async def _record(self, assignment: Assignment) -> None:
        state = self.kb.state
        if state.spec is None:
            return
        facts = agreed_facts(state.mission_id, assignment, state.waypoints, self.drone_id,
                             time.time())
        announcer = min(assignment.members, key=drone_order_key, default=None)
        if announcer == self.drone_id:
            await self.sync.publish(facts)
        else:
            await self.kb.apply(facts)
        self._auction_done.set()
        self._log.info("assignment_recorded", auction_id=str(assignment.auction_id),
                       reason=assignment.reason, route=list(assignment.route(self.drone_id)),
                       members=list(assignment.members), revision=len(assignment.excluded))
