"""The drone's autopilot through MAVSDK 4 (in process): the `agent.vehicle.Vehicle` the agent
flies in the field, with commands retried and a telemetry cache kept by owned tasks.

Flying is done waypoint by waypoint with `goto` (MAVLink DO_REPOSITION) rather
than by uploading the route as a PX4 mission: a re-auction can change the route
at any moment, and a new goto takes effect at once, mid-leg, where a mission
would have to be cleared and re-uploaded (seconds over a slow telemetry link,
with a window where the vehicle holds). The agent decides arrival from the
telemetry position, which it needs anyway to geotag captures.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import time
from collections.abc import AsyncIterator, Awaitable, Callable
from typing import Any

import structlog
from mavsdk import LogLevel, log_subscribe
from mavsdk.asyncio import Configuration, Mavsdk, MavsdkConnectionError
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from mavsdk.plugins.action import ActionError, ActionResult

from agent.vehicle import AutopilotError, Telemetry
from agent.vehicle_safety import VehicleSafety

__all__ = ["Autopilot", "AutopilotError", "Telemetry", "route_mavsdk_logs"]

log = structlog.get_logger(__name__)

# Results worth a retry: the link dropped a message or the vehicle was momentarily busy.
RETRYABLE = {ActionResult.TIMEOUT, ActionResult.BUSY, ActionResult.CONNECTION_ERROR,
             ActionResult.UNKNOWN}
RETRY_BACKOFF_S = 0.2  # times the attempt number
ATTITUDE_RATE_HZ = 20.0  # heading and tilt at each capture; the position stream is faster


def route_mavsdk_logs() -> None:
    """Send MAVSDK's own log lines (C++, any thread) through structlog instead of stdout."""
    mavsdk_log = structlog.get_logger("mavsdk")

    def forward(level: LogLevel, message: str, file: str | None, line: int) -> bool:
        if message.startswith("MAVLink: "):  # the autopilot's STATUSTEXT
            mavsdk_log.info("autopilot_says", text=message.removeprefix("MAVLink: ").strip())
        elif level >= LogLevel.WARN:
            mavsdk_log.warning("mavsdk", text=message, where=f"{file}:{line}")
        else:
            mavsdk_log.debug("mavsdk", text=message)
        return True

    log_subscribe(forward)


def _destroy_in_order(objects: list[Any]) -> None:
    for obj in objects:
        obj.destroy()


class Autopilot:
    """One vehicle over MAVSDK (a `Vehicle`): connect, fly, land; `telemetry` is kept current
    by owned tasks."""

    def __init__(
        self, url: str, *, sysid: int = 245, compid: int = 190, command_retries: int = 2,
        drone_id: str = "",
    ) -> None:
        self.url = url
        self.sysid = sysid
        self.compid = compid
        self.command_retries = command_retries
        self.telemetry = Telemetry()
        self._log = log.bind(drone_id=drone_id, autopilot=url)
        self._mavsdk: Mavsdk | None = None
        self._action: ActionAsync | None = None
        self._telemetry: TelemetryAsync | None = None
        self._safety: VehicleSafety | None = None
        self.system: Any = None
        """MAVSDK's system of the connected autopilot (for the payload's plugins), or None."""
        self._tasks: set[asyncio.Task[None]] = set()
        self._update = asyncio.Event()  # set once for the update after it was made, then replaced
        self._listeners: list[Callable[[Telemetry], None]] = []

    # -- lifecycle --------------------------------------------------------------------------

    async def connect(self, timeout_s: float) -> None:
        """Open the link and wait for the autopilot; raises AutopilotError on timeout."""
        config = Configuration.create_manual(self.sysid, self.compid, True)
        self._mavsdk = Mavsdk(config)
        try:
            await self._mavsdk.add_any_connection(self.url)
        except MavsdkConnectionError as exc:
            raise AutopilotError(f"cannot open autopilot link {self.url}: {exc}") from None
        system = await self._mavsdk.first_autopilot(timeout_s=timeout_s)
        if system is None:
            raise AutopilotError(f"no autopilot answered on {self.url} within {timeout_s:.0f} s")
        self.system = system
        self._action = ActionAsync(system)
        self._telemetry = telemetry = TelemetryAsync(system)
        self._safety = VehicleSafety(system, sysid=self.sysid, compid=self.compid)
        self.telemetry.connected = True
        self._own(self._follow(system.is_connected_state(), self._on_connected))
        self._own(self._follow(telemetry.subscribe_position(), self._on_position))
        self._own(self._follow(telemetry.subscribe_home(), self._on_home))
        self._own(self._follow(telemetry.subscribe_battery(), self._on_battery))
        self._own(self._follow(telemetry.subscribe_in_air(), self._on_in_air))
        self._own(self._follow(telemetry.subscribe_armed(), self._on_armed))
        self._own(self._follow(telemetry.subscribe_flight_mode(), self._on_flight_mode))
        self._own(self._follow(telemetry.subscribe_health_all_ok(), self._on_health))
        self._own(self._follow(telemetry.subscribe_attitude_euler(), self._on_attitude))
        self._own(self._attitude_rate(telemetry))
        self._log.info("autopilot_connected")

    async def _attitude_rate(self, telemetry: TelemetryAsync) -> None:
        """The attitude is needed per capture, not at the autopilot's 100 Hz."""
        try:
            await telemetry.set_rate_attitude_euler(ATTITUDE_RATE_HZ)
        except Exception as exc:  # an autopilot that keeps its own rate is fine as it is
            self._log.info("attitude_rate_kept", error=str(exc))

    async def close(self) -> None:
        for task in self._tasks:
            task.cancel()
        await asyncio.gather(*self._tasks, return_exceptions=True)
        self._tasks.clear()
        # Plugins before the instance, one after the other on one thread: a plugin left to
        # the garbage collector can be destroyed while the instance is, which aborts.
        safety = self._safety.plugins() if self._safety is not None else []
        doomed = [*safety, *(p for p in (self._telemetry, self._action, self._mavsdk)
                             if p is not None)]
        self._telemetry = self._action = self._mavsdk = self._safety = None
        self.system = None
        if doomed:
            await asyncio.get_running_loop().run_in_executor(None, _destroy_in_order, doomed)

    @property
    def safety(self) -> VehicleSafety:
        """Parameters, geofence and rally points (`agent.preflight.SafetyLink`)."""
        if self._safety is None:
            raise AutopilotError("autopilot not connected")
        return self._safety

    def on_update(self, listener: Callable[[Telemetry], None]) -> None:
        """Call `listener` (on the event loop) after every telemetry update."""
        self._listeners.append(listener)

    # -- waiting on telemetry ---------------------------------------------------------------

    async def wait_for(self, predicate: Callable[[Telemetry], bool], timeout_s: float) -> bool:
        """Wait until `predicate(telemetry)` holds; False on timeout.

        Each update sets an event of its own, so no lock is shared between the streams and
        the waiters: with an asyncio.Condition, waiters cancelled by `first_of` on a starved
        loop once left its lock held, and every telemetry stream of that drone stopped at
        `notify_all` while it flew on (a 20-drone fleet at 1x, two drones frozen mid-pass)."""
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        while not predicate(self.telemetry):
            left = deadline - loop.time()
            if left <= 0:
                return False
            try:
                await asyncio.wait_for(self._update.wait(), left)
            except TimeoutError:
                return predicate(self.telemetry)
        return True

    async def wait_healthy(self, timeout_s: float) -> None:
        ok = await self.wait_for(lambda t: t.health_ok and t.has_home and t.has_position, timeout_s)
        if not ok:
            raise AutopilotError(f"autopilot not healthy (GPS, home, sensors) after {timeout_s} s")

    # -- commands ---------------------------------------------------------------------------

    async def arm(self) -> None:
        await self._command("arm", lambda a: a.arm())

    async def takeoff(self, rel_alt_m: float) -> None:
        await self._command("set_takeoff_altitude", lambda a: a.set_takeoff_altitude(rel_alt_m))
        await self._command("takeoff", lambda a: a.takeoff())

    async def goto(self, lat: float, lon: float, rel_alt_m: float,
                   heading_deg: float | None = None) -> None:
        """Fly to a point at `rel_alt_m` above home (MAVSDK wants AMSL; home gives the offset),
        holding the compass `heading_deg` (None: the autopilot faces where it flies)."""
        amsl = self.telemetry.home_abs_alt_m + rel_alt_m
        yaw = math.nan if heading_deg is None else heading_deg
        await self._command("goto", lambda a: a.goto_location(lat, lon, amsl, yaw))

    async def set_speed(self, speed_m_s: float) -> None:
        """The ground speed of the leg being flown (MAV_CMD_DO_CHANGE_SPEED)."""
        await self._command("set_speed", lambda a: a.set_current_speed(speed_m_s))

    async def hold(self) -> None:
        await self._command("hold", lambda a: a.hold())

    async def land(self) -> None:
        await self._command("land", lambda a: a.land())

    async def return_to_launch(self) -> None:
        await self._command("return_to_launch", lambda a: a.return_to_launch())

    async def _command(self, name: str, call: Callable[[ActionAsync], Awaitable[Any]]) -> None:
        if self._action is None:
            raise AutopilotError(f"{name}: autopilot not connected")
        for attempt in range(self.command_retries + 1):
            try:
                await call(self._action)
                return
            except ActionError as exc:
                retry = exc.result in RETRYABLE and attempt < self.command_retries
                self._log.warning("autopilot_command_failed", command=name,
                                  result=exc.result.name, attempt=attempt + 1, retry=retry)
                if not retry:
                    raise AutopilotError(f"{name}: {exc.result.name}") from None
                await asyncio.sleep(RETRY_BACKOFF_S * (attempt + 1))

    # -- telemetry plumbing -----------------------------------------------------------------

    def _own(self, coro: Awaitable[None]) -> asyncio.Task[None]:
        task = asyncio.ensure_future(coro)
        self._tasks.add(task)
        task.add_done_callback(self._ended)
        return task

    def _ended(self, task: asyncio.Task[None]) -> None:
        """A telemetry stream's task is gone: a failure is logged, never silent (the
        vehicle's state would freeze where the stream stopped)."""
        self._tasks.discard(task)
        if not task.cancelled() and task.exception() is not None:
            self._log.error("telemetry_stream_failed", error=repr(task.exception()))

    def follow(self, stream: AsyncIterator[Any],
               apply: Callable[[Any], None]) -> asyncio.Task[None]:
        """Apply each sample of a MAVSDK stream (another plugin's, on this vehicle) to the
        telemetry as the autopilot's own streams are, waking `wait_for`; the task is owned
        here and returned, for its plugin to end it before destroying itself."""
        return self._own(self._follow(stream, apply))

    async def _follow(self, stream: AsyncIterator[Any], apply: Callable[[Any], None]) -> None:
        try:
            async for sample in stream:
                apply(sample)
                self.telemetry.updated_at = time.monotonic()
                for listener in self._listeners:
                    listener(self.telemetry)
                update, self._update = self._update, asyncio.Event()
                update.set()
        finally:
            with contextlib.suppress(Exception):
                await stream.aclose()  # type: ignore[attr-defined]

    def _on_connected(self, connected: bool) -> None:
        if connected != self.telemetry.connected:
            self._log.warning("autopilot_link", connected=connected)
        self.telemetry.connected = bool(connected)

    def _on_position(self, p: Any) -> None:
        t = self.telemetry
        t.lat, t.lon = p.latitude_deg, p.longitude_deg
        t.abs_alt_m, t.rel_alt_m = p.absolute_altitude_m, p.relative_altitude_m

    def _on_home(self, h: Any) -> None:
        t = self.telemetry
        t.home_lat, t.home_lon, t.home_abs_alt_m = (
            h.latitude_deg, h.longitude_deg, h.absolute_altitude_m
        )

    def _on_battery(self, b: Any) -> None:
        self.telemetry.battery_pct = float(b.remaining_percent)
        self.telemetry.battery_v = float(b.voltage_v)

    def _on_in_air(self, in_air: bool) -> None:
        self.telemetry.in_air = bool(in_air)

    def _on_armed(self, armed: bool) -> None:
        self.telemetry.armed = bool(armed)

    def _on_flight_mode(self, mode: Any) -> None:
        self.telemetry.flight_mode = getattr(mode, "name", str(mode))

    def _on_health(self, ok: bool) -> None:
        self.telemetry.health_ok = bool(ok)

    def _on_attitude(self, a: Any) -> None:
        t = self.telemetry
        t.heading_deg = float(a.yaw_deg) % 360.0
        t.pitch_deg, t.roll_deg = float(a.pitch_deg), float(a.roll_deg)
