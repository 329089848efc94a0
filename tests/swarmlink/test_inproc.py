"""In-process transport features beyond the shared suite, and the client's error contract."""

from __future__ import annotations

import asyncio
import math
from collections.abc import AsyncIterator

import pytest

from swarmlink import InProcNetwork, InProcNode, MembershipEvent, Message
from tests.swarmlink.msgs import Bid, Burst, Note


class NoteV2(Message, frozen=True):
    TYPE = "test.note"
    VERSION = 2
    text: str


class Inbox:
    """Everything one node received, in arrival order."""

    def __init__(self, node: InProcNode) -> None:
        self.items: list[tuple[str, Message]] = []
        self.events: list[MembershipEvent] = []
        client = node.client()
        for msg_type in (Note, Burst):
            client.register(msg_type, lambda m, s: self.items.append((s, m)))
        client.on_membership(self.events.append)

    def texts(self) -> list[tuple[str, str]]:
        return [(s, m.text) for s, m in self.items if isinstance(m, Note)]


@pytest.fixture
async def started() -> AsyncIterator[list[InProcNode]]:
    """Nodes appended to this list are stopped at the end of the test."""
    nodes: list[InProcNode] = []
    yield nodes
    for node in nodes:
        await node.stop()


async def run(started: list[InProcNode], *nodes: InProcNode) -> None:
    for node in nodes:
        await node.start()
        started.append(node)


async def test_partition_splits_membership_and_traffic_and_heal_restores_both(
    started: list[InProcNode],
) -> None:
    net = InProcNetwork()
    a, b, c, d = (net.node(i, lease_ms=100) for i in "abcd")
    inbox = {n.self_id: Inbox(n) for n in (a, b, c, d)}
    await run(started, a, b, c, d)
    await net.settle()
    net.partition([{"a", "b"}, {"c", "d"}])
    await net.settle()
    assert a.peers == {"b"} and c.peers == {"d"}
    assert [(e.kind, e.peer) for e in inbox["a"].events][-2:] == [("lost", "c"), ("lost", "d")]
    a.client().forward(Note, Note(text="during"))
    await net.settle()
    assert inbox["b"].texts() == [("a", "during")] and inbox["c"].texts() == []
    net.heal()
    await net.settle()
    assert a.peers == {"b", "c", "d"}
    a.client().forward(Note, Note(text="after"))
    await net.settle()
    assert inbox["c"].texts() == [("a", "after")]
    assert c.metrics.gaps == {"a": 1}  # a's heartbeats tell c that "during" never reached it
    a.client().forward(Note, Note(text="once more"))
    net.partition([{"a"}, {"b", "c", "d"}])
    a.client().forward(Note, Note(text="lost in the split"))
    net.heal()
    a.client().forward(Note, Note(text="healed"))
    await net.settle()
    assert inbox["c"].texts()[-2:] == [("a", "once more"), ("a", "healed")]
    assert c.metrics.gaps["a"] == 2


async def test_loss_and_jitter_keep_each_senders_order_but_interleave_senders(
    started: list[InProcNode],
) -> None:
    net = InProcNetwork(seed=7, jitter_s=0.003, loss=0.3, retransmit_s=0.005)
    senders = [net.node(f"s{i}") for i in range(3)]
    sink = net.node("sink")
    inbox = Inbox(sink)
    await run(started, sink, *senders)
    await net.settle()
    sent_order = []
    for index in range(100):
        for sender in senders:
            sender.client().forward(Burst, Burst(index=index, total=100), ["sink"])
            sent_order.append((sender.self_id, index))
    await net.settle()
    arrived = [(s, m.index) for s, m in inbox.items if isinstance(m, Burst)]
    for sender in senders:
        mine = [i for s, i in arrived if s == sender.self_id]
        assert mine == list(range(100))
    assert sorted(arrived) == sorted(sent_order)
    assert arrived != sent_order
    assert net.stats["retransmitted"] > 0


async def test_delay_holds_every_frame_back(started: list[InProcNode]) -> None:
    net = InProcNetwork(delay_s=0.05)
    a, b = net.node("a"), net.node("b")
    inbox = Inbox(b)
    await run(started, a, b)
    await net.settle()
    loop = asyncio.get_running_loop()
    sent_at = loop.time()
    a.client().forward(Note, Note(text="slow"))
    await asyncio.sleep(0.03)
    assert inbox.texts() == []
    await net.settle()
    assert inbox.texts() == [("a", "slow")] and loop.time() - sent_at >= 0.05


async def test_a_freeze_shorter_than_the_lease_goes_unnoticed(started: list[InProcNode]) -> None:
    net = InProcNetwork()
    a, b = net.node("a", lease_ms=300), net.node("b", lease_ms=300)
    inbox = Inbox(a)
    await run(started, a, b)
    await net.settle()
    net.freeze("b")
    await asyncio.sleep(0.05)
    net.thaw("b")
    await net.settle()
    assert [(e.kind, e.peer) for e in inbox.events] == [("joined", "b")]


async def test_a_freeze_past_the_lease_is_lost_both_ways_then_rejoined(
    started: list[InProcNode],
) -> None:
    net = InProcNetwork()
    a, b, c = (net.node(i, lease_ms=100) for i in "abc")
    seen = {n.self_id: Inbox(n) for n in (a, b, c)}
    await run(started, a, b, c)
    await net.settle()
    net.freeze("c")
    await net.settle()
    assert a.peers == {"b"} and c.peers == {"a", "b"}  # a frozen node notices nothing
    net.thaw("c")
    await net.settle()
    assert a.peers == {"b", "c"} and c.peers == {"a", "b"}
    assert [(e.kind, e.peer) for e in seen["c"].events if e.peer == "a"] == [
        ("joined", "a"), ("lost", "a"), ("joined", "a"),
    ]


async def test_a_killed_node_is_lost_after_the_detection_delay(started: list[InProcNode]) -> None:
    net = InProcNetwork(kill_detect_s=0.05)
    a, b = net.node("a"), net.node("b")
    await run(started, a, b)
    await net.settle()
    net.kill("b")
    await asyncio.sleep(0.02)
    assert a.peers == {"b"}
    await net.settle()
    assert a.peers == frozenset()
    b.client().forward(Note, Note(text="from beyond"))  # a dead node's code sends nothing
    assert b.metrics.sent() == 0


async def test_forward_rejects_misuse_with_clear_errors(started: list[InProcNode]) -> None:
    net = InProcNetwork()
    a = net.node("a", max_payload=200)
    client = a.client()
    with pytest.raises(RuntimeError, match="not running"):
        client.forward(Note, Note(text="too early"))
    await run(started, a)
    with pytest.raises(TypeError):
        client.forward(Note, Bid(auction="x", cost=1.0))  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="collection"):
        client.forward(Note, Note(text="x"), "b")
    with pytest.raises(ValueError, match="finite"):
        client.forward(Bid, Bid(auction="x", cost=math.inf))
    with pytest.raises(ValueError, match="negative"):
        client.forward(Bid, Bid(auction="x", cost=-1.0))
    with pytest.raises(ValueError, match="max_payload"):
        client.forward(Note, Note(text="x" * 300))
    client.forward(Note, Note(text="only to myself"), ["a"])  # nothing to send
    assert a.metrics.sent() == 0


async def test_a_failing_callback_is_counted_and_others_still_run(
    started: list[InProcNode],
) -> None:
    net = InProcNetwork()
    a, b = net.node("a"), net.node("b")

    def broken(_msg: Note, _sender: str) -> None:
        raise RuntimeError("behaviour bug")

    b.client().register(Note, broken)
    inbox = Inbox(b)
    await run(started, a, b)
    await net.settle()
    a.client().forward(Note, Note(text="one"))
    a.client().forward(Note, Note(text="two"))
    await net.settle()
    assert inbox.texts() == [("a", "one"), ("a", "two")]
    assert b.metrics.callback_errors == 2


async def test_unregistered_types_and_versions_are_dropped_and_counted(
    started: list[InProcNode],
) -> None:
    net = InProcNetwork()
    a, b = net.node("a"), net.node("b")
    got: list[NoteV2] = []
    b.client().register(NoteV2, lambda m, _s: got.append(m))
    await run(started, a, b)
    await net.settle()
    a.client().forward(Note, Note(text="v1"))
    a.client().forward(Burst, Burst(index=0, total=1))
    await net.settle()
    assert got == []
    assert b.metrics.dropped("bad_version", "test.note") == 1
    assert b.metrics.dropped("unknown_type", "?") == 1
    assert a.metrics.sent("test.note") == 1 and b.metrics.delivered() == 0


async def test_forty_drones_in_one_process_all_hear_each_other(
    started: list[InProcNode],
) -> None:
    net = InProcNetwork(jitter_s=0.001)
    nodes = [net.node(f"d{i:02d}") for i in range(40)]
    inboxes = [Inbox(n) for n in nodes]
    await run(started, *nodes)
    await net.settle()
    assert all(len(n.peers) == 39 for n in nodes)
    for node in nodes:
        node.client().forward(Note, Note(text=node.self_id))
    await net.settle()
    for node, inbox in zip(nodes, inboxes, strict=True):
        others = sorted(n.self_id for n in nodes if n is not node)
        assert sorted(t for _, t in inbox.texts()) == others


async def test_another_fleet_on_the_same_network_is_invisible(started: list[InProcNode]) -> None:
    net = InProcNetwork()
    a, b = net.node("a"), net.node("b", fleet_id="other")
    inbox = Inbox(b)
    await run(started, a, b)
    await net.settle()
    a.client().forward(Note, Note(text="ours"))
    await net.settle()
    assert a.peers == frozenset() and b.peers == frozenset() and inbox.items == []


async def test_rejected_frames_are_counted_each_and_logged_at_a_limited_rate(
    started: list[InProcNode],
) -> None:
    from structlog.testing import capture_logs

    with capture_logs() as logs:
        net = InProcNetwork()
        a, b = net.node("a"), net.node("b")
        inbox = Inbox(b)
        await run(started, a, b)
        await net.settle()
        for n in range(50):
            net.inject("b", b"forged frame %d" % n + b"\0" * 40)
        await net.settle()
    assert inbox.items == []
    assert b.metrics.dropped("bad_tag") == 50
    drops = [entry for entry in logs if entry["event"] == "swarmlink.dropped"]
    assert len(drops) == 1 and drops[0]["reason"] == "bad_tag" and drops[0]["drone_id"] == "b"
