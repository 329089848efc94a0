"""The shipped example and template configs are accepted by the agent and by Zenoh itself."""

from __future__ import annotations

import json
import shutil
import subprocess
import threading
import time
from pathlib import Path

import pytest
import zenoh

from agent.config import AgentConfig, load_config
from swarmlink.config import MIN_SECRET_BYTES, SwarmLinkConfig
from tests.support import REPO_ROOT, free_port

DEPLOY = REPO_ROOT / "deploy"
EXAMPLES = DEPLOY / "examples"
ZENOH_FILES = sorted(EXAMPLES.glob("*.json5"))
AGENT_FILES = sorted(EXAMPLES.glob("agent-*.toml"))


def render(template: Path, out_dir: Path) -> Path:
    """A config as install.sh writes it: the placeholders filled in."""
    text = (template.read_text().replace("@DRONE_ID@", "d1").replace("@FLEET_ID@", "plant-a")
            .replace("@DATA_DIR@", "/var/lib/pvswarm").replace("@CONF_DIR@", "/etc/pvswarm"))
    out = out_dir / template.name
    out.write_text(text)
    return out


def swarm(config: AgentConfig) -> SwarmLinkConfig:
    return config.swarmlink_config(b"\0" * MIN_SECRET_BYTES)


def test_there_are_examples_for_every_deployment_shape() -> None:
    names = {p.name for p in [*ZENOH_FILES, *AGENT_FILES]}
    assert {"agent-serial.toml", "agent-udp.toml", "zenoh-peer-wifi.json5",
            "zenoh-router-client.json5", "zenoh-router.json5", "zenoh-tls.json5"} <= names


@pytest.mark.parametrize("path", ZENOH_FILES, ids=lambda p: p.name)
def test_zenoh_accepts_the_example(path: Path) -> None:
    config = json.loads(str(zenoh.Config.from_file(str(path))))
    assert config["transport"]["link"]["tx"]["lease"] <= 1000


@pytest.mark.parametrize("path", [*AGENT_FILES, DEPLOY / "templates/agent.toml"],
                         ids=lambda p: p.name)
def test_agent_accepts_the_config(path: Path, tmp_path: Path) -> None:
    config = load_config(render(path, tmp_path))
    assert config.swarmlink_config(b"s" * 16).lease_ms <= 1000
    if config.swarmlink_config(b"s" * 16).zenoh_config:
        assert (EXAMPLES / Path(config.swarmlink_config(b"s" * 16).zenoh_config).name).exists()


def test_serial_example_flies_px4_on_the_uart_and_finds_peers_on_wifi(tmp_path: Path) -> None:
    config = load_config(render(EXAMPLES / "agent-serial.toml", tmp_path))
    assert config.autopilot.url == "serial:///dev/ttyAMA0:921600"
    assert config.swarmlink_config(b"s" * 16).multicast_scouting
    assert config.swarmlink_config(b"s" * 16).multicast_interface == "wlan0"


def test_udp_example_stays_on_loopback(tmp_path: Path) -> None:
    config: AgentConfig = load_config(render(EXAMPLES / "agent-udp.toml", tmp_path))
    assert config.autopilot.url.startswith("udpin://127.0.0.1:")
    link = config.swarmlink_config(b"s" * 16)
    assert not link.multicast_scouting
    for endpoint in [*link.listen, *link.connect]:
        assert endpoint.startswith("tcp/127.0.0.1:")


def test_multicast_is_only_in_field_examples(tmp_path: Path) -> None:
    template = load_config(render(DEPLOY / "templates/agent.toml", tmp_path))
    assert not template.swarmlink_config(b"s" * 16).multicast_scouting
    for path in ZENOH_FILES:
        multicast = json.loads(str(zenoh.Config.from_file(str(path))))["scouting"]["multicast"]
        if multicast["enabled"]:
            assert multicast["interface"] == "wlan0", path.name


def make_certs(tls_dir: Path, name: str) -> Path:
    script = EXAMPLES / "fleet-tls.sh"
    out = subprocess.run(["bash", str(script), str(tls_dir), name, "IP:127.0.0.1"],
                         check=True, capture_output=True, text=True).stdout.strip()
    return Path(out)


def tls_session(certs: Path, **endpoints: list[str]) -> zenoh.Session:
    """A session from zenoh-tls.json5 with its files and endpoints pointed at this test's."""
    config = zenoh.Config.from_file(str(EXAMPLES / "zenoh-tls.json5"))
    files = {"root_ca_certificate": "fleet-ca.pem", "listen_certificate": "drone.pem",
             "listen_private_key": "drone.key", "connect_certificate": "drone.pem",
             "connect_private_key": "drone.key"}
    for key, name in files.items():
        config.insert_json5(f"transport/link/tls/{key}", json.dumps(str(certs / name)))
    config.insert_json5("listen/endpoints", json.dumps(endpoints.get("listen", [])))
    config.insert_json5("connect/endpoints", json.dumps(endpoints.get("connect", [])))
    config.insert_json5("scouting/delay", "0")
    return zenoh.open(config)


def delivered(listener: zenoh.Session, sender: zenoh.Session, wait_s: float) -> bool:
    got = threading.Event()
    sub = listener.declare_subscriber("pvswarm/test/tls", lambda _sample: got.set())
    try:
        deadline = time.monotonic() + wait_s
        while time.monotonic() < deadline and not got.is_set():
            sender.put("pvswarm/test/tls", b"hello")
            got.wait(0.05)
        return got.is_set()
    finally:
        sub.undeclare()


@pytest.fixture
def fleet_certs(tmp_path: Path) -> tuple[Path, Path, Path]:
    if shutil.which("openssl") is None:
        pytest.skip("openssl is not installed (apt-get install openssl)")
    d1, d2 = make_certs(tmp_path / "fleet", "d1"), make_certs(tmp_path / "fleet", "d2")
    # The intruder trusts the fleet CA (so it accepts d1) but its own certificate is not
    # signed by it: only d1 asking for a client certificate (mTLS) can keep it out.
    intruder = make_certs(tmp_path / "other-fleet", "intruder")
    shutil.copy2(d1 / "fleet-ca.pem", intruder / "fleet-ca.pem")
    return d1, d2, intruder


def test_tls_example_connects_drones_of_one_fleet_with_mutual_tls(
    fleet_certs: tuple[Path, Path, Path],
) -> None:
    d1_certs, d2_certs, _ = fleet_certs
    port = free_port()
    d1 = tls_session(d1_certs, listen=[f"tls/127.0.0.1:{port}"])
    try:
        d2 = tls_session(d2_certs, connect=[f"tls/127.0.0.1:{port}"])
        try:
            assert delivered(d1, d2, wait_s=20.0)
        finally:
            d2.close()
    finally:
        d1.close()


def test_tls_example_refuses_a_peer_from_another_fleet(
    fleet_certs: tuple[Path, Path, Path],
) -> None:
    d1_certs, _, intruder_certs = fleet_certs
    port = free_port()
    d1 = tls_session(d1_certs, listen=[f"tls/127.0.0.1:{port}"])
    try:
        intruder = tls_session(intruder_certs, connect=[f"tls/127.0.0.1:{port}"])
        try:
            assert not delivered(d1, intruder, wait_s=2.0)
        finally:
            intruder.close()
    finally:
        d1.close()
