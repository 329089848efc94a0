"""Property tests of the sans-IO core over a simulated fleet, for every allocation plugin and
for point and pass plans: random instances, random interleavings across senders, random kills
(the initiator too) at random rounds with the dying drone's traffic cut at random points, and
concurrent or superseding starts. The survivors' result must be the plugin's own allocation
over them, computed in one place (`auction.lockstep`)."""

from __future__ import annotations

import random
from dataclasses import dataclass

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from auction.costs import EuclideanCost
from auction.events import Send, StartLocal
from auction.lockstep import run_lockstep
from auction.messages import AuctionDigest
from auction.model import Assignment, AuctionId, sort_drones
from auction.plugin import AuctionContext
from auction.registry import COSTS, PLUGINS
from auction.sga import greedy_reference
from auction.spec import prepare
from tests.auction.instances import drones, passes, waypoints
from tests.auction.simnet import SimNet

pytestmark = pytest.mark.slow  # no processes, but thousands of simulated auctions: a minute or more

AFTER_AGREEMENT = 10**9  # a kill "round" meaning: once the victim has agreed


@dataclass(frozen=True)
class Scenario:
    n: int
    m: int
    seed: int
    spread: bool
    kills: tuple[tuple[int, int], ...]      # (drone index, round at which it dies; -1 = at once)
    starters: tuple[int, ...]               # drones that start the first auction together
    late_start: tuple[int, int] | None      # (drone index, round of d1's run) for a newer start
    plugin: str = "sga"
    passes: bool = False                    # a plan of passes (and some points)


@st.composite
def scenarios(draw: st.DrawFn, max_n: int = 20, max_m: int = 500, budget: int = 1500,
              plugin: str = "sga", *, passes: bool = False) -> Scenario:
    n = draw(st.integers(1, max_n))
    m = draw(st.integers(0, min(max_m, max(budget // n, 1))))
    victims = draw(st.lists(st.integers(0, n - 1), unique=True, max_size=min(3, n - 1)))
    last = m + 1 if plugin == "sga" else PLUGINS[plugin](_probe()).max_rounds()
    rounds = st.one_of(st.just(-1), st.integers(0, last), st.just(AFTER_AGREEMENT))
    kills = tuple((v, draw(rounds)) for v in victims)
    starters = tuple(draw(st.lists(st.integers(0, n - 1), unique=True, min_size=1, max_size=3)))
    late = draw(st.none() | st.tuples(st.integers(0, n - 1), st.integers(0, max(min(m, last), 1))))
    return Scenario(n, m, draw(st.integers(0, 2**32 - 1)), draw(st.booleans()), kills,
                    starters, late, plugin, passes)


def _probe() -> AuctionContext:
    """A one-drone, no-waypoint context: enough to ask a plugin for its round bound."""
    import numpy as np

    from auction.costs import DroneState

    state = DroneState("d1", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    return AuctionContext(AuctionId(1, "d1"), "d1", ("d1",), (), np.zeros((0, 3)),
                          {"d1": state}, state, EuclideanCost())


def simulate(sc: Scenario) -> SimNet:
    rng = random.Random(sc.seed)
    wps = passes(rng, sc.m) if sc.passes else waypoints(rng, sc.m)
    parts = drones(rng, sc.n, spread=sc.spread)
    ids = [p.id for p in parts]
    net = SimNet(ids, rng)
    for s in sc.starters:
        net.start(ids[s], StartLocal(net.now, wps, parts, reason="initial", plugin=sc.plugin))
    pending = [(ids[v], r) for v, r in sc.kills]
    for victim in [v for v, r in pending if r == -1]:
        net.kill(victim)
    pending = [k for k in pending if k[1] != -1]
    late = sc.late_start

    def trigger(net: SimNet) -> None:
        nonlocal pending, late
        for victim, r in list(pending):
            run = net.cores[victim].current
            if run is None:
                continue
            agreed = run.phase == "agreed"
            if (r == AFTER_AGREEMENT and agreed) or (r != AFTER_AGREEMENT and (
                    run.round >= r or run.phase != "bidding")):
                net.kill(victim)
                pending.remove((victim, r))
        if late is not None:
            who, at = late
            run = net.cores[ids[0]].current
            if ids[who] in net.alive and run is not None and run.round >= at:
                subset = wps[: max(1, len(wps) // 2)] if wps else wps
                net.start(ids[who], StartLocal(net.now, subset, parts, reason="late",
                                               plugin=sc.plugin))
                late = None

    net.run(before_step=trigger)
    return net


def check_assignment_covers(a: Assignment, waypoint_ids: tuple[str, ...]) -> None:
    assigned = [w for r in a.routes.values() for w in r]
    assert len(assigned) == len(set(assigned)), "a waypoint is in two routes"
    assert not set(assigned) & set(a.unassigned)
    assert sorted(assigned + list(a.unassigned)) == sorted(waypoint_ids)
    assert a.unassigned == (), "every test drone can reach every waypoint"


def check_outputs_were_checked(net: SimNet) -> None:
    """No drone outputs an assignment before every member of its view sent that digest."""
    sent_at: dict[tuple[str, str], float] = {}
    for i in net.ids:
        for t, out in net.logs[i].outputs:
            if isinstance(out, Send) and isinstance(out.message, AuctionDigest):
                sent_at.setdefault((i, out.message.digest), t)
    for i in net.ids:
        for t, a in net.logs[i].converged():
            for m in a.members:
                assert sent_at.get((m, a.digest), float("inf")) <= t, (
                    f"{i} output {a.auction_id} before {m} sent its digest")


def check(net: SimNet) -> None:
    check_outputs_were_checked(net)
    survivors = net.survivors()
    adopted = [s for i in survivors for s in net.logs[i].started()]
    if not adopted:
        return  # every start died with its initiator before reaching anyone
    best = adopted[0].auction_id
    for s in adopted:
        if s.auction_id.supersedes(best):
            best = s.auction_id
    finals = net.final_assignments()
    for i, a in finals.items():
        assert a is not None, f"{i} never converged: {net.logs[i].ended()}"
        assert a.auction_id == best, f"{i} ended on {a.auction_id}, not {best}"
    digests = {a.digest for a in finals.values() if a is not None}
    assert len(digests) == 1, "survivors disagree"
    final = next(a for a in finals.values() if a is not None)
    run = net.cores[survivors[0]].current
    assert run is not None and run.id == best
    check_assignment_covers(final, run.spec.waypoint_ids)
    # A dead drone may keep a route only if every survivor had agreed before it heard of it.
    for dead in set(final.members) - set(survivors):
        for i in survivors:
            first = min(t for t, a in net.logs[i].converged() if a.digest == final.digest)
            assert first <= net.logs[i].lost_seen[dead], f"{i} knew {dead} was lost yet kept it"
    # The result is the plugin's own allocation over the final members, computed centrally
    # (for sga also the paper's rule as written out in greedy_reference).
    spec = prepare(run.spec.start, survivors[0], None, PLUGINS, COSTS)
    ids = spec.waypoint_ids
    ref = run_lockstep(PLUGINS[spec.start.plugin], spec, final.members).allocation
    assert {m: tuple(ids[i] for i in r) for m, r in ref.routes.items()} == dict(final.routes)
    if spec.start.plugin == "sga":
        paper = greedy_reference({m: spec.states[m] for m in final.members}, spec.ends,
                                 EuclideanCost())
        assert paper.routes == ref.routes
    assert final.members == sort_drones(final.members)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenarios())
def test_survivors_agree_on_an_exactly_once_allocation(sc: Scenario) -> None:
    check(simulate(sc))


@settings(max_examples=2, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenarios(max_n=20, max_m=500, budget=10_000).filter(lambda s: s.n * s.m >= 2000))
def test_large_fleets_agree_too(sc: Scenario) -> None:
    check(simulate(sc))


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenarios(max_n=10, max_m=120, budget=600, plugin="minmax"))
def test_minmax_survivors_agree_on_an_exactly_once_allocation(sc: Scenario) -> None:
    check(simulate(sc))


@settings(max_examples=2, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenarios(max_n=20, max_m=400, budget=4000, plugin="minmax").filter(
    lambda s: s.n * s.m >= 1500))
def test_minmax_large_fleets_agree_too(sc: Scenario) -> None:
    check(simulate(sc))


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenarios(max_n=8, max_m=60, budget=300, plugin="minmax", passes=True))
def test_minmax_survivors_agree_on_an_exactly_once_allocation_of_passes(sc: Scenario) -> None:
    check(simulate(sc))


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenarios(max_n=8, max_m=80, budget=400, passes=True))
def test_sga_survivors_agree_on_an_exactly_once_allocation_of_passes(sc: Scenario) -> None:
    check(simulate(sc))


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(["sga", "minmax"]).flatmap(lambda p: scenarios(max_n=8, max_m=60,
                                                                      plugin=p)))
def test_same_inputs_give_same_outputs(sc: Scenario) -> None:
    a, b = simulate(sc), simulate(sc)
    assert a.final_assignments() == b.final_assignments()
    assert (a.sent, a.delivered, a.now) == (b.sent, b.delivered, b.now)
    for i in a.ids:
        assert a.logs[i].outputs == b.logs[i].outputs
