"""The real agent under a real notify socket: READY only once the autopilot is healthy and the
swarm link is up, STATUS lines, watchdog pings at the configured rate, STOPPING on SIGTERM."""

from __future__ import annotations

import json
import os
import signal
import socket
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from tests.support import ProcessGroup, free_port

pytestmark = pytest.mark.slow


@pytest.fixture
def notify_socket(tmp_path: Path) -> Iterator[tuple[socket.socket, Path]]:
    path = tmp_path / "notify.sock"
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(str(path))
    sock.settimeout(0.2)
    try:
        yield sock, path
    finally:
        sock.close()


def agent_config(tmp_path: Path, mavlink_port: int) -> Path:
    secret = tmp_path / "fleet.key"
    secret.write_text("0123456789abcdef0123456789abcdef")
    os.chmod(secret, 0o600)
    config = tmp_path / "agent.toml"
    config.write_text(f"""
drone_id = "1"
fleet_id = "test"
fleet_secret_file = "{secret}"
data_dir = "{tmp_path / 'data'}"
time_scale = 10.0
[autopilot]
url = "udpin://127.0.0.1:{mavlink_port}"
connect_timeout_s = 20.0
[swarmlink]
listen = ["tcp/127.0.0.1:{free_port()}"]
""")
    return config


def collect(sock: socket.socket, until: float, stop_at: str | None = None,
            done: Callable[[list[str]], bool] | None = None) -> list[str]:
    """Notifications until `until`, or until `stop_at` arrives or `done(lines)` holds."""
    lines: list[str] = []
    while time.monotonic() < until:
        try:
            data = sock.recv(4096).decode()
        except TimeoutError:
            continue
        lines.extend(data.splitlines())
        if (stop_at is not None and stop_at in data) or (done is not None and done(lines)):
            break
    return lines


def connecting_and_watched(lines: list[str]) -> bool:
    return ("WATCHDOG=1" in lines
            and any(line.startswith("STATUS=connecting to autopilot") for line in lines))


def test_ready_status_watchdog_and_stopping(
    procs: ProcessGroup, tmp_path: Path, notify_socket: tuple[socket.socket, Path],
) -> None:
    sock, path = notify_socket
    mavlink_port = free_port()
    config = agent_config(tmp_path, mavlink_port)
    env = {"NOTIFY_SOCKET": str(path), "WATCHDOG_USEC": "400000"}
    agent = procs.start([sys.executable, "-m", "pvswarm", "--log-format", "json",
                         "agent", "--config", str(config)], env=env)
    # However long the interpreter takes to start, READY cannot come before the autopilot.
    before_stub = collect(sock, time.monotonic() + 30, done=connecting_and_watched)
    before_stub += collect(sock, time.monotonic() + 0.5)
    assert "READY=1" not in before_stub, "READY before the autopilot is there"
    assert any(line.startswith("STATUS=connecting to autopilot") for line in before_stub)
    assert "WATCHDOG=1" in before_stub  # the watchdog runs from the very start

    stub = procs.start([sys.executable, "-m", "pvswarm", "stub-autopilot",
                        "--mavlink-port", str(mavlink_port), "--local-port", "0",
                        "--speedup", "10"])
    assert stub.stdout is not None and json.loads(stub.stdout.readline())["event"] == "ready"
    until_ready = collect(sock, time.monotonic() + 30, stop_at="READY=1")
    assert "READY=1" in until_ready

    started = time.monotonic()
    pings = [line for line in collect(sock, started + 2.0) if line == "WATCHDOG=1"]
    assert 6 <= len(pings) <= 14  # every 0.2 s: half of WatchdogSec

    ProcessGroup.kill(agent, signal.SIGTERM)
    assert "STOPPING=1" in collect(sock, time.monotonic() + 10, stop_at="STOPPING=1")
    assert agent.wait(timeout=20) == 0


def test_a_bad_config_exits_78_so_systemd_does_not_restart_it(
    procs: ProcessGroup, tmp_path: Path,
) -> None:
    bad = tmp_path / "agent.toml"
    bad.write_text('drone_id = "1"\n[flight]\naltitude_m = "high"\n')
    agent = procs.start([sys.executable, "-m", "pvswarm", "agent", "--config", str(bad)])
    _, stderr = agent.communicate(timeout=30)
    assert agent.returncode == 78
    assert b"flight.altitude_m" in stderr or b"fleet_id" in stderr
