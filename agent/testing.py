"""Test helpers for code built on the agent's seams, in the spirit of `structlog.testing`: a
manual clock and a fake vehicle that flies on it, so a behaviour that takes minutes of flight
runs in milliseconds and every state of it can be reached from a test.

    clock = ManualClock()
    vehicle = FakeVehicle(clock, home=(37.44, -5.99))
    ... start the executor with vehicle= and clock= ...
    assert await clock.run_until(lambda: vehicle.telemetry.in_air)

`ManualClock.run_until` lets every runnable task run and, when they all wait (work handed to
threads included: `run_in_executor` is counted), jumps to the next deadline (a sleep, a
vehicle arriving), until the condition holds.
"""

from __future__ import annotations

import asyncio
import heapq
import itertools
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from agent.clock import wait_event
from agent.failsafe_rules import RECOMMENDED
from agent.kb.safety import SafetyVolumes
from agent.vehicle import AutopilotError, Telemetry
from auction.geo import LocalFrame

EPOCH_OFFSET_S = 1_700_000_000.0  # ManualClock.time() = this + monotonic(): a plausible date
IDLE_TURNS = 30  # event-loop turns with no work in threads before time may move on
THREAD_POLL_S = 0.0005  # how often a step looks again at work in threads (SQLite, OpenCV)


@dataclass(order=True)
class _Timer:
    at: float
    seq: int
    callback: Callable[[], None]
    cancelled: bool = False


class ManualClock:
    """A clock that moves only when told: `advance(s)` or `run_until(condition)`."""

    def __init__(self, start: float = 1000.0) -> None:
        self._now = start
        self._timers: list[_Timer] = []
        self._seq = itertools.count()
        self._listeners: list[Callable[[float], None]] = []
        self._in_threads = 0
        self._watched: asyncio.AbstractEventLoop | None = None

    def monotonic(self) -> float:
        return self._now

    def time(self) -> float:
        return EPOCH_OFFSET_S + self._now

    def call_at(self, at: float, callback: Callable[[], None]) -> _Timer:
        timer = _Timer(at, next(self._seq), callback)
        heapq.heappush(self._timers, timer)
        return timer

    def on_advance(self, listener: Callable[[float], None]) -> None:
        """Call `listener(now)` every time the clock moves (before due sleeps wake)."""
        self._listeners.append(listener)

    async def sleep(self, seconds: float) -> None:
        if seconds <= 0:
            await asyncio.sleep(0)
            return
        future: asyncio.Future[None] = asyncio.get_running_loop().create_future()

        def wake() -> None:
            if not future.done():
                future.set_result(None)

        timer = self.call_at(self._now + seconds, wake)
        try:
            await future
        finally:
            timer.cancelled = True

    def next_deadline(self) -> float | None:
        while self._timers and self._timers[0].cancelled:
            heapq.heappop(self._timers)
        return self._timers[0].at if self._timers else None

    def advance(self, seconds: float) -> None:
        """Move time forward by `seconds`, firing every timer that falls due on the way."""
        target = self._now + max(0.0, seconds)
        while (due := self.next_deadline()) is not None and due <= target:
            self._move_to(max(due, self._now))
            timer = heapq.heappop(self._timers)
            timer.callback()
        self._move_to(target)

    def _move_to(self, now: float) -> None:
        if now != self._now:
            self._now = now
            for listener in self._listeners:
                listener(now)

    def _count_thread_work(self, loop: asyncio.AbstractEventLoop) -> None:
        """Count the loop's work in threads, so a step waits for it before time moves."""
        if self._watched is loop:
            return
        self._watched = loop
        original = loop.run_in_executor

        def counted(executor: Any, func: Callable[..., Any], *args: Any) -> asyncio.Future[Any]:
            future = original(executor, func, *args)
            self._in_threads += 1
            future.add_done_callback(self._thread_work_done)
            return future

        loop.run_in_executor = counted  # type: ignore[method-assign,assignment]

    def _thread_work_done(self, _future: asyncio.Future[Any]) -> None:
        self._in_threads -= 1

    async def settle(self) -> None:
        """Let every task that can run, run, and threads finish what they were given."""
        self._count_thread_work(asyncio.get_running_loop())
        idle = 0
        while idle < IDLE_TURNS:
            busy = self._in_threads > 0
            await asyncio.sleep(THREAD_POLL_S if busy else 0)
            idle = 0 if busy else idle + 1

    async def run_until(self, condition: Callable[[], bool], timeout_s: float = 600.0) -> bool:
        """Run the tasks, jumping from deadline to deadline, until `condition()` holds (True)
        or `timeout_s` of this clock's time passed or nothing is left to wait for (False)."""
        end = self._now + timeout_s
        while True:
            await self.settle()
            if condition():
                return True
            due = self.next_deadline()
            if due is None or due > end:
                return False
            self.advance(due - self._now)


class FakeVehicle:
    """A vehicle that flies straight lines at constant speed on a ManualClock, turning to a
    goto's heading at `yaw_rate_deg_s` (without one it faces where it flies).

    Commands are recorded in `commands`; `fail_next(name, why)` makes the next such command
    raise AutopilotError. The battery drains at `drain_pct_per_s` while in the air;
    `set_battery`, `lose_link`, `failsafe` and `push` change the state as a real vehicle
    would.
    """

    def __init__(self, clock: ManualClock, *, home: tuple[float, float],
                 speed_m_s: float = 8.0, climb_m_s: float = 3.0, battery_pct: float = 100.0,
                 drain_pct_per_s: float = 0.0, yaw_rate_deg_s: float = 60.0,
                 telemetry_hz: float = 10.0) -> None:
        self.clock = clock
        self.frame = LocalFrame(home[0], home[1], 0.0)
        self.speed_m_s = speed_m_s
        self.climb_m_s = climb_m_s
        self.drain_pct_per_s = drain_pct_per_s
        self.yaw_rate_deg_s = yaw_rate_deg_s
        self.telemetry_period_s = 1.0 / telemetry_hz
        self._tick: object | None = None
        self._heading_target: float | None = None
        self.commands: list[str] = []
        self._failing: dict[str, str] = {}
        self._position = np.zeros(3)  # east, north, up of home
        self._target: np.ndarray | None = None
        self._landing = False
        self._last = clock.monotonic()
        self._arrival: object | None = None
        self._changed = asyncio.Event()
        self._telemetry = Telemetry(
            connected=True, home_lat=home[0], home_lon=home[1], home_abs_alt_m=0.0,
            battery_pct=battery_pct, battery_v=16.0, health_ok=True, flight_mode="HOLD",
            heading_deg=0.0, pitch_deg=0.0, roll_deg=0.0,
        )
        self._publish()
        clock.on_advance(self._step)

    @property
    def telemetry(self) -> Telemetry:
        return self._telemetry

    # -- test controls ---------------------------------------------------------------------

    def fail_next(self, command: str, why: str = "COMMAND_DENIED") -> None:
        self._failing[command] = why

    def set_battery(self, pct: float) -> None:
        self._telemetry.battery_pct = pct
        self._changed.set()

    def lose_link(self) -> None:
        """The link drops: the vehicle flies on, but telemetry stops and commands fail."""
        self._telemetry.connected = False
        self._changed.set()

    def failsafe(self, mode: str = "RETURN_TO_LAUNCH") -> None:
        """The autopilot takes over (low battery, geofence...): it returns home by itself."""
        self._fly_home()
        self._telemetry.flight_mode = mode

    def push(self, east_m: float, north_m: float) -> None:
        """A gust: the leg being flown ends up this far off where it was told to go."""
        if self._target is not None:
            self._step(self.clock.monotonic())
            self._target = self._target + np.array([east_m, north_m, 0.0])
            self._position = self._position + np.array([east_m, north_m, 0.0])
            self._schedule_arrival()
            self._publish()

    # -- the Vehicle protocol --------------------------------------------------------------

    async def arm(self) -> None:
        self._command("arm")
        self._telemetry.armed = True

    async def takeoff(self, rel_alt_m: float) -> None:
        self._command(f"takeoff {rel_alt_m:g}", "takeoff")
        if not self._telemetry.armed:
            raise AutopilotError("takeoff: not armed")
        self._set_target(np.array([self._position[0], self._position[1], rel_alt_m]),
                         "TAKEOFF")

    async def goto(self, lat: float, lon: float, rel_alt_m: float,
                   heading_deg: float | None = None) -> None:
        yaw = "" if heading_deg is None else f" yaw {heading_deg:g}"
        self._command(f"goto {lat:.6f} {lon:.6f} {rel_alt_m:g}{yaw}", "goto")
        if not self._telemetry.in_air:
            raise AutopilotError("goto: not flying")
        east, north, _ = self.frame.to_enu([lat], [lon], [0.0])[0]
        self._heading_target = heading_deg
        self._set_target(np.array([east, north, rel_alt_m]), "HOLD")

    async def set_speed(self, speed_m_s: float) -> None:
        self._command(f"speed {speed_m_s:g}", "speed")
        self._step(self.clock.monotonic())
        self.speed_m_s = speed_m_s
        self._schedule_arrival()

    async def return_to_launch(self) -> None:
        self._command("return_to_launch")
        self._fly_home()

    async def land(self) -> None:
        self._command("land")
        self._landing = True
        self._set_target(np.array([self._position[0], self._position[1], 0.0]), "LAND")

    async def wait_for(self, predicate: Callable[[Telemetry], bool], timeout_s: float) -> bool:
        deadline = self.clock.monotonic() + timeout_s
        while not predicate(self._telemetry):
            remaining = deadline - self.clock.monotonic()
            if remaining <= 0:
                return False
            self._changed.clear()
            await wait_event(self.clock, self._changed, remaining)
        return True

    # -- kinematics ------------------------------------------------------------------------

    def _command(self, text: str, name: str | None = None) -> None:
        self.commands.append(text)
        why = self._failing.pop(name or text, None)
        if why is not None:
            raise AutopilotError(f"{name or text}: {why}")
        if not self._telemetry.connected:
            raise AutopilotError(f"{name or text}: CONNECTION_ERROR")

    def _fly_home(self) -> None:
        self._landing = True
        self._set_target(np.array([0.0, 0.0, 0.0]), "RETURN_TO_LAUNCH")

    def _set_target(self, target: np.ndarray, mode: str) -> None:
        self._step(self.clock.monotonic())
        self._target = target
        self._telemetry.flight_mode = mode
        if mode not in {"LAND", "RETURN_TO_LAUNCH"}:
            self._landing = False
        if target[2] > 0:
            self._telemetry.in_air = True
        self._schedule_arrival()
        self._publish()

    def _travel_time(self, target: np.ndarray) -> float:
        horizontal = float(np.hypot(*(target[:2] - self._position[:2])))
        vertical = abs(float(target[2] - self._position[2]))
        return max(horizontal / self.speed_m_s, vertical / self.climb_m_s)

    def _schedule_arrival(self) -> None:
        if self._arrival is not None:
            self._arrival.cancelled = True  # type: ignore[attr-defined]
        if self._target is not None:
            at = self.clock.monotonic() + self._travel_time(self._target)
            self._arrival = self.clock.call_at(at, lambda: None)
            if self._tick is None:
                self._next_tick()

    def _next_tick(self) -> None:
        """While moving, telemetry comes `telemetry_hz` times a second (the clock stops
        there, so a wait on the position sees it as a real stream's)."""
        if self._target is None or np.allclose(self._position, self._target):
            self._tick = None
            return
        self._tick = self.clock.call_at(self.clock.monotonic() + self.telemetry_period_s,
                                        self._next_tick)

    def _step(self, now: float) -> None:
        dt, self._last = now - self._last, now
        if dt <= 0 or self._target is None:
            return
        if self._telemetry.in_air:
            self._telemetry.battery_pct = max(0.0, self._telemetry.battery_pct
                                              - self.drain_pct_per_s * dt)
        total = self._travel_time(self._target)
        self._turn(dt)
        if total <= dt:
            self._position = self._target.copy()
        else:
            self._position = self._position + (self._target - self._position) * (dt / total)
        if self._landing and self._position[2] <= 0 and np.allclose(self._position,
                                                                    self._target):
            self._telemetry.in_air = False
            self._telemetry.armed = False
            self._telemetry.flight_mode = "HOLD"
            self._target = None
            self._landing = False
        self._publish()

    def _turn(self, dt: float) -> None:
        """Turn toward the goto's heading (or the direction of travel) at the yaw rate."""
        assert self._target is not None
        want = self._heading_target
        if want is None:
            east, north = (self._target - self._position)[:2]
            if math.hypot(east, north) < 1e-6:
                return
            want = math.degrees(math.atan2(east, north)) % 360.0
        heading = self._telemetry.heading_deg
        error = (want - heading + 180.0) % 360.0 - 180.0
        step = max(-self.yaw_rate_deg_s * dt, min(self.yaw_rate_deg_s * dt, error))
        self._telemetry.heading_deg = (heading + step) % 360.0

    def _publish(self) -> None:
        if not self._telemetry.connected:
            return
        lat, lon, _ = self.frame.to_geodetic(self._position[None, :])[0]
        t = self._telemetry
        t.lat, t.lon = float(lat), float(lon)
        t.rel_alt_m = float(self._position[2])
        t.abs_alt_m = t.home_abs_alt_m + t.rel_alt_m
        t.updated_at = self.clock.monotonic()
        self._changed.set()


FAKE_PARAMS: dict[str, float] = {**RECOMMENDED, "GF_MAX_HOR_DIST": 0.0, "GF_MAX_VER_DIST": 0.0,
                                  "COM_OF_LOSS_T": 1.0, "RTL_RETURN_ALT": 30.0}
"""A complete failsafe set the pre-flight accepts (the recommended one)."""


class FakeSafety:
    """The safety side of a FakeVehicle (`agent.preflight.SafetyLink`): parameters from
    `params` (a name missing reads as None), uploads recorded in the vehicle's `commands`
    (`upload_fence N`, `upload_rally N`, N items) so a test sees their order against `arm`."""

    def __init__(self, vehicle: FakeVehicle, params: dict[str, float] | None = None) -> None:
        self.vehicle = vehicle
        self.params = dict(FAKE_PARAMS if params is None else params)
        self.fence = SafetyVolumes()
        self.rally = SafetyVolumes()
        self.reads = 0

    async def read_parameters(self, types: Mapping[str, str]) -> dict[str, float | None]:
        self.reads += 1
        return {name: self.params.get(name) for name in types}

    async def upload_fence(self, volumes: SafetyVolumes) -> None:
        self.vehicle._command(f"upload_fence {volumes.fence_items}", "upload_fence")
        self.fence = volumes

    async def upload_rally(self, volumes: SafetyVolumes) -> None:
        self.vehicle._command(f"upload_rally {len(volumes.rally)}", "upload_rally")
        self.rally = volumes

    async def fence_areas(self) -> int:
        return len(self.fence.areas())


def distance_m(a: tuple[float, float], b: tuple[float, float]) -> float:
    """Metres between two (lat, lon) points, for assertions on where a vehicle went."""
    frame = LocalFrame(a[0], a[1], 0.0)
    east, north, _ = frame.to_enu([b[0]], [b[1]], [0.0])[0]
    return math.hypot(float(east), float(north))
