"""Liveliness token keys and the peer table (sans-IO)."""

from __future__ import annotations

from swarmlink import MembershipEvent, SwarmLinkConfig
from swarmlink.membership import MembershipTable, Token, parse_token, token_key

CONFIG = SwarmLinkConfig(drone_id="d1", fleet_id="plant-a", fleet_secret=b"s" * 16)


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


def test_peers_join_once_and_are_lost_once() -> None:
    table = MembershipTable("d1")
    assert table.appeared("d2", 5) == [MembershipEvent("joined", "d2")]
    assert table.appeared("d2", 5) == []
    assert table.appeared("d1", 9) == []
    assert table.peers == {"d2"}
    assert table.disappeared("d2", 4) == []
    assert table.disappeared("d2", 5) == [MembershipEvent("lost", "d2")]
    assert table.disappeared("d2", 5) == []


def test_a_newer_incarnation_replacing_an_older_one_is_lost_then_joined() -> None:
    table = MembershipTable("d1")
    table.appeared("d2", 5)
    restart = [MembershipEvent("lost", "d2"), MembershipEvent("joined", "d2")]
    assert table.appeared("d2", 6) == restart
    assert table.appeared("d2", 5) == []
    assert table.disappeared("d2", 5) == []  # the old life's lease running out changes nothing
    assert table.peers == {"d2"}
