"""SwarmLinkConfig validation and how it becomes a Zenoh configuration."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from swarmlink import SwarmLinkConfig
from swarmlink.zenoh_config import build_zenoh_config

SECRET = b"s" * 16


def config(**overrides: Any) -> SwarmLinkConfig:
    fields: dict[str, Any] = {"drone_id": "d1", "fleet_id": "plant-a", "fleet_secret": SECRET}
    fields.update(overrides)
    return SwarmLinkConfig(**fields)


@pytest.mark.parametrize(
    ("overrides", "names"),
    [
        ({"drone_id": "d/1"}, "drone_id"),
        ({"drone_id": ""}, "drone_id"),
        ({"fleet_id": "*"}, "fleet_id"),
        ({"fleet_secret": b"short"}, "fleet_secret"),
        ({"role": "pilot"}, "role"),
        ({"listen": "tcp/127.0.0.1:7447"}, "listen"),
        ({"lease_ms": 10}, "lease_ms"),
        ({"max_payload": 0}, "max_payload"),
        ({"staleness_s": float("nan")}, "staleness_s"),
    ],
)
def test_bad_values_raise_value_error_naming_the_field(
    overrides: dict[str, Any], names: str
) -> None:
    with pytest.raises(ValueError, match=names):
        config(**overrides)


def test_from_mapping_reads_the_agent_table_and_names_bad_keys() -> None:
    table = {"listen": ["tcp/127.0.0.1:7447"], "connect": [], "multicast_scouting": False,
             "multicast_interface": "", "zenoh_config": "", "lease_ms": 800}
    cfg = SwarmLinkConfig.from_mapping(table, drone_id="d1", fleet_id="f", fleet_secret=SECRET)
    assert cfg.listen == ("tcp/127.0.0.1:7447",) and cfg.lease_ms == 800
    assert cfg.zenoh_config is None and cfg.multicast_interface is None
    with pytest.raises(ValueError, match="leese_ms"):
        SwarmLinkConfig.from_mapping({"leese_ms": 1}, drone_id="d1", fleet_id="f",
                                     fleet_secret=SECRET)
    with pytest.raises(ValueError, match="lease_ms"):
        SwarmLinkConfig.from_mapping({"lease_ms": "fast"}, drone_id="d1", fleet_id="f",
                                     fleet_secret=SECRET)


def zenoh_json(cfg: SwarmLinkConfig) -> dict[str, Any]:
    data: dict[str, Any] = json.loads(str(build_zenoh_config(cfg)))
    return data


def test_zenoh_config_is_a_peer_with_our_endpoints_lease_and_no_multicast() -> None:
    data = zenoh_json(config(listen=("tcp/127.0.0.1:7000",), connect=("tcp/127.0.0.1:7001",),
                             lease_ms=700))
    assert data["mode"] == "peer"
    assert data["scouting"]["multicast"]["enabled"] is False
    assert data["scouting"]["delay"] == 0
    assert data["listen"]["endpoints"] == ["tcp/127.0.0.1:7000"]
    assert data["connect"]["endpoints"] == ["tcp/127.0.0.1:7001"]
    assert data["transport"]["link"]["tx"]["lease"] == 700


def test_a_json5_file_supplies_what_we_leave_unset(tmp_path: Path) -> None:
    path = tmp_path / "zenoh.json5"
    path.write_text("""{
      // comments are fine: this is json5
      mode: "client",
      listen: { endpoints: ["tcp/127.0.0.1:7100"] },
      scouting: { delay: 250 },
    }""")
    data = zenoh_json(config(zenoh_config=path, multicast_scouting=True,
                             multicast_interface="lo"))
    assert data["mode"] == "peer"  # ours win
    assert data["listen"]["endpoints"] == ["tcp/127.0.0.1:7100"]
    assert data["scouting"]["delay"] == 250
    assert data["scouting"]["multicast"]["enabled"] is True
    assert data["scouting"]["multicast"]["interface"] == "lo"


def test_a_broken_json5_file_is_a_clear_error(tmp_path: Path) -> None:
    path = tmp_path / "broken.json5"
    path.write_text("{ mode: ")
    with pytest.raises(ValueError, match=r"broken\.json5"):
        build_zenoh_config(config(zenoh_config=path))
    with pytest.raises(ValueError, match=r"missing\.json5"):
        build_zenoh_config(config(zenoh_config=tmp_path / "missing.json5"))
