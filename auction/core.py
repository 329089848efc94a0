"""The sans-IO auction core: one drone's side of the distributed Auction Behavior.

`AuctionCore.handle(input) -> [output]` is the whole interface (like h11: no sockets, no
asyncio, no clock; `now` comes with every input). Inputs: StartLocal, Received(message),
PeerJoined, PeerLost, Tick, Abort. Outputs: Send(message, to), AuctionStarted, AuctionConverged
(the agreed Assignment), AuctionEnded. Same inputs, same outputs.

Protocol
--------
* StartAuction(id=(epoch, initiator, stamp), waypoints, participants, plugin, cost, origin)
  opens an auction. Every drone runs at most one auction: the one of highest priority it
  knows (newer epoch, then lower initiator id, then newer stamp). A new epoch is one more than
  the highest this drone has seen, so drones reacting to one event start the same epoch and
  the lower initiator id wins: concurrent starts collapse into one auction, with no election.
* The auction runs in views. A view is the set of participants a drone no longer waits for
  (`excluded`, lost or silent). Views only grow and every message carries its sender's view;
  a drone that sees a view with someone it still waits for merges it (set union) and restarts
  the rounds from round 0 in the merged view. So all drones that can talk end in one view.
* Within a view, rounds are lock-step: in round r each member broadcasts one Bid (computed by
  the plugin); a drone closes round r only when it holds round-r bids of *every* member, then
  feeds them to the plugin in member order. When the plugin converges, each member broadcasts
  an AuctionDigest (SHA-256 of the assignment) and a drone outputs the assignment only when it
  holds an equal digest from every member of its view.
* Recovery: a drone that gets a message for an auction it does not know buffers it and asks
  the sender for the StartAuction (AuctionQuery want_spec). A stalled drone broadcasts a query
  naming what it misses; any drone holding it, from the member itself or relayed, sends it.
  A participant that joins late is sent the StartAuction and the current bid.

Why it is correct
-----------------
Agreement. Within one view the allocation is a deterministic function of the StartAuction and
the sequence of rounds, each round being one bid per member (a bidder sends one bid per round;
a second, different one is logged and ignored). A drone outputs an assignment for view V only
when every member of V has sent a digest for V, so every member completed every round of V,
holding every member's bid of every round: no round of V was closed by anyone with a bid that
another member lacked. Two outputs for the same view are therefore equal, and the digests check
it: a differing digest (a bug, two StartAuctions under one id, an equivocating bidder) is
logged as an error and answered with a new auction (next epoch, same waypoints, `attempt`+1,
bounded by `max_mismatch_retries`), never kept.

A bidder that dies mid-round. Say d3 dies after its round-5 bid reached d1 but not d2. d1 may
close round 5 and bid in round 6; d2 cannot close round 5. Both learn that d3 is lost (or d2
times out on it), add d3 to their view and restart in it; whichever learns first, the other
adopts the larger view from its next message. Nothing decided with d3's partial bid survives:
no drone could have output an assignment for the old view without d3's digest. The result is
the plugin's allocation over the survivors, the same as if d3 had never taken part (the tests
check exactly this against a centralized run over the survivors). d3's bid may also reach d2
relayed by d1 before d2 learns of the loss; then d2 closes the round as d1 did, which is fine
for the same reason.

Losses after agreement. A drone that has agreed ignores later losses: they are new events
for the caller (the agent re-auctions a lost drone's remaining waypoints). If a member was lost
while some drones had agreed and others not, the latter restart in the larger view and the
former adopt it from their messages: an agreed assignment can be revised, only by a larger
view of the same auction (at most once per participant); every drone's latest assignment ends
up the same. An assignment still names a lost drone only if every survivor had agreed before
learning of the loss: then it is an ordinary loss after allocation.

No permanent auctioneer. The initiator's only special act is sending the StartAuction; after
that it is a member like the others, and its loss is handled like any member's. Any drone
holding the StartAuction serves it to others on request, so it survives its initiator.

Termination. A view has at most `plugin.max_rounds()` rounds (M + 1 for `sga`), each closes
or, after its timeout (`round_timeout_s` and more for more members and more waypoints,
nudging every `nudge_s`), excludes its silent members; the digest wait is bounded the same
way; a view can grow at most once per participant; and the whole auction fails after
`auction_timeout_s`. An empty view fails. Every path ends in
AuctionConverged or AuctionEnded. Safety never depends on the failure detector: a wrong
suspicion excludes a live drone (which then only observes) but cannot split the assignment.

Limits. A network partition lets each side agree on its own view (each excludes the other):
the caller resolves it on reconnection. Bidders are trusted fleet members (messages are
authenticated by SwarmLink); a lying bidder is detected only if it makes digests differ.
"""

from __future__ import annotations

import math

import structlog

from auction.events import (
    Abort,
    AuctionEnded,
    AuctionStarted,
    CoreInput,
    CoreOutput,
    PeerJoined,
    PeerLost,
    Received,
    Send,
    StartLocal,
    Tick,
)
from auction.messages import AuctionQuery, StartAuction
from auction.model import Assignment, AuctionId, Participant
from auction.plugin import CostRegistry, PluginRegistry
from auction.registry import COSTS, PLUGINS
from auction.run import AuctionRun, CoreConfig, Reauction, RunOutput
from auction.spec import default_origin, prepare, validated

__all__ = ["AuctionCore", "CoreConfig"]


class AuctionCore:
    """The auction protocol for one drone (`self_id`); see the module docstring."""

    def __init__(
        self,
        self_id: str,
        *,
        config: CoreConfig | None = None,
        plugins: PluginRegistry | None = None,
        costs: CostRegistry | None = None,
        min_epoch: int = 0,
    ) -> None:
        self.self_id = self_id
        self.config = config or CoreConfig()
        self.max_epoch = min_epoch
        self._plugins = PLUGINS if plugins is None else plugins
        self._costs = COSTS if costs is None else costs
        self._run: AuctionRun | None = None
        self._pending: dict[AuctionId, list[tuple[float, Received]]] = {}
        self._pending_count = 0
        self._asked: dict[AuctionId, float] = {}
        self._told: set[tuple[str, AuctionId]] = set()
        self._reachable: set[str] = set()
        self.log = structlog.get_logger("auction").bind(drone_id=self_id)

    # ---- what the caller may look at ------------------------------------------------------

    @property
    def current(self) -> AuctionRun | None:
        """The auction this drone is in (or last was in)."""
        return self._run

    @property
    def assignment(self) -> Assignment | None:
        """The current auction's agreed assignment, if it has one."""
        run = self._run
        return run.assignment if run is not None and run.phase == "agreed" else None

    def next_deadline(self) -> float | None:
        """When to deliver the next Tick at the latest (None: nothing is waiting)."""
        return self._run.next_deadline() if self._run is not None else None

    # ---- the one entry point --------------------------------------------------------------

    def handle(self, event: CoreInput) -> list[CoreOutput]:
        run_out: list[RunOutput]
        if isinstance(event, StartLocal):
            run_out = self._start_local(event)
        elif isinstance(event, Received):
            run_out = self._received(event)
        elif isinstance(event, PeerLost):
            self._reachable.discard(event.peer)
            run_out = self._run.on_lost(event.peer, event.now) if self._run else []
        elif isinstance(event, PeerJoined):
            self._reachable.add(event.peer)
            run_out = self._run.on_joined(event.peer) if self._run else []
        elif isinstance(event, Abort):
            run = self._run
            run_out = run.fail(event.detail, event.now) if run is not None and run.active else []
        else:
            run_out = self._tick(event)
        return self._settle(run_out, event.now)

    def _settle(self, run_out: list[RunOutput], now: float) -> list[CoreOutput]:
        out: list[CoreOutput] = []
        for item in run_out:
            if isinstance(item, Reauction):
                out += self._settle(self._reauction(item.detail, now), now)
            else:
                out.append(item)
        return out

    # ---- starting and adopting auctions ---------------------------------------------------

    def _start_local(self, ev: StartLocal) -> list[RunOutput]:
        """Raises ValueError for a bad request (the caller's input, not a peer's)."""
        if ev.plugin not in self._plugins:
            known = sorted(self._plugins)
            raise ValueError(f"unknown auction plugin {ev.plugin!r} (known: {known})")
        if ev.cost not in self._costs:
            raise ValueError(f"unknown cost function {ev.cost!r} (known: {sorted(self._costs)})")
        epoch = self.max_epoch + 1 if ev.epoch is None else ev.epoch
        start = validated(StartAuction(
            auction=AuctionId(epoch, self.self_id, ev.stamp),
            reason=ev.reason, plugin=ev.plugin, cost=ev.cost,
            origin=ev.origin or default_origin(ev.waypoints, ev.participants),
            waypoints=list(ev.waypoints), participants=list(ev.participants),
            sorties=ev.sorties,
        ))
        run = self._run
        if run is not None and not start.auction.supersedes(run.id):
            self.log.info("auction_start_yields", auction_id=str(start.auction), to=str(run.id))
            return [AuctionEnded(start.auction, "superseded", f"{run.id} takes precedence",
                                 run.id)]
        return [Send(start), *self._adopt(start, None, ev.now, None)]

    def _adopt(
        self, start: StartAuction, sender: str | None, now: float, my_state: Participant | None
    ) -> list[RunOutput]:
        aid = start.auction
        run = self._run
        self.max_epoch = max(self.max_epoch, aid.epoch)
        if run is not None and not aid.supersedes(run.id):
            if aid == run.id:
                if sender is not None:
                    run.heard(sender)
                if start.spec_hash() != run.spec.hash:
                    self.log.error("auction_spec_conflict", auction_id=str(aid), sender=sender)
                    return self._reauction("two StartAuctions under one auction id", now)
                return []
            return self._tell_newer(sender, aid)
        try:
            spec = prepare(start, self.self_id, my_state, self._plugins, self._costs)
        except ValueError as exc:
            self.log.warning("auction_rejected", auction_id=str(aid), sender=sender, error=str(exc))
            return []
        out: list[RunOutput] = []
        if run is not None and run.active:
            out.append(AuctionEnded(run.id, "superseded", f"superseded by {aid}", aid))
        new = AuctionRun(self.self_id, spec, self.config, now, frozenset(self._reachable))
        self._run = new
        self._told.clear()
        self.log.info("auction_started", auction_id=str(aid), reason=start.reason,
                      waypoints=len(start.waypoints), participants=len(spec.participants),
                      member=self.self_id in spec.participants)
        out.append(AuctionStarted(aid, start.reason, spec.waypoint_ids, spec.participants,
                                  start.plugin))
        if sender is not None:
            new.heard(sender)
        out += new.begin(now)
        for _, ev in self._pending.pop(aid, []):
            out += new.on_message(ev.message, ev.sender, ev.now)
        for stale in [a for a in self._pending if not a.supersedes(aid)]:
            del self._pending[stale]
        self._asked = {a: t for a, t in self._asked.items() if a.supersedes(aid)}
        self._pending_count = sum(len(v) for v in self._pending.values())
        return out

    def _received(self, ev: Received) -> list[RunOutput]:
        msg = ev.message
        if isinstance(msg, StartAuction):
            return self._adopt(msg, ev.sender, ev.now, ev.my_state)
        aid = msg.auction
        run = self._run
        if run is not None and aid == run.id:
            return run.on_message(msg, ev.sender, ev.now)
        if run is not None and not aid.supersedes(run.id):
            return self._tell_newer(ev.sender, aid) if isinstance(msg, AuctionQuery) else []
        if isinstance(msg, AuctionQuery) and msg.want_spec:
            return []
        if self._pending_count < self.config.max_pending:
            self._pending.setdefault(aid, []).append((ev.now, ev))
            self._pending_count += 1
        if ev.now < self._asked.get(aid, -math.inf) + self.config.nudge_s:
            return []
        self._asked[aid] = ev.now
        return [Send(AuctionQuery(auction=aid, want_spec=True), frozenset({ev.sender}))]

    def _tell_newer(self, sender: str | None, old: AuctionId) -> list[RunOutput]:
        """A peer still speaks of an older auction: send it ours, once."""
        run = self._run
        if sender is None or run is None or (sender, old) in self._told:
            return []
        self._told.add((sender, old))
        return [Send(run.spec.start, frozenset({sender}))]

    def _reauction(self, detail: str, now: float) -> list[RunOutput]:
        """Disagreement: start the same allocation again in a new epoch (bounded)."""
        run = self._run
        assert run is not None
        old = run.spec.start
        if old.attempt >= self.config.max_mismatch_retries:
            return run.fail(f"no agreement after {old.attempt + 1} attempts: {detail}", now)
        run.phase = "failed"
        start = validated(StartAuction(
            auction=AuctionId(self.max_epoch + 1, self.self_id, old.auction.stamp),
            attempt=old.attempt + 1, reason=old.reason, plugin=old.plugin, cost=old.cost,
            origin=old.origin, waypoints=old.waypoints,
            participants=[p for p in old.participants if p.id not in run.excluded],
            sorties=old.sorties,
        ))
        ended = AuctionEnded(run.id, "failed", f"disagreement ({detail}); re-auctioned",
                             start.auction)
        return [ended, Send(start), *self._adopt(start, None, now, None)]

    def _tick(self, ev: Tick) -> list[RunOutput]:
        horizon = ev.now - self.config.auction_timeout_s
        for aid in [a for a, msgs in self._pending.items() if msgs[-1][0] < horizon]:
            self._pending_count -= len(self._pending.pop(aid))
        return self._run.on_tick(ev.now) if self._run is not None else []

