"""The Auction Behavior over real Zenoh: one process per drone on loopback (N=5, M=30), with
the paper's rule (`sga`, checked against greedy_reference) and the default (`minmax`, checked
against the same plugin computed in one place)."""

from __future__ import annotations

import json

import pytest

from auction.costs import EuclideanCost
from auction.lockstep import run_lockstep
from auction.messages import StartAuction
from auction.model import AuctionId, Participant, Waypoint
from auction.registry import COSTS, PLUGINS
from auction.sga import greedy_reference
from auction.spec import default_origin, prepare
from auctionlab.runner import RunRequest, RunResult, fleet_at, run_auction_offline
from ground.pv_layout import pv_plant_layout
from tests.support import ProcessGroup

pytestmark = pytest.mark.slow

WAYPOINTS = tuple(p.to_auction(20.0) for p in pv_plant_layout(30, seed=7))
LAUNCH = (min(w.lat for w in WAYPOINTS), min(w.lon for w in WAYPOINTS))
DRONES = fleet_at(LAUNCH, 5)


def sga_over(members: list[str], wps: tuple[Waypoint, ...] = WAYPOINTS,
             parts: tuple[Participant, ...] = DRONES) -> dict[str, list[str]]:
    start = StartAuction(auction=AuctionId(1, "d1"), origin=default_origin(wps, parts),
                         waypoints=list(wps), participants=list(parts))
    spec = prepare(start, "x", None, PLUGINS, COSTS)
    ref = greedy_reference({m: spec.states[m] for m in members}, spec.enu, EuclideanCost())
    return {d: [spec.waypoint_ids[i] for i in r] for d, r in ref.routes.items()}


def assert_exactly_once(result: RunResult) -> None:
    assert result.converged and result.agreed, result.detail
    assigned = [w for r in result.routes.values() for w in r]
    assert sorted(assigned) == sorted(w.id for w in WAYPOINTS) and not result.unassigned
    assert not set(result.routes) & set(result.killed)


def minmax_over(members: list[str]) -> dict[str, list[str]]:
    start = StartAuction(auction=AuctionId(1, "d1"), plugin="minmax",
                         origin=default_origin(WAYPOINTS, DRONES), waypoints=list(WAYPOINTS),
                         participants=list(DRONES))
    spec = prepare(start, "x", None, PLUGINS, COSTS)
    alloc = run_lockstep(PLUGINS["minmax"], spec, members).allocation
    return {d: [spec.waypoint_ids[i] for i in r] for d, r in alloc.routes.items()}


def test_cli_converges_over_zenoh_with_every_waypoint_once(procs: ProcessGroup) -> None:
    proc = procs.pvswarm("auction", "run", "--random", "30", "--drones", "5", "--seed", "7",
                         "--transport", "zenoh", "--json", "--objective", "total-distance")
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err.decode()[-2000:]
    result = json.loads(out)
    assert result["converged"] and result["transport"] == "zenoh"
    assigned = [w for r in result["routes"].values() for w in r]
    assert sorted(assigned) == sorted(w.id for w in WAYPOINTS)
    assert result["routes"] == sga_over([d.id for d in DRONES])
    assert result["messages"] >= 5 * 30 and result["rounds"] == 30
    assert result["makespan_m"] > 0 and result["wall_s"] > 0


@pytest.mark.parametrize(("victim", "at"), [
    ("d1", "start"),    # the initiator, right after sending its StartAuction
    ("d1", 0),          # the initiator, on the first round's bids
    ("d1", "digest"),   # during agreement: some survivors may have agreed, some not
    ("d1", "agreed"),   # right after agreement: the survivors re-auction its route
    ("d3", "digest"),
    ("d2", 7),
    ("d3", 15),
    ("d4", 29),         # in the last round
    ("d5", "agreed"),   # holds no route: nothing to re-auction
])
async def test_a_kill_at_any_moment_leaves_every_waypoint_assigned_once(
        victim: str, at: int | str) -> None:
    request = RunRequest(WAYPOINTS, DRONES, plugin="sga", kills=((victim, at),), timeout_s=60.0)  # type: ignore[arg-type]
    result = await run_auction_offline(request, "zenoh")
    assert_exactly_once(result)
    assert result.killed == [victim]
    survivors = [d.id for d in DRONES if d.id != victim]
    if at in ("agreed", "digest"):
        held = bool(sga_over([d.id for d in DRONES])[victim])
        # Killed right after its own agreement, the victim may still be awaited by survivors
        # that have not agreed yet: they then revise the same auction without it (1 auction)
        # instead of re-auctioning its route afterwards (2).
        assert result.auctions in ((1, 2) if held else (1,))
        if result.auctions == 1 and held:
            assert result.excluded == [victim]
    else:
        # at "start" the StartAuction may die with its sender: the survivors then start the
        # auction themselves, without the victim as a participant
        assert result.excluded == [victim] or (at == "start" and result.excluded == [])
        assert result.routes == sga_over(survivors)


async def test_two_simultaneous_starts_collapse_into_one_auction() -> None:
    request = RunRequest(WAYPOINTS, DRONES, plugin="sga", starters=("d4", "d2"), timeout_s=60.0)
    result = await run_auction_offline(request, "zenoh")
    assert_exactly_once(result)
    assert result.auction_id.split("/")[:2] == ["1", "d2"], "same epoch: the lower id wins"
    assert result.routes == sga_over([d.id for d in DRONES])


def test_the_default_converges_over_zenoh_in_a_few_rounds(procs: ProcessGroup) -> None:
    proc = procs.pvswarm("auction", "run", "--random", "30", "--drones", "5", "--seed", "7",
                         "--transport", "zenoh", "--json")
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err.decode()[-2000:]
    result = json.loads(out)
    assert result["plugin"] == "minmax" and result["converged"]
    assert result["routes"] == minmax_over([d.id for d in DRONES])
    assert all(result["routes"].values()), "no drone idles"
    assert result["rounds"] <= 8 and result["messages"] < 5 * 30  # sga: 30 rounds, >= 150


@pytest.mark.parametrize(("victim", "at"), [
    ("d1", "start"),    # the initiator, as it joins
    ("d1", 0),          # the initiator, on the states and candidates round
    ("d2", 1),          # a pair's worker, mid-exchange
    ("d3", "digest"),
    ("d4", "agreed"),   # after agreement: the survivors re-auction its route
])
async def test_minmax_survives_a_kill_at_any_moment(victim: str, at: int | str) -> None:
    request = RunRequest(WAYPOINTS, DRONES, plugin="minmax", kills=((victim, at),),
                         timeout_s=60.0)  # type: ignore[arg-type]
    result = await run_auction_offline(request, "zenoh")
    assert_exactly_once(result)
    assert result.killed == [victim]
    if at not in ("agreed", "digest", "start"):
        assert result.excluded == [victim]
        assert result.routes == minmax_over([d.id for d in DRONES if d.id != victim])
