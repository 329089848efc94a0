"""sd_notify client and event-loop watchdog, so systemd knows when the agent is ready or hung.

The agent runs under `deploy/pvswarm-agent.service` (Type=notify, NotifyAccess=main,
WatchdogSec=). systemd passes NOTIFY_SOCKET (a unix datagram socket: a path, or "@name" for
an abstract one) and, with a watchdog, WATCHDOG_USEC and WATCHDOG_PID. Without NOTIFY_SOCKET
(a terminal, a test, the fleet simulation) every method here is a silent no-op. Socket
errors are logged once and never raised: losing a notification must not stop a mission.

Contract for the agent (what to call, and when):

1. Build one `SystemdNotifier.from_environment()` in the agent's main coroutine and start the
   watchdog at once, before connecting to anything: `async with notifier:` (or
   `notifier.start_watchdog()` ... `await notifier.stop_watchdog()`). Pings then come from a
   task on the agent's own event loop at half of WatchdogSec, so a loop blocked for longer
   than WatchdogSec stops them and systemd kills (SIGABRT) and restarts the agent. Never ping
   from another thread. (The unit sets PYTHONFAULTHANDLER=1, so the SIGABRT prints every
   thread's stack to the journal.) An optional `healthy` callable withholds pings while it
   returns False (e.g. a supervisor task of the mission runtime has died).
2. While starting, report progress with `status("connecting to autopilot")`,
   `status("joining swarm")`. TimeoutStartSec in the unit bounds how long this may take.
3. Call `ready()` exactly once, and only when the autopilot is connected and healthy (MAVSDK
   sees it, health checks pass) and the SwarmLink node is up (Zenoh session open, liveliness
   token declared). `systemctl start` returns, and `systemctl is-active` says "active", only
   then.
4. On every state change call `status(text)` with a short line: "idle", "auctioning
   <auction id>", "inspecting 12/30", "returning", "landing". It shows in `systemctl status`.
5. On SIGTERM (systemctl stop, shutdown) call `stopping()` first, then land, return or hand
   off according to `[service] on_stop`, keep the watchdog task running until the loop ends,
   and exit 0. If that takes longer than TimeoutStopSec allows, call `extend_timeout(s)` in
   good time (each call pushes the deadline to now + s).
6. Exit status: 0 after a clean stop; 78 (EX_CONFIG) for a configuration that cannot work
   (the unit does not restart on it: it would never get better); anything else is a failure
   and systemd restarts the agent, which resumes its mission from the knowledge base.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import socket
from collections.abc import Callable, Mapping
from types import TracebackType

import structlog

log = structlog.get_logger(__name__)

HealthCheck = Callable[[], bool]


def _socket_address(value: str) -> str | bytes | None:
    """The sendto() address for a NOTIFY_SOCKET value, or None if it is not one we can use."""
    if value.startswith("@") and len(value) > 1:
        return b"\0" + value[1:].encode()
    if value.startswith("/"):
        return value
    return None


def _watchdog_interval(environ: Mapping[str, str]) -> float | None:
    """WatchdogSec in seconds if the watchdog is meant for this process, else None."""
    usec = environ.get("WATCHDOG_USEC", "")
    if not usec:
        return None
    pid = environ.get("WATCHDOG_PID", "")
    if pid and pid != str(os.getpid()):
        return None
    try:
        value = int(usec)
    except ValueError:
        log.warning("sd_notify.bad_watchdog_usec", value=usec)
        return None
    if value <= 0:
        log.warning("sd_notify.bad_watchdog_usec", value=usec)
        return None
    return value / 1_000_000


def _one_line(text: str) -> str:
    """A STATUS value on one line: a newline would start another assignment."""
    return " ".join(text.split())


class SystemdNotifier:
    """Sends READY/STATUS/STOPPING/WATCHDOG to systemd; a no-op when not run by systemd."""

    def __init__(self, socket_path: str | None, watchdog_interval: float | None = None) -> None:
        self._address: str | bytes | None = None
        if socket_path:
            self._address = _socket_address(socket_path)
            if self._address is None:
                log.warning("sd_notify.unsupported_socket", notify_socket=socket_path)
        self.watchdog_interval = watchdog_interval if self._address is not None else None
        self._sock: socket.socket | None = None
        self._failed_once = False
        self._withheld_once = False
        self._task: asyncio.Task[None] | None = None

    @classmethod
    def from_environment(cls, environ: Mapping[str, str] | None = None) -> SystemdNotifier:
        """Read NOTIFY_SOCKET, WATCHDOG_USEC and WATCHDOG_PID (default: os.environ)."""
        env = os.environ if environ is None else environ
        return cls(env.get("NOTIFY_SOCKET") or None, _watchdog_interval(env))

    @property
    def enabled(self) -> bool:
        """True when run by systemd with a usable notify socket."""
        return self._address is not None

    @property
    def ping_interval(self) -> float | None:
        """Seconds between watchdog pings (half of WatchdogSec), or None without a watchdog."""
        return None if self.watchdog_interval is None else self.watchdog_interval / 2

    def ready(self, status: str | None = None) -> None:
        """The agent is up: autopilot connected and healthy, SwarmLink node up."""
        self.notify("READY=1", *(() if status is None else (f"STATUS={_one_line(status)}",)))

    def status(self, text: str) -> None:
        """A one-line state shown by `systemctl status` (idle, auctioning, inspecting 12/30)."""
        self.notify(f"STATUS={_one_line(text)}")

    def stopping(self, status: str | None = None) -> None:
        """The agent has begun its shutdown (landing or handing off)."""
        self.notify("STOPPING=1", *(() if status is None else (f"STATUS={_one_line(status)}",)))

    def watchdog(self) -> None:
        """One watchdog keep-alive; the owned task sends these, call it only from the loop."""
        self.notify("WATCHDOG=1")

    def extend_timeout(self, seconds: float) -> None:
        """Ask for `seconds` more before the start or stop timeout fires (from now)."""
        self.notify(f"EXTEND_TIMEOUT_USEC={max(0, round(seconds * 1_000_000))}")

    def notify(self, *assignments: str) -> None:
        """Send raw `KEY=value` lines in one datagram; never raises."""
        if self._address is None or not assignments:
            return
        data = "\n".join(assignments).encode()
        try:
            if self._sock is None:
                self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)
                self._sock.setblocking(False)
            self._sock.sendto(data, self._address)
        except OSError as exc:
            self._close_socket()
            if not self._failed_once:
                self._failed_once = True
                log.warning(
                    "sd_notify.send_failed", error=str(exc), message=assignments[0],
                    note="further failures are logged at debug level",
                )
            else:
                log.debug("sd_notify.send_failed", error=str(exc), message=assignments[0])

    def start_watchdog(self, healthy: HealthCheck | None = None) -> asyncio.Task[None] | None:
        """Start the ping task on the running loop (once); None when there is no watchdog."""
        interval = self.ping_interval
        if interval is None:
            return None
        if self._task is None or self._task.done():
            self._task = asyncio.get_running_loop().create_task(
                self._ping_forever(interval, healthy), name="systemd-watchdog"
            )
        return self._task

    async def stop_watchdog(self) -> None:
        """Cancel the ping task and wait for it to end."""
        task, self._task = self._task, None
        if task is not None:
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task

    async def _ping_forever(self, interval: float, healthy: HealthCheck | None) -> None:
        while True:
            if self._is_healthy(healthy):
                self.watchdog()
            await asyncio.sleep(interval)

    def _is_healthy(self, healthy: HealthCheck | None) -> bool:
        if healthy is None:
            return True
        try:
            ok = bool(healthy())
        except Exception as exc:
            log.warning("sd_notify.health_check_raised", error=repr(exc))
            ok = False
        if not ok and not self._withheld_once:
            self._withheld_once = True
            log.warning("sd_notify.watchdog_withheld", reason="health check failed")
        if ok:
            self._withheld_once = False
        return ok

    def _close_socket(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def close(self) -> None:
        """Close the socket (the watchdog task must be stopped first)."""
        self._close_socket()

    async def __aenter__(self) -> SystemdNotifier:
        self.start_watchdog()
        return self

    async def __aexit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        await self.stop_watchdog()
        self.close()
