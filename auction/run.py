"""One auction at one drone: its view, its lock-step rounds, and the digest check.

See `auction.core` for the protocol and why it is correct; this module is its per-auction
half. A view is the set of participants this drone has stopped waiting for (`excluded`); it
only grows, and entering a larger view restarts the rounds from scratch with the plugin built
afresh, so the result over a view depends on nothing that happened in a smaller one.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import structlog

from auction.events import AuctionConverged, AuctionEnded, CoreOutput, Send
from auction.messages import AuctionDigest, AuctionMessage, AuctionQuery, Bid, StartAuction
from auction.model import Assignment, sort_drones
from auction.plugin import AuctionContext, AuctionPlugin, BidChoice, ReceivedBid
from auction.spec import Spec, assignment_digest

Phase = Literal["bidding", "agreeing", "agreed", "failed"]


@dataclass(frozen=True)
class CoreConfig:
    """Timeouts (seconds) and bounds. A stalled round or digest wait nudges peers after
    `nudge_s`, then twice as long each time up to `nudge_backoff_max` times it; after
    `round_timeout_s`, plus `round_timeout_per_member_s` per participant (a round closes on
    the slowest of its members, and every member handles every other's bid: 20 members
    sharing a starved CPU answer later than 4 do), plus `round_timeout_per_1000_s` per 1000
    waypoints (a member computes its bid for that long: plant-scale auctions of 3000 passes
    take about a second per round on a desktop core, a few on a companion computer), the
    silent members are excluded; a member unreachable when the auction opened is excluded
    after `absent_grace_s` unless it shows up; the whole auction fails after
    `auction_timeout_s`."""

    nudge_s: float = 1.0
    nudge_backoff_max: float = 4.0
    round_timeout_s: float = 5.0
    round_timeout_per_member_s: float = 0.25
    round_timeout_per_1000_s: float = 5.0
    absent_grace_s: float = 3.0
    auction_timeout_s: float = 120.0
    max_mismatch_retries: int = 2
    max_pending: int = 10_000


def round_timeout(config: CoreConfig, participants: int, waypoints: int) -> float:
    """How long a round (or the digest wait) of an auction of this size may stall before its
    silent members are excluded."""
    return (config.round_timeout_s + config.round_timeout_per_member_s * participants
            + config.round_timeout_per_1000_s * waypoints / 1000)


@dataclass(frozen=True)
class Reauction:
    """Internal: this run saw a disagreement the core must resolve with a new auction."""

    detail: str


RunOutput = CoreOutput | Reauction


class AuctionRun:
    def __init__(
        self, self_id: str, spec: Spec, config: CoreConfig, now: float, reachable: frozenset[str]
    ) -> None:
        self.self_id = self_id
        self.spec = spec
        self.id = spec.auction_id
        self.config = config
        self.started_at = now
        self.phase: Phase = "bidding"
        self.excluded: frozenset[str] = frozenset()
        self.members: tuple[str, ...] = spec.participants
        self.heard_from: set[str] = set()
        self._spec_pushed: set[str] = set()
        self._asks: dict[tuple[str, str, int, tuple[str, ...]], int] = {}
        self.assignment: Assignment | None = None
        self._participant_set = frozenset(spec.participants)
        self._round_timeout_s = round_timeout(config, len(spec.participants),
                                              len(spec.waypoint_ids))
        self._absent = {p: now for p in spec.participants if p != self_id and p not in reachable}
        self._bids: dict[int, dict[str, Bid]] = {}
        self._digests: dict[str, AuctionDigest] = {}
        self._round = 0
        self._round_open = False
        self._stage_since = now
        self._last_nudge = now
        self._nudges = 0
        self._excluded_wire: list[str] = []
        self._plugin: AuctionPlugin | None = None
        self.log = structlog.get_logger("auction").bind(drone_id=self_id, auction_id=str(self.id))

    # ---- state ----------------------------------------------------------------------------

    @property
    def is_member(self) -> bool:
        return self.self_id in self.members

    @property
    def round(self) -> int:
        return self._round

    @property
    def active(self) -> bool:
        return self.phase in ("bidding", "agreeing")

    def has_failed(self) -> bool:
        return self.phase == "failed"

    def heard(self, peer: str) -> None:
        self.heard_from.add(peer)
        self._absent.pop(peer, None)

    def _waiting(self) -> set[str]:
        if self.phase == "bidding":
            got = self._bids.get(self._round, {})
            return {m for m in self.members if m not in got}
        if self.phase == "agreeing":
            return {m for m in self.members if m not in self._digests}
        return set()

    def next_deadline(self) -> float | None:
        if not self.active:
            return None
        c = self.config
        times = [self.started_at + c.auction_timeout_s]
        if self._waiting():
            times.append(max(self._last_nudge, self._stage_since) + self._nudge_gap())
            if self.is_member:
                times.append(self._stage_since + self._round_timeout_s)
        if self.is_member:
            times.extend(since + c.absent_grace_s for p, since in self._absent.items()
                         if p in self.members)
        return min(times)

    # ---- view changes and rounds ----------------------------------------------------------

    def begin(self, now: float) -> list[RunOutput]:
        return self._enter_view(frozenset(), now)

    def _enter_view(self, excluded: frozenset[str], now: float) -> list[RunOutput]:
        if self.phase == "agreed":
            self.log.info("auction_view_grew_after_agreement", excluded=sorted(excluded))
        self.excluded = excluded
        self._excluded_wire = list(sort_drones(excluded))
        self.members = tuple(p for p in self.spec.participants if p not in excluded)
        self._bids, self._digests = {}, {}
        self._round, self._round_open = 0, False
        self._stage_since = self._last_nudge = now
        self._nudges = 0
        self.assignment = None
        if not self.members:
            return self._fail("no members left", now)
        self.phase = "bidding"
        self._plugin = self.spec.plugin(AuctionContext(
            auction_id=self.id,
            self_id=self.self_id,
            members=self.members,
            waypoint_ids=self.spec.waypoint_ids,
            waypoints_enu=self.spec.enu,
            states={m: self.spec.states[m] for m in self.members},
            my_state=self.spec.my_state if self.is_member else None,
            cost=self.spec.cost,
            pass_ends_enu=self.spec.pass_ends,
            sorties=self.spec.start.sorties,
        ))
        if excluded:
            self.log.info("auction_view", excluded=self._excluded_wire, members=len(self.members))
        return self._advance(now)

    def _advance(self, now: float) -> list[RunOutput]:
        out: list[RunOutput] = []
        plugin = self._plugin
        assert plugin is not None
        while self.phase == "bidding":
            if not self._round_open:
                if plugin.check_convergence():
                    out += self._finish(now)
                    break
                if self._round >= plugin.max_rounds():
                    out += self._fail(f"plugin exceeded {plugin.max_rounds()} rounds", now)
                    break
                if self.is_member:
                    bid = self._make_bid(plugin.next_bid())
                    self._bids.setdefault(self._round, {})[self.self_id] = bid
                    out.append(Send(bid))
                self._round_open = True
            got = self._bids.get(self._round, {})
            if len(got) < len(self.members):
                break
            for m in self.members:
                b = got[m]
                index = self.spec.index.get(b.waypoint) if b.waypoint is not None else None
                cost = b.cost if index is not None else None
                plugin.on_bid_received(ReceivedBid(m, b.round, index, cost, b.extra))
            self._round += 1
            self._round_open = False
            self._stage_since = self._last_nudge = now
        self._nudges = 0
        return out

    def _make_bid(self, choice: BidChoice) -> Bid:
        ok = choice.is_valid(len(self.spec.waypoint_ids))
        return Bid(
            auction=self.id, spec=self.spec.hash, excluded=self._excluded_wire,
            round=self._round, bidder=self.self_id,
            waypoint=self.spec.waypoint_ids[choice.waypoint] if ok and choice.waypoint is not None
            else None,
            cost=choice.cost if ok else None, extra=choice.extra,
        )

    def _finish(self, now: float) -> list[RunOutput]:
        assert self._plugin is not None
        alloc = self._plugin.allocation()
        seen = [i for m in self.members for i in alloc.routes.get(m, ())] + list(alloc.unassigned)
        if sorted(seen) != list(range(len(self.spec.waypoint_ids))) or not set(
            alloc.routes) <= set(self.members):
            return self._fail("plugin allocation does not cover every waypoint exactly once", now)
        ids = self.spec.waypoint_ids
        routes = {m: tuple(ids[i] for i in alloc.routes.get(m, ())) for m in self.members}
        unassigned = tuple(ids[i] for i in sorted(alloc.unassigned))
        digest = assignment_digest(
            self.id, spec_hash=self.spec.hash, members=self.members,
            excluded=self._excluded_wire, routes=routes, unassigned=unassigned,
        )
        self.assignment = Assignment(
            auction_id=self.id, routes=routes, unassigned=unassigned, members=self.members,
            excluded=tuple(self._excluded_wire), digest=digest, rounds=self._round,
            reason=self.spec.start.reason,
        )
        self.phase = "agreeing"
        self._stage_since = self._last_nudge = now
        self._nudges = 0
        out: list[RunOutput] = []
        if self.is_member:
            mine = AuctionDigest(auction=self.id, spec=self.spec.hash, excluded=self._excluded_wire,
                                 member=self.self_id, rounds=self._round, digest=digest)
            self._digests[self.self_id] = mine
            out.append(Send(mine))
        return out + self._check_agreement()

    def _check_agreement(self) -> list[RunOutput]:
        assert self.assignment is not None
        for member, d in self._digests.items():
            if d.digest != self.assignment.digest:
                return self._mismatch(member, d.digest)
        if self.phase == "agreeing" and all(m in self._digests for m in self.members):
            self.phase = "agreed"
            self.log.info("auction_agreed", rounds=self._round, members=len(self.members),
                          excluded=self._excluded_wire)
            return [AuctionConverged(self.assignment)]
        return []

    def _mismatch(self, member: str, theirs: str) -> list[RunOutput]:
        assert self.assignment is not None
        self.log.error("auction_digest_mismatch", member=member, theirs=theirs,
                       mine=self.assignment.digest)
        self.phase = "failed"
        return [Reauction(f"{member} reports digest {theirs[:12]}, this drone "
                          f"{self.assignment.digest[:12]}")]

    def fail(self, detail: str, now: float) -> list[RunOutput]:
        return self._fail(detail, now)

    def _fail(self, detail: str, now: float) -> list[RunOutput]:
        self.phase = "failed"
        self.log.warning("auction_failed", detail=detail, after_s=round(now - self.started_at, 3))
        return [AuctionEnded(self.id, "failed", detail)]

    # ---- inputs ---------------------------------------------------------------------------

    def on_message(self, msg: AuctionMessage, sender: str, now: float) -> list[RunOutput]:
        if self.has_failed() or isinstance(msg, StartAuction):
            return []
        asks_spec = isinstance(msg, AuctionQuery) and msg.want_spec
        if not asks_spec and msg.spec != self.spec.hash:
            self.log.error("auction_spec_conflict", sender=sender)
            self.phase = "failed"
            return [Reauction(f"{sender} holds another StartAuction under this auction id")]
        strangers = [p for p in (sender, *msg.excluded) if p not in self._participant_set]
        if strangers:
            self.log.warning("auction_message_rejected", sender=sender, unknown=strangers)
            return []
        if not asks_spec:
            self.heard(sender)
        out: list[RunOutput] = []
        theirs = frozenset(msg.excluded)
        if not theirs <= self.excluded:
            out += self._enter_view(self.excluded | theirs, now)
            if self.has_failed():
                return out
        same_view = theirs == self.excluded
        if isinstance(msg, Bid):
            if same_view:
                out += self._on_bid(msg, now)
        elif isinstance(msg, AuctionDigest):
            if same_view:
                out += self._on_digest(msg)
        else:
            out += self._on_query(msg, sender, same_view)
        return out

    def _on_bid(self, msg: Bid, now: float) -> list[RunOutput]:
        if msg.bidder not in self.members or self.phase != "bidding" or msg.round < self._round:
            return []
        if self.is_member and msg.round > self._round + 1:
            self.log.warning("auction_bid_too_far_ahead", bidder=msg.bidder, round=msg.round,
                             at=self._round)
            return []
        slot = self._bids.setdefault(msg.round, {})
        prev = slot.get(msg.bidder)
        if prev is not None:
            if prev != msg:
                self.log.warning("auction_conflicting_bids", bidder=msg.bidder, round=msg.round)
            return []
        slot[msg.bidder] = msg
        return self._advance(now) if msg.round == self._round else []

    def _on_digest(self, msg: AuctionDigest) -> list[RunOutput]:
        if msg.member not in self.members:
            return []
        prev = self._digests.get(msg.member)
        if prev is not None:
            if prev.digest != msg.digest:
                return self._mismatch(msg.member, msg.digest)
            return []
        self._digests[msg.member] = msg
        if self.assignment is None:
            return []
        return self._check_agreement()

    def _on_query(self, msg: AuctionQuery, sender: str, same_view: bool) -> list[RunOutput]:
        to = frozenset({sender})
        out: list[RunOutput] = []
        if msg.want_spec:
            out.append(Send(self.spec.start, to))
        if not same_view:
            out.append(Send(self._note(), to))
        elif msg.digests:
            out += [Send(self._digests[m], to) for m in msg.missing if m in self._digests]
        else:
            slot = self._bids.get(msg.round, {})
            out += [Send(slot[m], to) for m in msg.missing
                    if m in slot and self._answers(sender, slot[m])]
        return out

    def _answers(self, asker: str, bid: Bid) -> bool:
        """Whether to send `bid` to `asker` for this ask (the n-th ask of `asker` for it that
        reached this drone): this drone's own bid at asks 1, 2, 4, 8 ...; a peer's bid only
        from the one member designated for this ask, a different one at each ask (so a
        designated member that lacks the bid costs one ask). Every query is seen by every
        member and the link is reliable, so a missing bid is late far more often than lost:
        with each member relaying every bid it held to each asker once, 20 members on a
        starved machine sent 73 000 bids in four minutes where an auction needs 20 a round."""
        key = (asker, bid.bidder, bid.round, tuple(bid.excluded))
        n = self._asks[key] = self._asks.get(key, 0) + 1
        if bid.bidder == self.self_id:
            return n & (n - 1) == 0
        relays = [m for m in self.members if m not in (asker, bid.bidder)]
        if self.self_id not in relays:
            return False
        start = sum(map(ord, asker + "/" + bid.bidder))
        return relays[(start + n - 1) % len(relays)] == self.self_id

    def _note(self) -> AuctionQuery:
        """A query carrying this drone's view and position: a peer behind merges into it."""
        return AuctionQuery(
            auction=self.id, spec=self.spec.hash, excluded=self._excluded_wire,
            round=self._round, missing=sorted(self._waiting()), digests=self.phase == "agreeing",
        )

    def on_lost(self, peer: str, now: float) -> list[RunOutput]:
        if self.active and peer in self.members:
            self.log.info("auction_member_lost", peer=peer, phase=self.phase, round=self._round)
            return self._enter_view(self.excluded | {peer}, now)
        return []

    def on_joined(self, peer: str) -> list[RunOutput]:
        self._absent.pop(peer, None)
        if self.phase != "bidding" or peer not in self.members or peer in self.heard_from:
            return []
        to = frozenset({peer})
        mine = [slot[self.self_id] for r, slot in sorted(self._bids.items())
                if self.self_id in slot and r >= self._round - 1]
        return [Send(self.spec.start, to), *(Send(b, to) for b in mine)]

    def on_tick(self, now: float) -> list[RunOutput]:
        if not self.active:
            return []
        c = self.config
        if now >= self.started_at + c.auction_timeout_s:
            return self._fail(f"timed out after {c.auction_timeout_s:g} s", now)
        waiting = self._waiting()
        if self.is_member:
            suspects = {p for p, since in self._absent.items()
                        if p in self.members and now >= since + c.absent_grace_s}
            if waiting and now >= self._stage_since + self._round_timeout_s:
                suspects |= waiting
            if suspects:
                self.log.warning("auction_members_silent", suspects=sorted(suspects),
                                 phase=self.phase, round=self._round)
                return self._enter_view(self.excluded | suspects, now)
        if waiting and now >= max(self._last_nudge, self._stage_since) + self._nudge_gap():
            self._last_nudge = now
            self._nudges += 1
            return self._nudge(waiting)
        return []

    def _nudge_gap(self) -> float:
        """Seconds from the last nudge (or the stage's start) to the next: `nudge_s`, doubling
        with each nudge of the stage up to `nudge_backoff_max` times it. Under load the
        answers are late, not lost, and every nudge is a broadcast plus a StartAuction for
        each silent member: 20 members nudging each other every second flooded the link."""
        return self.config.nudge_s * min(2.0 ** self._nudges, self.config.nudge_backoff_max)

    def _nudge(self, waiting: set[str]) -> list[RunOutput]:
        """Ask everyone for what is missing (any peer may hold and relay it); give this
        drone's bid to members that never spoke in this auction, and the spec once (it may be
        a plant's worth of passes: a member that still lacks it asks for it when the note
        below reaches it)."""
        out: list[RunOutput] = []
        mine = self._bids.get(self._round, {}).get(self.self_id)
        for q in sort_drones(waiting - self.heard_from - {self.self_id}):
            if q not in self._spec_pushed:
                self._spec_pushed.add(q)
                out.append(Send(self.spec.start, frozenset({q})))
            if mine is not None:
                out.append(Send(mine, frozenset({q})))
        out.append(Send(self._note()))
        return out

