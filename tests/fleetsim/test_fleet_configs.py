"""The configs the sim writes for its agents: a large fleet's link lease and auction rounds
are longer than a small one's, and every config loads as the agent would load it."""

from __future__ import annotations

from pathlib import Path

import pytest

from agent.config import load_config
from auction.run import round_timeout
from fleetsim.fleet import FleetOptions, SimFleet


@pytest.mark.parametrize(("drones", "lease_ms", "round_timeout_s", "auction_timeout_s"),
                         [(4, 1000, 5.0, 120.0), (12, 30_000, 30.0, 300.0)])
def test_a_large_fleet_s_rounds_wait_longer_than_its_lease(
    tmp_path: Path, drones: int, lease_ms: int, round_timeout_s: float, auction_timeout_s: float,
) -> None:
    fleet = SimFleet(tmp_path, FleetOptions(drones=drones, speedup=2.0, home=(37.44, -5.99, 50.0)))
    fleet.write_configs()
    for drone in fleet.drones.values():
        config = load_config(drone.config_path)
        assert config.swarmlink["lease_ms"] == lease_ms
        core = config.auction.core_config()
        assert core.round_timeout_s == round_timeout_s
        assert core.auction_timeout_s == auction_timeout_s
        if drones > 8:
            assert round_timeout(core, drones, 0) > lease_ms / 1000
