"""SwarmLink's behaviour, one suite for both transports (in-process and Zenoh processes)."""

from __future__ import annotations

import asyncio
import time

from tests.swarmlink.fleet import Fleet, Summary


def dropped(summary: Summary, reason: str) -> int:
    return sum(t["dropped"].get(reason, 0) for t in summary["metrics"]["types"].values())


def delivered(summary: Summary) -> int:
    return sum(t["delivered"] for t in summary["metrics"]["types"].values())


async def start(fleet: Fleet, ids: list[str], **kwargs: object) -> None:
    for drone_id in ids:
        await fleet.add(drone_id, **kwargs)  # type: ignore[arg-type]
    for drone_id in ids:
        await fleet.until_peers(drone_id, set(ids) - {drone_id})


async def test_five_nodes_discover_each_other(fleet: Fleet) -> None:
    ids = ["d1", "d2", "d3", "d4", "d5"]
    await start(fleet, ids)
    for drone_id in ids:
        summary = await fleet.summary(drone_id)
        joined = {peer for kind, peer, _ in summary["events"] if kind == "joined"}
        assert joined == set(ids) - {drone_id}


async def test_broadcast_reaches_every_other_node_but_not_the_sender(fleet: Fleet) -> None:
    await start(fleet, ["d1", "d2", "d3"])
    await fleet.note("d1", "hello all")
    for drone_id in ("d2", "d3"):
        await fleet.until(drone_id, lambda s: s["notes"] == [["d1", "hello all"]])
    await fleet.note("d2", "marker", ["d1"])
    summary = await fleet.until("d1", lambda s: len(s["notes"]) == 1)
    assert summary["notes"] == [["d2", "marker"]]


async def test_directed_forward_reaches_only_the_named_peers(fleet: Fleet) -> None:
    await start(fleet, ["d1", "d2", "d3"])
    await fleet.note("d1", "for d2", ["d2"])
    await fleet.note("d1", "for d3 and self", ["d3", "d1"])
    await fleet.note("d1", "after")
    d2 = await fleet.until("d2", lambda s: len(s["notes"]) == 2)
    d3 = await fleet.until("d3", lambda s: len(s["notes"]) == 2)
    assert d2["notes"] == [["d1", "for d2"], ["d1", "after"]]
    assert d3["notes"] == [["d1", "for d3 and self"], ["d1", "after"]]
    assert d2["metrics"]["not_addressed"] == 1
    assert (await fleet.summary("d1"))["notes"] == []


async def test_broadcast_start_then_directed_bid_are_handled_in_order(fleet: Fleet) -> None:
    """The paper's constraint: StartAuction's (async) set-up finishes before the first Bid."""
    await start(fleet, ["d1", "d2", "d3"])
    for n in range(5):
        await fleet.command("d1", {"cmd": "auction", "auction": f"a{n}"})
    for drone_id in ("d2", "d3"):
        summary = await fleet.until(drone_id, lambda s: len(s["auction_log"]) == 10)
        expected = [e for n in range(5) for e in (f"start:d1:a{n}", f"bid:d1:a{n}:ready")]
        assert summary["auction_log"] == expected


async def test_per_sender_order_holds_through_a_burst_with_nothing_lost(fleet: Fleet) -> None:
    await start(fleet, ["d1", "d2", "d3"])
    await fleet.command("d1", {"cmd": "burst", "n": 10_000})
    await fleet.command("d3", {"cmd": "burst", "n": 3_000, "to": ["d2"]})
    summary = await fleet.until(
        "d2", lambda s: s["bursts"].get("d1", {}).get("last") == 9_999
        and s["bursts"].get("d3", {}).get("last") == 2_999, timeout_s=60,
    )
    assert summary["bursts"]["d1"] == {"count": 10_000, "last": 9_999, "in_order": True}
    assert summary["bursts"]["d3"] == {"count": 3_000, "last": 2_999, "in_order": True}
    assert summary["metrics"]["gaps"] == {}


async def test_killed_node_is_lost_at_every_other_node(fleet: Fleet) -> None:
    ids = ["d1", "d2", "d3", "d4"]
    await start(fleet, ids)
    await fleet.kill("d3")
    for drone_id in ("d1", "d2", "d4"):
        summary = await fleet.until(drone_id, lambda s: "d3" not in s["peers"])
        assert ["lost", "d3"] in [e[:2] for e in summary["events"]]


async def test_frozen_node_is_lost_within_its_own_short_lease(fleet: Fleet) -> None:
    """Lease 1 s: lost well before Zenoh's default 10 s lease would notice (loaded machine)."""
    await start(fleet, ["d1", "d2", "d3"], lease_ms=1000)
    frozen_at = time.time()
    await fleet.freeze("d3")
    for drone_id in ("d1", "d2"):
        summary = await fleet.until(drone_id, lambda s: "d3" not in s["peers"], timeout_s=9)
        lost_at = next(t for kind, peer, t in summary["events"] if (kind, peer) == ("lost", "d3"))
        assert 0.3 < lost_at - frozen_at < 5.0
    await fleet.thaw("d3")


async def test_restarted_node_rejoins_and_its_new_incarnation_is_delivered(fleet: Fleet) -> None:
    await start(fleet, ["d1", "d2", "d3"])
    await fleet.note("d3", "first life")
    await fleet.until("d1", lambda s: len(s["notes"]) == 1)
    await fleet.kill("d3")
    await fleet.until("d1", lambda s: "d3" not in s["peers"])
    await fleet.add("d3")
    for drone_id in ("d1", "d2"):
        await fleet.until(drone_id, lambda s: "d3" in s["peers"])
    await fleet.until_peers("d3", {"d1", "d2"})
    await fleet.note("d3", "second life")
    summary = await fleet.until("d1", lambda s: len(s["notes"]) == 2)
    assert summary["notes"] == [["d3", "first life"], ["d3", "second life"]]
    kinds = [(kind, peer) for kind, peer, _ in summary["events"] if peer == "d3"]
    assert kinds == [("joined", "d3"), ("lost", "d3"), ("joined", "d3")]


async def test_rogue_with_the_wrong_fleet_secret_gets_nothing_delivered(fleet: Fleet) -> None:
    await start(fleet, ["d1", "d2"])
    await fleet.add("rogue", secret="not-the-fleet-secret-at-all")
    # Each side has seen the other's (unverifiable) token: the links are up.
    await fleet.until("rogue", lambda s: s["metrics"]["bad_tokens"] >= 2)
    await fleet.until("d1", lambda s: s["metrics"]["bad_tokens"] >= 1)
    for n in range(20):
        await fleet.note("rogue", f"evil {n}")
    await fleet.note("rogue", "evil directed", ["d1"])
    await fleet.note("d2", "marker", ["d1"])
    summary = await fleet.until("d1", lambda s: len(s["notes"]) >= 1)
    await asyncio.sleep(0.2)
    summary = await fleet.until("d1", lambda s: dropped(s, "bad_tag") >= 21)
    assert summary["notes"] == [["d2", "marker"]]
    assert "rogue" not in summary["peers"]
    assert summary["metrics"]["bad_tokens"] >= 1
    rogue = await fleet.summary("rogue")
    assert rogue["notes"] == [] and rogue["peers"] == []


async def test_replayed_frames_are_dropped_and_never_delivered_twice(fleet: Fleet) -> None:
    await start(fleet, ["d1", "d2", "d3"])
    await fleet.start_capture()
    for n in range(10):
        await fleet.note("d1", f"n{n}")
    await fleet.note("d2", "to d3", ["d3"])
    await fleet.until("d3", lambda s: len(s["notes"]) == 11)
    before = {d: delivered(await fleet.summary(d)) for d in ("d1", "d2", "d3")}
    assert await fleet.replay() >= 11
    await fleet.replay_until("d3", lambda s: dropped(s, "duplicate") >= 11)
    await fleet.replay_until("d2", lambda s: dropped(s, "duplicate") >= 10)
    for drone_id in ("d1", "d2", "d3"):
        assert delivered(await fleet.summary(drone_id)) == before[drone_id]


async def test_replay_to_a_node_that_never_saw_the_originals_is_stale(fleet: Fleet) -> None:
    await start(fleet, ["d1", "d2"], staleness_s=1.0)
    await fleet.start_capture()
    for n in range(5):
        await fleet.note("d1", f"n{n}")
    await fleet.until("d2", lambda s: len(s["notes"]) == 5)
    await asyncio.sleep(1.2)
    await fleet.add("d9", staleness_s=1.0)
    await fleet.until_peers("d9", {"d1", "d2"})
    summary = await fleet.replay_until("d9", lambda s: dropped(s, "stale") >= 5)
    assert summary["notes"] == []


async def test_operator_sends_and_receives_but_is_never_a_peer(fleet: Fleet) -> None:
    await start(fleet, ["d1", "d2"])
    await fleet.add("op", role="operator")
    await fleet.until_peers("op", {"d1", "d2"})
    await fleet.note("op", "mission start")
    await fleet.note("d1", "report", ["op"])
    for drone_id in ("d1", "d2"):
        summary = await fleet.until(drone_id, lambda s: len(s["notes"]) == 1)
        assert summary["notes"] == [["op", "mission start"]]
        assert "op" not in summary["peers"]
        assert all(peer != "op" for _, peer, _ in summary["events"])
    summary = await fleet.until("op", lambda s: len(s["notes"]) == 1)
    assert summary["notes"] == [["d1", "report"]]
