"""SwarmLinkConfig validation and how it becomes a Zenoh configuration."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from swarmlink import SwarmLinkConfig
from swarmlink.zenoh_config import RX_WORKERS, build_zenoh_config, prepare_runtime
from tests.support import REPO_ROOT, free_port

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


def test_zenoh_gets_a_receive_worker_per_peer_unless_the_operator_chose() -> None:
    environ: dict[str, str] = {}
    prepare_runtime(environ)
    assert environ == {"ZENOH_RUNTIME": f"(rx: (worker_threads: {RX_WORKERS}))"}
    chosen = {"ZENOH_RUNTIME": "(rx: (worker_threads: 4))"}
    prepare_runtime(chosen)
    assert chosen == {"ZENOH_RUNTIME": "(rx: (worker_threads: 4))"}


def test_a_node_process_runs_zenoh_with_the_larger_receive_runtime() -> None:
    """The variable is in place before the first session opens (Zenoh reads it only then)."""
    port = free_port()
    child = (
        "import asyncio, os\n"
        "from swarmlink import SwarmLinkConfig, SwarmLinkNode\n"
        "def node(name, **kw):\n"
        "    return SwarmLinkNode(SwarmLinkConfig(drone_id=name, fleet_id='f',\n"
        "                                         fleet_secret=b's' * 32, **kw))\n"
        "async def main():\n"
        f"    a = node('a', listen=('tcp/127.0.0.1:{port}',))\n"
        f"    b = node('b', connect=('tcp/127.0.0.1:{port}',))\n"
        "    async with a, b:\n"
        "        while 'a' not in b.client().peers:\n"
        "            await asyncio.sleep(0.01)\n"
        "        names = [open(f'/proc/self/task/{t}/comm').read().strip()\n"
        "                 for t in os.listdir('/proc/self/task')]\n"
        "    print(sum(n.startswith('rx-') for n in names))\n"
        "asyncio.run(main())\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "ZENOH_RUNTIME"}
    done = subprocess.run([sys.executable, "-c", child], capture_output=True, text=True,
                          env=env, timeout=60, check=True, cwd=REPO_ROOT)
    assert int(done.stdout.split()[-1]) == RX_WORKERS
