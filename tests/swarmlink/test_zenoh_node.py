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
from swarmlink.config import DEFAULT_MAX_PAYLOAD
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
            rogue.put("pvswarm/testfleet/msg/a", b"\0" * (2 * DEFAULT_MAX_PAYLOAD))
            await until(lambda: b.metrics.dropped() >= 1)
        finally:
            await asyncio.to_thread(rogue.close)
        a.client().forward(Note, Note(text="fine"))
        await until(lambda: got == ["fine"])
    assert b.metrics.dropped("oversize") == 1


async def test_forged_frames_are_refused_as_they_arrive_even_while_the_loop_is_busy(
    pair: tuple[SwarmLinkNode, SwarmLinkNode],
) -> None:
    """Screening happens on Zenoh's threads: a flood without the secret never fills the inbox."""
    import time

    a, b = pair
    got = notes_delivered_to(b)
    async with a, b:
        await until(lambda: b.peers == {"a"})
        rogue = await open_rogue(b)
        try:
            frame = b"\1" * 4096

            def flood() -> None:
                for _ in range(2000):
                    rogue.put("pvswarm/testfleet/msg/a", frame,
                              congestion_control=zenoh.CongestionControl.BLOCK)

            flooder = threading.Thread(target=flood)
            flooder.start()
            time.sleep(1.5)  # noqa: ASYNC251 - the loop is stuck in something slow, on purpose
            held = b.stats()["inbox"]
            await asyncio.to_thread(flooder.join, 30)
            await until(lambda: b.metrics.dropped("bad_tag") == 2000, 60)
        finally:
            await asyncio.to_thread(rogue.close)
        a.client().forward(Note, Note(text="still here"))
        await until(lambda: got == ["still here"])
    assert held <= 2  # only the peers' own frames, never the flood
    assert b.metrics.dropped("overload") == 0


async def test_an_authentic_burst_beyond_its_share_of_the_inbox_costs_only_its_sender(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A sender faster than the loop reads loses its own newest frames, counted as overload;
    another sender's frames, arriving meanwhile, all get their turn."""
    import time

    import swarmlink.zenoh_node

    monkeypatch.setattr(swarmlink.zenoh_node, "INBOX_LIMIT_BYTES", 2**20)
    port_rx, port_a, port_c = free_port(), free_port(), free_port()
    rx = make_node("rx", port_rx, [])
    a, c = make_node("a", port_a, [port_rx]), make_node("c", port_c, [port_rx])
    got: dict[str, list[int]] = {"a": [], "c": []}
    rx.client().register(Burst, lambda m, s: got[s].append(m.index))
    async with rx, a, c:
        await until(lambda: rx.peers == {"a", "c"} and "rx" in a.peers and "rx" in c.peers)
        for i in range(5000):
            a.client().forward(Burst, Burst(index=i, total=5000), ["rx"])
        for i in range(50):
            c.client().forward(Burst, Burst(index=i, total=50), ["rx"])
        time.sleep(1.5)  # noqa: ASYNC251 - the receiving loop is busy while both bursts arrive
        await until(lambda: len(got["a"]) + rx.metrics.dropped("overload") >= 5000, 30)
        await until(lambda: len(got["c"]) == 50)
        assert got["c"] == list(range(50))
        assert got["a"] == sorted(got["a"]) and len(got["a"]) < 5000
        assert rx.metrics.dropped("overload") == 5000 - len(got["a"])
