"""Scenario tests of the sans-IO core: each pins one protocol rule with a constructed schedule."""

from __future__ import annotations

import itertools
import random

import pytest
from structlog.testing import capture_logs

from auction.core import AuctionCore, CoreConfig
from auction.costs import EuclideanCost
from auction.events import (
    AuctionConverged,
    AuctionEnded,
    PeerJoined,
    Received,
    Send,
    StartLocal,
    Tick,
)
from auction.messages import AuctionDigest, AuctionQuery, Bid, StartAuction
from auction.model import Assignment, AuctionId, Participant
from auction.registry import COSTS, PLUGINS
from auction.sga import greedy_reference
from auction.spec import prepare
from tests.auction.instances import ORIGIN, drones, offset, waypoints
from tests.auction.simnet import SimNet


def fleet(n: int, m: int, seed: int = 1, **kw: object) -> tuple[SimNet, StartLocal]:
    rng = random.Random(seed)
    wps, parts = waypoints(rng, m), drones(rng, n, spread=True)
    net = SimNet([p.id for p in parts], rng, **kw)  # type: ignore[arg-type]
    return net, StartLocal(0.0, wps, parts, reason="initial", plugin="sga")


def agreed(net: SimNet) -> Assignment:
    finals = net.final_assignments()
    assert all(a is not None for a in finals.values()), {i: net.logs[i].ended() for i in finals}
    digests = {a.digest for a in finals.values() if a is not None}
    assert len(digests) == 1, "survivors disagree"
    final = next(iter(finals.values()))
    assert final is not None
    return final


def reference(net: SimNet, final: Assignment) -> dict[str, tuple[str, ...]]:
    run = net.cores[net.survivors()[0]].current
    assert run is not None
    spec = prepare(run.spec.start, "x", None, PLUGINS, COSTS)
    ref = greedy_reference({m: spec.states[m] for m in final.members}, spec.enu, EuclideanCost())
    return {d: tuple(spec.waypoint_ids[i] for i in r) for d, r in ref.routes.items()}


def mute(net: SimNet, drone: str) -> None:
    """`drone` stays alive but says nothing more and hears nothing queued: no loss notice
    ever comes."""
    net.alive.discard(drone)
    for key in [k for k in net.links if drone in k]:
        net.links[key].clear()


def bid_queued(src: str, dst: str, rnd: int):  # type: ignore[no-untyped-def]
    return lambda net: any(isinstance(m, Bid) and m.round == rnd and m.bidder == src
                           for m in net.queued(src, dst))


def test_a_bid_that_reached_only_some_peers_before_its_bidder_died_changes_nothing() -> None:
    net, start = fleet(4, 20)
    net.start("d1", start)
    net.step_until(bid_queued("d3", "d2", 5))
    q = net.queued("d3", "d2")
    q.remove(next(m for m in q if isinstance(m, Bid) and m.round == 5))
    net.kill("d3", cut=False)  # d1 and d4 still get d3's round-5 bid; d2 never does
    net.run()
    final = agreed(net)
    assert "d3" in final.excluded
    assert dict(final.routes) == reference(net, final)


def test_the_initiator_lost_right_after_starting_changes_nothing_for_the_others() -> None:
    net, start = fleet(5, 25)
    net.start("d1", start)
    net.links[("d1", "d4")].clear()  # only d2 and d3 ever get the StartAuction
    net.links[("d1", "d5")].clear()
    net.kill("d1", cut=False)
    net.run()
    final = agreed(net)
    assert final.auction_id.initiator == "d1" and final.excluded == ("d1",)
    assert set(net.final_assignments()) == {"d2", "d3", "d4", "d5"}
    assert dict(final.routes) == reference(net, final)


def test_a_participant_that_missed_the_start_asks_a_peer_for_it() -> None:
    net, start = fleet(3, 10)
    net.start("d1", start)
    net.links[("d1", "d3")].popleft()  # d3 never sees the StartAuction from d1
    net.run()
    final = agreed(net)
    assert final.members == ("d1", "d2", "d3")
    asks = [o for _, o in net.logs["d3"].outputs
            if isinstance(o, Send) and isinstance(o.message, AuctionQuery) and o.message.want_spec]
    assert asks, "d3 should have asked for the StartAuction"


def test_a_member_cut_off_for_a_while_is_pushed_the_start_once_and_still_takes_part() -> None:
    """The StartAuction may carry a plant's passes: stalled peers push it to a silent member
    once, not at every nudge; the member asks for it when their notes reach it."""
    net, start = fleet(3, 10, config=CoreConfig(nudge_s=0.5, nudge_backoff_max=1.0))
    net.start("d1", start)
    blackout_s = 3.0

    def cut_d3(net: SimNet) -> None:
        if net.now < blackout_s:
            for src in ("d1", "d2"):
                net.queued(src, "d3").clear()

    net.run(before_step=cut_d3)
    final = agreed(net)
    assert final.members == ("d1", "d2", "d3")
    for src in ("d1", "d2"):
        pushed = [t for t, o in net.logs[src].outputs if t < blackout_s and isinstance(o, Send)
                  and isinstance(o.message, StartAuction) and o.to == frozenset({"d3"})]
        nudges = [t for t, o in net.logs[src].outputs if t < blackout_s and isinstance(o, Send)
                  and isinstance(o.message, AuctionQuery) and o.to is None]
        assert len(nudges) >= 3 and len(pushed) <= 1, (src, pushed, nudges)


def test_a_stalled_drone_nudges_after_1_2_4_4_s() -> None:
    config = CoreConfig(nudge_s=1.0, nudge_backoff_max=4.0, round_timeout_s=30.0,
                        round_timeout_per_member_s=0.0)
    net, start = fleet(3, 4, config=config)
    net.start("d1", start)
    mute(net, "d3")
    net.run()
    assert agreed(net).excluded == ("d3",)
    nudges = [t for t, o in net.logs["d1"].outputs
              if isinstance(o, Send) and isinstance(o.message, AuctionQuery) and o.to is None]
    gaps = [round(b - a, 2) for a, b in itertools.pairwise(nudges)]
    assert gaps[:4] == [2.0, 4.0, 4.0, 4.0]


def test_a_peer_s_bid_is_relayed_by_one_member_per_ask_a_drone_s_own_at_asks_1_2_4() -> None:
    rng = random.Random(1)
    wps, parts = waypoints(rng, 4), drones(rng, 4, spread=True)
    cores = {p.id: AuctionCore(p.id) for p in parts}
    for me, core in cores.items():
        for other in cores:
            if other != me:
                core.handle(PeerJoined(0.0, other))
    opened = cores["d1"].handle(StartLocal(0.0, wps, parts, reason="t", plugin="sga"))
    start = next(o.message for o in opened if isinstance(o, Send)
                 and isinstance(o.message, StartAuction))
    bid4 = next(o.message for o in cores["d4"].handle(Received(0.0, start, "d1"))
                if isinstance(o, Send) and isinstance(o.message, Bid))
    for holder in ("d2", "d3"):  # each holds its own bid and d4's, not d1's
        cores[holder].handle(Received(0.0, start, "d1"))
        cores[holder].handle(Received(0.0, bid4, "d4"))
    ask = AuctionQuery(auction=start.auction, spec=start.spec_hash(), round=0,
                       missing=["d2", "d3", "d4"])
    sent: dict[str, list[list[str]]] = {"d2": [], "d3": []}
    for n in range(1, 6):
        for holder, answers in sent.items():
            out = cores[holder].handle(Received(float(n), ask, "d1"))
            answers.append([o.message.bidder for o in out if isinstance(o, Send)
                            and isinstance(o.message, Bid)])
    for holder, asks in sent.items():
        own = [i + 1 for i, bidders in enumerate(asks) if holder in bidders]
        assert own == [1, 2, 4], (holder, asks)
    relays = [[h for h in sent if "d4" in sent[h][i]] for i in range(5)]
    assert all(len(r) == 1 for r in relays), relays
    assert relays[0] != relays[1], "the designated relay changes from one ask to the next"


def test_a_late_joiner_is_sent_the_auction_and_takes_part() -> None:
    rng = random.Random(4)
    wps, parts = waypoints(rng, 12), drones(rng, 3, spread=True)
    cores = {p.id: AuctionCore(p.id) for p in parts}
    out = cores["d1"].handle(PeerJoined(0.0, "d2"))
    out = cores["d2"].handle(PeerJoined(0.0, "d1"))
    out = cores["d1"].handle(StartLocal(0.0, wps, parts, plugin="sga"))
    assert not any(isinstance(o, Send) and o.to == frozenset({"d3"}) for o in out)
    out = cores["d1"].handle(PeerJoined(0.5, "d3"))
    pushed = [o.message for o in out if isinstance(o, Send) and o.to == frozenset({"d3"})]
    assert isinstance(pushed[0], StartAuction) and any(isinstance(m, Bid) for m in pushed)


def test_an_unreachable_participant_is_excluded_after_the_grace_and_the_auction_ends() -> None:
    config = CoreConfig(absent_grace_s=2.0, round_timeout_s=30.0)
    net, start = fleet(3, 8, config=config, absent={"d3"})
    net.start("d1", start)
    net.run()
    final = agreed(net)
    assert final.excluded == ("d3",)
    assert net.now >= 2.0


def test_a_silent_member_is_excluded_after_the_round_timeout() -> None:
    net, start = fleet(3, 8, config=CoreConfig(round_timeout_s=4.0, round_timeout_per_1000_s=0.0,
                                               nudge_s=1.0))
    net.start("d1", start)
    net.step_until(bid_queued("d2", "d1", 3))
    mute(net, "d3")
    net.run()
    final = agreed(net)
    assert final.excluded == ("d3",) and net.now >= 4.0
    nudges = [o for _, o in net.logs["d1"].outputs
              if isinstance(o, Send) and isinstance(o.message, AuctionQuery)]
    assert nudges, "a stalled drone asks before it gives up"


def test_a_larger_auction_waits_longer_for_a_silent_member() -> None:
    """12 members: the round timeout is 4 s + 0.5 s per member, so a member mute since its
    round opened is still waited for after 9 s and excluded by 10.5 s."""
    config = CoreConfig(round_timeout_s=4.0, round_timeout_per_member_s=0.5,
                        round_timeout_per_1000_s=0.0, nudge_s=2.0)
    net, start = fleet(12, 2, config=config, roundtrip=False)
    net.start("d1", start)
    net.step_until(bid_queued("d2", "d1", 1))
    mute(net, "d12")
    stalled_at = net.now
    net.step_until(lambda n: n.now >= stalled_at + 9.0)
    run = net.cores["d1"].current
    assert run is not None and run.active and run.excluded == frozenset()
    net.run()
    final = agreed(net)
    assert final.excluded == ("d12",) and net.now <= stalled_at + 10.5


def test_every_wait_ends_an_auction_that_cannot_progress_fails_after_its_timeout() -> None:
    core = AuctionCore("d1", config=CoreConfig(auction_timeout_s=10.0, round_timeout_s=100.0))
    rng = random.Random(2)
    parts = drones(rng, 2, spread=True)
    core.handle(PeerJoined(0.0, "d2"))
    core.handle(StartLocal(0.0, waypoints(rng, 5), parts, plugin="sga"))
    deadline = core.next_deadline()
    assert deadline is not None and deadline <= 10.0
    out: list[object] = []
    now = 0.0
    while (d := core.next_deadline()) is not None:
        now = d
        out += core.handle(Tick(now))
    ended = [o for o in out if isinstance(o, AuctionEnded)]
    assert ended and ended[0].status == "failed" and "timed out" in ended[0].detail
    assert now == pytest.approx(10.0)


def test_a_digest_mismatch_is_logged_and_re_auctioned_not_kept() -> None:
    net, start = fleet(3, 6)
    net.start("d1", start)
    net.step_until(lambda n: any(isinstance(m, AuctionDigest) for m in n.queued("d2", "d1")))
    q = net.queued("d2", "d1")
    real = next(m for m in q if isinstance(m, AuctionDigest))
    q[q.index(real)] = AuctionDigest(auction=real.auction, spec=real.spec,
                                     excluded=real.excluded, member="d2", rounds=real.rounds,
                                     digest="0" * 64)
    with capture_logs() as logs:
        net.run()
    assert any(e["event"] == "auction_digest_mismatch" and e["log_level"] == "error"
               for e in logs)
    final = agreed(net)
    assert final.auction_id.epoch == 2
    assert [a.auction_id.epoch for _, a in net.logs["d1"].converged()] == [2]
    ended = net.logs["d1"].ended()
    assert ended and ended[0].superseded_by is not None and "disagreement" in ended[0].detail


def test_two_starts_at_once_collapse_into_the_lower_initiators_auction() -> None:
    net, start = fleet(4, 10)
    net.start("d3", start)
    net.start("d2", start)
    net.run()
    final = agreed(net)
    assert final.auction_id.initiator == "d2" and final.auction_id.epoch == 1
    ended = net.logs["d3"].ended()
    assert [e.status for e in ended] == ["superseded"]


def test_a_newer_epoch_supersedes_a_running_auction() -> None:
    net, start = fleet(3, 12)
    net.start("d1", start)
    net.step_until(bid_queued("d1", "d2", 4))
    net.start("d3", StartLocal(net.now, start.waypoints[:5], start.participants, reason="again",
                                 plugin="sga"))
    net.run()
    final = agreed(net)
    assert final.auction_id.epoch == 2 and final.auction_id.initiator == "d3"
    assert sorted(final.waypoint_ids) == sorted(w.id for w in start.waypoints[:5])


def test_a_drone_still_on_an_older_auction_is_told_of_the_newer_one() -> None:
    rng = random.Random(3)
    wps, parts = waypoints(rng, 4), drones(rng, 2, spread=False)
    d1 = AuctionCore("d1", min_epoch=6)
    d1.handle(PeerJoined(0.0, "d2"))
    d1.handle(StartLocal(0.0, wps, parts, plugin="sga"))
    old = StartAuction(auction=AuctionId(2, "d2"), origin=(*ORIGIN, 0.0), waypoints=wps,
                       participants=parts)
    out = d1.handle(Received(0.1, old, "d2"))
    told = [o for o in out if isinstance(o, Send)]
    assert len(told) == 1 and told[0].to == frozenset({"d2"})
    assert isinstance(told[0].message, StartAuction) and told[0].message.auction.epoch == 7


def test_no_waypoints_and_a_single_drone_converge_at_once() -> None:
    rng = random.Random(5)
    for m, n in ((0, 3), (7, 1)):
        parts = drones(rng, n, spread=True)
        core = AuctionCore("d1")
        for p in parts[1:]:
            core.handle(PeerJoined(0.0, p.id))
        out = core.handle(StartLocal(0.0, waypoints(rng, m), parts, plugin="sga"))
        if n == 1:
            got = [o for o in out if isinstance(o, AuctionConverged)]
            assert got and len(got[0].assignment.route("d1")) == m
        else:
            assert core.current is not None and core.current.phase == "agreeing"


def test_bad_peer_messages_are_rejected_without_harm() -> None:
    net, start = fleet(2, 5)
    net.start("d1", start)
    run = net.cores["d1"].current
    assert run is not None
    stranger = Bid(auction=run.id, spec=run.spec.hash, excluded=["zz"], round=0, bidder="d2",
                   waypoint="w0", cost=1.0)
    other_spec = Bid(auction=run.id, spec="f" * 16, excluded=[], round=0, bidder="d2",
                     waypoint="w0", cost=1.0)
    with capture_logs() as logs:
        assert net.cores["d1"].handle(Received(0.0, stranger, "d2")) == []
    assert any(e["event"] == "auction_message_rejected" for e in logs)
    out = net.cores["d1"].handle(Received(0.0, other_spec, "d2"))
    assert any(isinstance(o, AuctionEnded) and o.superseded_by is not None for o in out)


def test_a_bid_for_an_unknown_waypoint_counts_as_a_decline_everywhere() -> None:
    net, start = fleet(3, 6)
    net.start("d1", start)
    net.step_until(bid_queued("d2", "d3", 2))
    for dst in ("d1", "d3"):
        q = net.queued("d2", dst)
        bid = next(m for m in q if isinstance(m, Bid) and m.round == 2)
        q[q.index(bid)] = Bid(auction=bid.auction, spec=bid.spec, excluded=bid.excluded,
                              round=2, bidder="d2", waypoint="nope", cost=0.0)
    run = net.cores["d2"].current
    assert run is not None
    run._bids[2]["d2"] = Bid(auction=run.id, spec=run.spec.hash, excluded=[], round=2,
                             bidder="d2", waypoint="nope", cost=0.0)
    net.run()
    agreed(net)


def test_energy_aware_cost_declines_what_a_drone_cannot_reach_and_reports_it() -> None:
    near = offset(50, 50)
    far = offset(2500, 0)
    from auction.model import Waypoint

    wps = [Waypoint("near", *near, 10.0), Waypoint("far", *far, 10.0)]
    # 50 % battery, 25 % reserve, 600 s at 8 m/s: 1200 m of range; far needs ~5 km round trip
    parts = [Participant("d1", *ORIGIN, battery_pct=50.0, endurance_s=600.0),
             Participant("d2", *ORIGIN, battery_pct=40.0, endurance_s=600.0)]
    net = SimNet(["d1", "d2"], random.Random(0))
    net.start("d1", StartLocal(0.0, wps, parts, cost="energy", plugin="sga"))
    net.run()
    final = agreed(net)
    assert final.unassigned == ("far",)
    assert [w for r in final.routes.values() for w in r] == ["near"]
