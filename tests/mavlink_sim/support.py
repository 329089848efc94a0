"""Helpers for the stub-autopilot tests: a stub on free ports, MAVSDK connected to it."""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import os
import shutil
import tempfile
from collections.abc import AsyncIterator, Awaitable, Callable
from dataclasses import dataclass
from typing import Any, TypeVar

from mavsdk.asyncio import Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.camera import CameraAsync
from mavsdk.asyncio.plugins.mission import MissionAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

from mavlink_sim import DEFAULT_HOME, StubConfig, StubFleet
from mavlink_sim.autopilot import Autopilot
from mavlink_sim.dialect import CAMERA_COMPID
from mavlink_sim.dialect import mavlink as M
from mavlink_sim.telemetry import Now
from tests.support import ProcessGroup, free_port_block

T = TypeVar("T")
NAN = math.nan
GCS = (245, 190)
WAIT_S = 20.0  # generous: the machine is shared and MAVSDK's commands wait on threads


async def first(
    stream: AsyncIterator[T],
    accept: Callable[[T], bool] = lambda _: True,
    timeout_s: float = WAIT_S,
) -> T:
    """The first value of a MAVSDK stream that passes `accept`; the stream is closed after."""

    async def scan() -> T:
        async with contextlib.aclosing(stream):  # type: ignore[type-var]
            async for value in stream:
                if accept(value):
                    return value
        raise AssertionError("stream ended")

    return await asyncio.wait_for(scan(), timeout_s)


class Recorder:
    """Collects every value of a MAVSDK stream in a background task."""

    def __init__(self, stream: AsyncIterator[Any]) -> None:
        self.values: list[Any] = []
        self._stream = stream
        self._task = asyncio.create_task(self._run())

    async def _run(self) -> None:
        async with contextlib.aclosing(self._stream):  # type: ignore[type-var]
            async for value in self._stream:
                self.values.append(value)

    async def wait_for(self, accept: Callable[[Any], bool], timeout_s: float = WAIT_S) -> Any:
        async def poll() -> Any:
            while True:
                for value in self.values:
                    if accept(value):
                        return value
                await asyncio.sleep(0.02)

        return await asyncio.wait_for(poll(), timeout_s)

    async def stop(self) -> None:
        self._task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await self._task


@dataclass
class Drone:
    """One MAVSDK connection and its plugins."""

    mavsdk: Mavsdk
    system: Any
    telemetry: TelemetryAsync
    action: ActionAsync
    mission: MissionAsync


async def connect(
    port: int, *, sysid: int = 245, compid: int = 190, cleanup: list[Any]
) -> Drone:
    """MAVSDK listening on udpin://127.0.0.1:port, returned once the autopilot is there. The
    instance and then its plugins go into `cleanup`, for `destroy_all`."""
    mavsdk = Mavsdk(Configuration.create_manual(sysid, compid, True))
    cleanup.append(mavsdk)
    await mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}")
    system = await mavsdk.first_autopilot(timeout_s=WAIT_S)
    assert system is not None, f"no autopilot on udp port {port}"
    drone = Drone(mavsdk, system, TelemetryAsync(system), ActionAsync(system),
                  MissionAsync(system))
    cleanup.extend((drone.telemetry, drone.action, drone.mission))
    return drone


def destroy_all(cleanup: list[Any]) -> None:
    """Plugins before their instance, one after the other on this thread. Left to the garbage
    collector, a plugin can be destroyed on an executor's thread (the last reference to it an
    unfinished call's) while its instance is: MAVSDK aborts the process."""
    for obj in reversed(cleanup):
        obj.destroy()


async def healthy(drone: Drone) -> None:
    await first(drone.telemetry.subscribe_health_all_ok(), bool)


async def airborne(drone: Drone, altitude_m: float = 10.0) -> None:
    """Healthy, armed, taken off and at `altitude_m` above home."""
    await healthy(drone)
    await drone.action.set_takeoff_altitude(altitude_m)
    await drone.action.arm()
    await drone.action.takeoff()
    await first(
        drone.telemetry.subscribe_position(), lambda p: p.relative_altitude_m > altitude_m - 0.5
    )


async def take_photo(drone: Drone) -> Any:
    """MAVSDK's camera plugin takes one photo with the stub's camera; its CaptureInfo."""
    camera = CameraAsync(drone.system)
    await first(camera.subscribe_camera_list(), lambda cams: len(cams.cameras) == 1)
    captures = Recorder(camera.subscribe_capture_info())
    await asyncio.sleep(0.2)  # the subscription is in place before the shot
    await camera.take_photo(CAMERA_COMPID)
    info = await captures.wait_for(lambda c: c.is_success)
    await captures.stop()
    return info


@dataclass
class Stub:
    fleet: StubFleet
    port: int  # MAVSDK's port for the first vehicle
    control: str

    def state(self, k: int = 0) -> dict[str, Any]:
        return self.fleet.autopilots[k].snapshot(self.fleet.clock.now())

    def inject(self, spec: str) -> dict[str, Any]:
        return self.fleet.control({"cmd": "fault", "spec": spec})


def short_tempdir() -> str:
    """A directory short enough for Unix socket paths (pytest's tmp_path can be too long)."""
    return tempfile.mkdtemp(prefix="ms-")


StubFactory = Callable[..., Awaitable[Stub]]


@contextlib.asynccontextmanager
async def stub_factory() -> AsyncIterator[StubFactory]:
    fleets: list[StubFleet] = []
    dirs: list[str] = []

    async def start(**overrides: Any) -> Stub:
        count = overrides.get("count", 1)
        port = free_port_block(count)
        d = short_tempdir()
        dirs.append(d)
        settings: dict[str, Any] = {
            "mavlink_port": port,
            "local_port": 0,
            "speedup": 20.0,
            "control_path": os.path.join(d, "ctl.sock"),
        }
        settings.update(overrides)
        fleet = StubFleet(StubConfig(**settings))
        await fleet.__aenter__()
        fleets.append(fleet)
        return Stub(fleet, port, settings["control_path"])

    try:
        yield start
    finally:
        for fleet in fleets:
            await fleet.close()
        for d in dirs:
            shutil.rmtree(d, ignore_errors=True)


def start_stub_process(procs: ProcessGroup, *args: str) -> tuple[Any, dict[str, Any]]:
    """`pvswarm stub-autopilot ARGS` as a child process; returns it and its ready line."""
    proc = procs.pvswarm("--log-format", "json", "stub-autopilot", *args)
    assert proc.stdout is not None
    line = proc.stdout.readline()
    if not line:
        err = proc.stderr.read().decode() if proc.stderr else ""
        raise AssertionError(f"stub did not start: {err[-2000:]}")
    return proc, json.loads(line)


class Sim:
    """An Autopilot driven by a hand-held clock: `speedup` sim seconds per link second."""

    def __init__(self, speedup: float = 1.0, **kwargs: Any) -> None:
        self.ap = Autopilot(0, DEFAULT_HOME, speedup=speedup, **kwargs)
        self.speedup = speedup
        self.link = 0.0
        self.sent: list[Any] = []
        self.ap.tick(self.now())

    def now(self) -> Now:
        return Now(self.link * self.speedup, self.link, 1.8e9 + self.link)

    def run(self, link_s: float, step: float = 0.05) -> list[Any]:
        out = []
        for _ in range(round(link_s / step)):
            self.link += step
            out += [m for _, m in self.ap.tick(self.now())]
        self.sent += out
        return out

    def send(self, msg: Any) -> list[Any]:
        return [m for _, m in self.ap.receive(msg, GCS, self.now())]

    def command(self, command: int, *params: float) -> int:
        p = list(params) + [NAN] * (7 - len(params))
        out = self.send(M.MAVLink_command_long_message(1, 1, command, 0, *p))
        return next(m.result for m in out if m.get_type() == "COMMAND_ACK")

    def texts(self) -> list[str]:
        return [m.text.rstrip("\t") for m in self.sent if m.get_type() == "STATUSTEXT"]
