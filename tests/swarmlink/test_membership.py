"""Liveliness token keys and membership from evidence (sans-IO)."""

from __future__ import annotations

from swarmlink import MembershipEvent, SwarmLinkConfig
from swarmlink.heartbeat import Heartbeat
from swarmlink.membership import Membership, Token, parse_token, token_key

CONFIG = SwarmLinkConfig(drone_id="d1", fleet_id="plant-a", fleet_secret=b"s" * 16)
ME = 100  # this node's incarnation
GRACE_S = 1.25  # lease 1000 ms + one 250 ms heartbeat interval


def beat(heard: dict[str, int], member: bool = True) -> Heartbeat:
    return Heartbeat(member=member, seq=0, lease_ms=1000, interval_ms=250, heard=heard)


def heartbeat(table: Membership, peer: str, incarnation: int, hb: Heartbeat,
              now: float) -> list[MembershipEvent]:
    """What the core does with a screened heartbeat, then with its delivery."""
    table.heard_of(peer, incarnation, now)
    table.verify(peer, incarnation, hb)
    return table.evidence(peer, incarnation, now)


def joined(table: Membership, peer: str, incarnation: int, now: float) -> list[MembershipEvent]:
    return heartbeat(table, peer, incarnation, beat({"d1": ME}), now)


def table() -> Membership:
    return Membership("d1", ME, forget_s=30.0, nudge_s=0.25)


def test_token_keys_round_trip_and_foreign_keys_are_refused() -> None:
    token = Token("d2", 1234, "ab" * 16)
    key = token_key(CONFIG, token)
    assert key == f"pvswarm/plant-a/alive/d2/1234/{'ab' * 16}"
    assert parse_token(CONFIG, key) == token
    for bad in (
        "pvswarm/plant-b/alive/d2/1234/" + "ab" * 16,
        "pvswarm/plant-a/alive/d2/1234",
        "pvswarm/plant-a/alive/d2/x1/" + "ab" * 16,
        "pvswarm/plant-a/alive/d2/1/" + "zz" * 16,
        "pvswarm/plant-a/alive/d2/1/" + "ab" * 16 + "/extra",
    ):
        assert parse_token(CONFIG, bad) is None


def test_a_token_makes_nobody_a_peer_but_asks_for_a_heartbeat() -> None:
    t = table()
    assert t.token_appeared("d2", 5, 0.0) is True  # news: answer at once
    assert t.token_appeared("d2", 5, 0.1) is False  # nudged less than a heartbeat ago
    assert t.peers == frozenset()
    assert t.token_appeared("d2", 5, 0.5) is True  # a known drone that is no peer: nudge it


def test_only_a_heartbeat_naming_this_incarnation_verifies_its_sender() -> None:
    t = table()
    assert heartbeat(t, "d2", 5, beat({}), 0.0) == []  # could be a recording
    assert heartbeat(t, "d2", 5, beat({"d1": ME - 1}), 0.0) == []  # names an older life of mine
    assert not t.is_verified("d2", 5)
    assert heartbeat(t, "d2", 5, beat({"d1": ME}), 0.0) == [MembershipEvent("joined", "d2")]
    assert t.is_verified("d2", 5) and t.peers == {"d2"}
    assert heartbeat(t, "d2", 5, beat({}), 0.1) == []  # verified: later beats need not name me


def test_a_peer_is_alive_while_evidence_arrives_and_lost_after_lease_and_one_beat() -> None:
    t = table()
    joined(t, "d2", 5, 0.0)
    for now in (0.5, 1.0, 1.5):
        t.touch("d2", 5, now)  # any fresh frame of the verified incarnation
        assert t.expire(now + GRACE_S - 0.01) == []
    assert t.next_expiry() == 1.5 + GRACE_S
    assert t.expire(1.5 + GRACE_S + 0.01) == [MembershipEvent("lost", "d2")]
    assert t.peers == frozenset()
    assert t.evidence("d2", 5, 3.0) == [MembershipEvent("joined", "d2")]  # it was only quiet


def test_a_vanished_token_loses_the_peer_at_once_and_fresh_frames_bring_it_back() -> None:
    t = table()
    joined(t, "d2", 5, 0.0)
    assert t.token_gone("d2", 4) == []  # an older life's (or a copy's) token
    assert t.token_gone("d2", 5) == [MembershipEvent("lost", "d2")]
    assert t.token_gone("d2", 5) == []
    t.touch("d2", 5, 0.2)  # a frame screened on a transport thread: no event there
    assert t.peers == frozenset()
    assert t.evidence("d2", 5, 0.2) == [MembershipEvent("joined", "d2")]


def test_frames_of_an_unverified_incarnation_are_no_evidence() -> None:
    t = table()
    joined(t, "d2", 5, 0.0)
    t.heard_of("d2", 6, 0.5)  # restarted, not yet verified
    assert t.evidence("d2", 6, 0.5) == []
    t.touch("d2", 6, 1.0)
    assert t.expire(GRACE_S + 0.01) == [MembershipEvent("lost", "d2")]


def test_a_newer_verified_incarnation_replacing_an_older_one_is_lost_then_joined() -> None:
    t = table()
    joined(t, "d2", 5, 0.0)
    restart = [MembershipEvent("lost", "d2"), MembershipEvent("joined", "d2")]
    assert joined(t, "d2", 6, 0.1) == restart
    assert heartbeat(t, "d2", 5, beat({"d1": ME}), 0.2) == []  # the old life is over
    assert t.token_gone("d2", 5) == []
    assert t.peers == {"d2"}


def test_operators_are_verified_but_never_peers() -> None:
    t = table()
    assert heartbeat(t, "op", 9, beat({"d1": ME}, member=False), 0.0) == []
    assert t.is_verified("op", 9) and t.peers == frozenset()


def test_heartbeats_list_peers_first_and_forget_the_long_silent() -> None:
    t = table()
    assert t.heard_of("d1", ME, 0.0) is False  # never itself
    t.heard_of("old", 1, 0.0)
    joined(t, "d2", 5, 10.0)
    t.heard_of("d3", 7, 20.0)
    assert list(t.heard(20.0)) == ["d2", "d3", "old"]
    assert t.heard(31.0) == {"d2": 5, "d3": 7}
    assert t.heard_of("old", 1, 31.0) is True  # forgotten: news again
    assert t.clear() == [MembershipEvent("lost", "d2")]
