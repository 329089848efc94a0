"""A drone's status cadence: once a simulated second, never faster than 0.2 wall seconds, and
slower in a large fleet so that what each drone receives of all statuses stays bounded."""

from __future__ import annotations

import pytest

from agent.presence import STATUSES_PER_PEER_S, status_interval_s


def test_a_small_fleet_reports_once_a_simulated_second() -> None:
    assert status_interval_s(1.0, 4) == 1.0
    assert status_interval_s(2.0, 4) == 0.5
    assert status_interval_s(10.0, 4) == 0.2  # the wall floor


@pytest.mark.parametrize("drones", [10, 20, 50, 100])
def test_the_statuses_a_drone_receives_per_second_stay_within_the_budget(drones: int) -> None:
    peers = drones - 1
    received = peers / status_interval_s(10.0, peers)
    assert received <= STATUSES_PER_PEER_S
    assert status_interval_s(10.0, peers) <= status_interval_s(10.0, peers + 1)


def test_twenty_drones_at_ten_times_report_every_half_second() -> None:
    assert status_interval_s(10.0, 19) == 0.5
    assert status_interval_s(1.0, 19) == 1.0  # in the field: still once a second
