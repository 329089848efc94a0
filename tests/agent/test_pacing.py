"""The auction pacer (agent/pacing.py): the first auction at once, then spaced twice as far
each time up to the cap, and at once again after a quiet spell."""

from __future__ import annotations

import pytest

from agent.pacing import AuctionPacer, stagger_s


def asked(pacer: AuctionPacer, at: list[float], until: float) -> list[float]:
    """When a drone that wants an auction at each time of `at` gets one (the last wanted
    one waits as the pacer says), up to `until`."""
    got: list[float] = []
    now = 0.0
    for want in at:
        now = max(now, want)
        now += pacer.wait_s(now)
        if now >= until:
            break
        pacer.started(now)
        got.append(now)
    return got


def test_the_first_auction_goes_at_once_and_a_burst_is_spaced_twice_as_far_each_time() -> None:
    pacer = AuctionPacer(first_s=2.0, max_s=30.0, quiet_s=60.0)
    assert pacer.wait_s(100.0) == 0.0
    got = asked(pacer, [100.0 + 0.1 * i for i in range(200)], until=220.0)
    assert got == pytest.approx([100.0, 102.0, 106.0, 114.0, 130.0, 160.0, 190.0])


def test_a_quiet_spell_resets_the_spacing() -> None:
    pacer = AuctionPacer(first_s=2.0, max_s=30.0, quiet_s=60.0)
    for t in (0.0, 2.0, 6.0):
        pacer.started(t)
    assert pacer.wait_s(7.0) == pytest.approx(7.0)  # 8 s after the third
    assert pacer.wait_s(66.0) == 0.0
    pacer.started(66.0)
    assert pacer.wait_s(67.0) == pytest.approx(1.0)


def test_drones_judge_a_fleet_event_in_the_order_of_their_ids_a_little_apart() -> None:
    fleet = [str(i) for i in range(1, 31)]
    delays = {d: stagger_s(d, set(fleet) - {d}) for d in fleet}
    assert delays["1"] == 0.0 and delays["2"] == 0.25 and delays["10"] == 2.25
    assert delays["30"] == 5.0  # capped
    assert stagger_s("7", {"8", "9"}) == 0.0  # the lowest of those it can reach goes first
