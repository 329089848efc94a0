"""The fair inbox: bounded per sender and in all, read one sender at a time (sans-IO)."""

from __future__ import annotations

from swarmlink.inbox import LANE_SHARE, MAX_LANES, FairInbox


def test_a_sender_over_its_share_loses_its_own_items_and_no_one_elses() -> None:
    inbox: FairInbox[tuple[str, int]] = FairInbox(limit_bytes=400)
    share = 400 // LANE_SHARE
    accepted = [inbox.put("flooder", ("flooder", n), 10) for n in range(50)]
    assert accepted.count(True) == share // 10
    assert all(inbox.put("quiet", ("quiet", n), 10) for n in range(5))
    assert inbox.bytes == share + 50 and len(inbox) == share // 10 + 5


def test_items_come_out_one_sender_at_a_time_each_in_its_own_order() -> None:
    inbox: FairInbox[tuple[str, int]] = FairInbox(limit_bytes=10_000)
    for n in range(6):
        inbox.put("a", ("a", n), 1)
    for n in range(2):
        inbox.put("b", ("b", n), 1)
    first = inbox.take(4)
    assert first == [("a", 0), ("b", 0), ("a", 1), ("b", 1)]
    assert inbox.take(100) == [("a", n) for n in range(2, 6)]
    assert len(inbox) == 0 and inbox.bytes == 0


def test_the_whole_inbox_and_the_number_of_senders_are_bounded() -> None:
    inbox: FairInbox[int] = FairInbox(limit_bytes=MAX_LANES * 4)
    assert all(inbox.put(f"s{n}", n, 1) for n in range(MAX_LANES))
    assert not inbox.put("one-too-many", 0, 1)
    assert inbox.put("s0", 1, 1)  # a known sender still has room
    inbox.clear()
    assert len(inbox) == 0 and inbox.put("x", 0, MAX_LANES)
    assert not inbox.put("y", 0, MAX_LANES * 3 + 1)  # over what is left of the whole
