"""SystemdNotifier against a real unix datagram socket standing in for systemd's."""

from __future__ import annotations

import asyncio
import itertools
import os
import socket
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from structlog.testing import capture_logs

from agent.service.notify import SystemdNotifier


class NotifySocket:
    """The receiving end: what systemd would read from NOTIFY_SOCKET."""

    def __init__(self, address: str | bytes, env_value: str) -> None:
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(address)
        self.sock.setblocking(False)
        self.env_value = env_value

    def pending(self) -> list[str]:
        """Every datagram queued now, without waiting."""
        out = []
        while True:
            try:
                out.append(self.sock.recv(4096).decode())
            except BlockingIOError:
                return out

    async def next(self, wait_s: float = 10.0) -> str:
        deadline = time.monotonic() + wait_s
        while time.monotonic() < deadline:
            try:
                return self.sock.recv(4096).decode()
            except BlockingIOError:
                await asyncio.sleep(0.005)
        raise AssertionError("no notification arrived")

    def env(self, **extra: str) -> dict[str, str]:
        return {"NOTIFY_SOCKET": self.env_value, **extra}


@pytest.fixture
def notify_socket(tmp_path: Path) -> Iterator[NotifySocket]:
    path = tmp_path / "notify"
    ns = NotifySocket(str(path), str(path))
    yield ns
    ns.sock.close()


def test_ready_status_stopping_arrive_as_systemd_reads_them(notify_socket: NotifySocket) -> None:
    notifier = SystemdNotifier.from_environment(notify_socket.env())
    assert notifier.enabled
    notifier.status("connecting to autopilot")
    notifier.ready()
    notifier.status("inspecting 12/30")
    notifier.stopping("landing")
    notifier.extend_timeout(30)
    assert notify_socket.pending() == [
        "STATUS=connecting to autopilot",
        "READY=1",
        "STATUS=inspecting 12/30",
        "STOPPING=1\nSTATUS=landing",
        "EXTEND_TIMEOUT_USEC=30000000",
    ]
    notifier.close()


def test_status_text_cannot_inject_other_assignments(notify_socket: NotifySocket) -> None:
    notifier = SystemdNotifier.from_environment(notify_socket.env())
    notifier.status("auctioning\nREADY=1")
    assert notify_socket.pending() == ["STATUS=auctioning READY=1"]
    notifier.close()


def test_abstract_socket_address(tmp_path: Path) -> None:
    name = f"pvswarm-test-{os.getpid()}-{time.monotonic_ns()}"
    ns = NotifySocket(b"\0" + name.encode(), "@" + name)
    try:
        notifier = SystemdNotifier.from_environment(ns.env())
        notifier.ready("idle")
        assert ns.pending() == ["READY=1\nSTATUS=idle"]
        notifier.close()
    finally:
        ns.sock.close()


async def test_without_notify_socket_everything_is_a_no_op() -> None:
    notifier = SystemdNotifier.from_environment({"WATCHDOG_USEC": "1000000"})
    assert not notifier.enabled
    assert notifier.ping_interval is None
    assert notifier.start_watchdog() is None
    notifier.ready()
    notifier.status("idle")
    notifier.stopping()
    notifier.watchdog()
    async with notifier:
        pass


async def test_watchdog_pings_at_half_the_interval(notify_socket: NotifySocket) -> None:
    notifier = SystemdNotifier.from_environment(
        notify_socket.env(WATCHDOG_USEC="400000", WATCHDOG_PID=str(os.getpid()))
    )
    assert notifier.watchdog_interval == pytest.approx(0.4)
    assert notifier.ping_interval == pytest.approx(0.2)
    arrivals = []
    async with notifier:
        for _ in range(4):
            assert await notify_socket.next() == "WATCHDOG=1"
            arrivals.append(time.monotonic())
    gaps = [b - a for a, b in itertools.pairwise(arrivals)]
    # Never faster than the ping interval; a loaded machine may only make them later.
    assert all(gap >= 0.15 for gap in gaps), gaps


async def test_blocked_event_loop_stops_the_pings(notify_socket: NotifySocket) -> None:
    notifier = SystemdNotifier.from_environment(notify_socket.env(WATCHDOG_USEC="100000"))
    async with notifier:
        assert await notify_socket.next() == "WATCHDOG=1"
        notify_socket.pending()
        time.sleep(0.6)  # noqa: ASYNC251 - blocks the loop on purpose, six ping intervals
        assert notify_socket.pending() == [], "a ping was sent while the event loop was blocked"
        assert await notify_socket.next() == "WATCHDOG=1"  # and they resume afterwards


async def test_unhealthy_agent_withholds_pings(notify_socket: NotifySocket) -> None:
    healthy = True
    notifier = SystemdNotifier.from_environment(notify_socket.env(WATCHDOG_USEC="100000"))
    notifier.start_watchdog(lambda: healthy)
    with capture_logs() as logs:
        assert await notify_socket.next() == "WATCHDOG=1"
        healthy = False
        await asyncio.sleep(0.15)
        notify_socket.pending()
        await asyncio.sleep(0.3)
        assert notify_socket.pending() == []
        healthy = True
        assert await notify_socket.next() == "WATCHDOG=1"
    await notifier.stop_watchdog()
    notifier.close()
    assert [e["event"] for e in logs].count("sd_notify.watchdog_withheld") == 1


async def test_watchdog_meant_for_another_process_is_ignored(notify_socket: NotifySocket) -> None:
    notifier = SystemdNotifier.from_environment(
        notify_socket.env(WATCHDOG_USEC="100000", WATCHDOG_PID=str(os.getpid() + 1))
    )
    assert notifier.enabled
    assert notifier.start_watchdog() is None
    await asyncio.sleep(0.2)
    assert notify_socket.pending() == []


@pytest.mark.parametrize("usec", ["abc", "0", "-5"])
def test_bad_watchdog_usec_disables_the_watchdog_with_a_warning(
    notify_socket: NotifySocket, usec: str
) -> None:
    with capture_logs() as logs:
        notifier = SystemdNotifier.from_environment(notify_socket.env(WATCHDOG_USEC=usec))
    assert notifier.watchdog_interval is None
    assert logs[0]["event"] == "sd_notify.bad_watchdog_usec"


def test_unusable_socket_values_disable_notifications() -> None:
    with capture_logs() as logs:
        notifier = SystemdNotifier.from_environment({"NOTIFY_SOCKET": "relative/path"})
    assert not notifier.enabled
    assert logs[0]["event"] == "sd_notify.unsupported_socket"
    notifier.ready()


def test_send_errors_are_logged_once_and_never_raised(tmp_path: Path) -> None:
    notifier = SystemdNotifier.from_environment({"NOTIFY_SOCKET": str(tmp_path / "gone")})
    with capture_logs() as logs:
        for _ in range(5):
            notifier.ready()
            notifier.watchdog()
    warnings = [e for e in logs if e["log_level"] == "warning"]
    assert len(warnings) == 1
    assert warnings[0]["event"] == "sd_notify.send_failed"


async def test_recovers_when_the_socket_comes_back(tmp_path: Path) -> None:
    path = tmp_path / "notify"
    notifier = SystemdNotifier.from_environment({"NOTIFY_SOCKET": str(path)})
    with capture_logs():
        notifier.status("before")
    ns = NotifySocket(str(path), str(path))
    try:
        notifier.status("after")
        assert ns.pending() == ["STATUS=after"]
    finally:
        ns.sock.close()
        notifier.close()


async def test_stop_watchdog_ends_the_task(notify_socket: NotifySocket) -> None:
    notifier = SystemdNotifier.from_environment(notify_socket.env(WATCHDOG_USEC="100000"))
    task = notifier.start_watchdog()
    assert task is not None
    assert notifier.start_watchdog() is task
    await notifier.stop_watchdog()
    assert task.done()
    notify_socket.pending()
    await asyncio.sleep(0.2)
    assert notify_socket.pending() == []
