"""SwarmLinkNode specifics, with real Zenoh sessions on loopback inside this process."""

from __future__ import annotations

import asyncio
import json
import threading
from collections.abc import AsyncIterator, Callable
from typing import Any

import pytest
import zenoh

from swarmlink import MembershipEvent, SwarmLinkConfig, SwarmLinkNode
from tests.support import free_port
from tests.swarmlink.fleet import SECRET
from tests.swarmlink.msgs import Burst, Note


def make_node(drone_id: str, port: int, connect: list[int], **kw: Any) -> SwarmLinkNode:
    return SwarmLinkNode(SwarmLinkConfig(
        drone_id=drone_id, fleet_id="testfleet", fleet_secret=SECRET.encode(),
        listen=(f"tcp/127.0.0.1:{port}",),
        connect=tuple(f"tcp/127.0.0.1:{p}" for p in connect), **kw,
    ))


async def until(predicate: Callable[[], bool], timeout_s: float = 15.0) -> None:
    deadline = asyncio.get_running_loop().time() + timeout_s
    while not predicate():
        assert asyncio.get_running_loop().time() < deadline, "condition not met"
        await asyncio.sleep(0.01)


def notes_delivered_to(node: SwarmLinkNode) -> list[str]:
    """The texts of the Notes `node` delivers, as they arrive."""
    got: list[str] = []
    node.client().register(Note, lambda m, _s: got.append(m.text))
    return got


async def open_rogue(target: SwarmLinkNode) -> Any:
    """A raw Zenoh peer of `target` that can put anything under the fleet's keys."""
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("listen/endpoints", json.dumps([f"tcp/127.0.0.1:{free_port()}"]))
    conf.insert_json5("connect/endpoints", json.dumps(list(target.config.listen)))
    rogue = await asyncio.to_thread(zenoh.open, conf)
    await asyncio.sleep(0.3)  # connected
    return rogue


def sender_threads() -> list[threading.Thread]:
    return [t for t in threading.enumerate() if t.name == "swarmlink-send"]


@pytest.fixture
async def pair() -> AsyncIterator[tuple[SwarmLinkNode, SwarmLinkNode]]:
    port_a, port_b = free_port(), free_port()
    a, b = make_node("a", port_a, []), make_node("b", port_b, [port_a])
    yield a, b
    for node in (a, b):
        await node.stop()


async def test_callbacks_run_on_the_event_loop_thread(
    pair: tuple[SwarmLinkNode, SwarmLinkNode],
) -> None:
    a, b = pair
    threads: list[int] = []
    b.client().register(Note, lambda _m, _s: threads.append(threading.get_ident()))
    b.client().on_membership(lambda _e: threads.append(threading.get_ident()))
    async with a, b:
        await until(lambda: b.peers == {"a"})
        a.client().forward(Note, Note(text="hi"))
        await until(lambda: len(threads) == 2)
    assert set(threads) == {threading.get_ident()}


async def test_frames_forwarded_right_before_stop_are_still_sent(
    pair: tuple[SwarmLinkNode, SwarmLinkNode],
) -> None:
    a, b = pair
    got: list[int] = []
    b.client().register(Burst, lambda m, _s: got.append(m.index))
    async with b:
        await a.start()
        await until(lambda: b.peers == {"a"} and a.peers == {"b"})
        for i in range(2000):
            a.client().forward(Burst, Burst(index=i, total=2000))
        await a.stop()
        await until(lambda: len(got) == 2000)
    assert got == list(range(2000))


async def test_a_clean_stop_is_seen_as_lost_at_once_and_leaves_no_thread(
    pair: tuple[SwarmLinkNode, SwarmLinkNode],
) -> None:
    a, b = pair
    events: list[MembershipEvent] = []
    b.client().on_membership(events.append)
    before = len(sender_threads())
    async with b:
        async with a:
            await until(lambda: b.peers == {"a"})
            assert len(sender_threads()) == before + 2
        await until(lambda: b.peers == frozenset(), timeout_s=3)
    assert [(e.kind, e.peer) for e in events] == [("joined", "a"), ("lost", "a")]
    await until(lambda: len(sender_threads()) == before, timeout_s=3)
    assert not a.running
    with pytest.raises(RuntimeError):
        a.client().forward(Note, Note(text="after stop"))


async def test_express_sending_keeps_order_too() -> None:
    port_a, port_b = free_port(), free_port()
    a, b = make_node("a", port_a, [], express=True), make_node("b", port_b, [port_a])
    got: list[int] = []
    b.client().register(Burst, lambda m, _s: got.append(m.index))
    async with a, b:
        await until(lambda: a.peers == {"b"} and b.peers == {"a"})
        for i in range(3000):
            a.client().forward(Burst, Burst(index=i, total=3000))
        await until(lambda: len(got) == 3000, timeout_s=30)
    assert got == list(range(3000))


async def test_an_unusable_endpoint_is_a_clear_error() -> None:
    node = SwarmLinkNode(SwarmLinkConfig(
        drone_id="a", fleet_id="testfleet", fleet_secret=SECRET.encode(),
        listen=("tcp/no-such-host.invalid:1",),
    ))
    before = len(sender_threads())
    with pytest.raises(ConnectionError, match="Zenoh"):
        await node.start()
    assert not node.running and len(sender_threads()) == before


async def test_a_huge_raw_message_is_refused_and_the_node_carries_on(
    pair: tuple[SwarmLinkNode, SwarmLinkNode],
) -> None:
    a, b = pair
    got = notes_delivered_to(b)
    async with a, b:
        await until(lambda: b.peers == {"a"})
        rogue = await open_rogue(b)
        try:
            rogue.put("pvswarm/testfleet/msg/a", b"\0" * (4 * 2**20))
            rogue.put("pvswarm/testfleet/msg/a", b"\0" * 70_000)
            await until(lambda: b.metrics.dropped() >= 1)
        finally:
            await asyncio.to_thread(rogue.close)
        a.client().forward(Note, Note(text="fine"))
        await until(lambda: got == ["fine"])
    assert b.metrics.dropped("oversize") == 1


async def test_a_flood_while_the_loop_is_busy_is_dropped_unread_beyond_the_inbox_limit(
    pair: tuple[SwarmLinkNode, SwarmLinkNode], monkeypatch: pytest.MonkeyPatch,
) -> None:
    """No sender can make a node buffer without bound; the node keeps working after."""
    import time

    import swarmlink.zenoh_node

    limit = 2**20
    monkeypatch.setattr(swarmlink.zenoh_node, "INBOX_LIMIT_BYTES", limit)
    a, b = pair
    got = notes_delivered_to(b)
    async with a, b:
        await until(lambda: b.peers == {"a"})
        rogue = await open_rogue(b)
        try:
            frame = b"\1" * 4096

            def flood() -> None:
                for _ in range(2000):  # 8 MiB, eight times the limit
                    rogue.put("pvswarm/testfleet/msg/a", frame)

            flooder = threading.Thread(target=flood)
            flooder.start()
            time.sleep(1.5)  # noqa: ASYNC251 - the loop is stuck in something slow, on purpose
            held = b.stats()["inbox"]
            await asyncio.to_thread(flooder.join, 30)
        finally:
            await asyncio.to_thread(rogue.close)
        assert held * (4096 + 128) <= limit
        await until(lambda: b.metrics.dropped("overload") > 0)
        a.client().forward(Note, Note(text="still here"))
        await until(lambda: got == ["still here"])
    overload = b.metrics.dropped("overload")
    read = b.metrics.dropped() - overload  # the frames let in were read and refused
    assert overload + read == 2000 and read >= 1
