"""Runs N stub vehicles in one process: their UDP endpoints, one shared tick loop, and the
control channel. This is the asyncio edge around the sans-IO Autopilot objects.

The tick loop runs at the wall rate of the fastest stream (100 Hz with PX4's rates, for
ATTITUDE; 20 Hz with the light profile), never below 20 Hz: each tick advances every vehicle
to the current simulated time and sends its due streams. One loop for all vehicles keeps
wake-ups per second constant as `--count` grows.
"""

from __future__ import annotations

import asyncio
import contextlib
import errno
import os
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import structlog

from mavlink_sim import geo
from mavlink_sim.autopilot import Autopilot
from mavlink_sim.battery import BatteryConfig
from mavlink_sim.camera import DEFAULT_CAMERA
from mavlink_sim.clock import SimClock
from mavlink_sim.control import ControlServer
from mavlink_sim.endpoint import LOOPBACK, VehicleEndpoint
from mavlink_sim.faults import FaultSpec, parse_fault
from mavlink_sim.params import ParamStore
from mavlink_sim.streams import PROFILES, profile_rates
from mavlink_sim.vehicle import Home, VehicleConfig
from survey.camera import CameraModel, camera_preset

log = structlog.get_logger()

PX4_REMOTE_PORT_BASE = 14540
PX4_LOCAL_PORT_BASE = 14580
# Topaz Solar Farm, San Luis Obispo County, California: a 550 MW plant of ~9 million panels
# on the Carrizo Plain (approx. 35.383 N, 120.067 W, ground ~600 m AMSL).
DEFAULT_HOME = Home(35.3833, -120.0667, 600.0)
MIN_TICK_HZ = 20.0
MAX_TICK_HZ = 100.0
SECONDS_PER_MAH_A = 3.6  # 1 mAh is 3.6 ampere-seconds
MIN_ENDURANCE_S = 60.0
MAX_ENDURANCE_S = 4 * 3600.0


@dataclass
class StubConfig:
    """Everything `pvswarm stub-autopilot` can set."""

    instance: int = 0
    count: int = 1
    speedup: float = 1.0
    home: Home = DEFAULT_HOME
    spacing_m: float = 5.0  # vehicle i starts i * spacing_m east of home, like PX4's multi-SITL
    mavlink_port: int = PX4_REMOTE_PORT_BASE
    local_port: int = PX4_LOCAL_PORT_BASE  # 0: an ephemeral port per vehicle
    control_path: str | None = None
    faults: list[FaultSpec] = field(default_factory=list)
    profile: str = "px4"
    params: dict[str, float] = field(default_factory=dict)
    vehicle: VehicleConfig = field(default_factory=VehicleConfig)
    camera: CameraModel = field(default_factory=lambda: camera_preset(DEFAULT_CAMERA))
    gimbal: bool = True
    endurance_s: float | None = None  # flight time at cruise on a full battery (sets capacity)
    homes: list[Home] = field(default_factory=list)  # one per vehicle; overrides home/spacing

    def battery(self) -> BatteryConfig:
        """The pack: `vehicle`'s, sized for `endurance_s` of cruise when that is given."""
        pack = self.vehicle.battery
        if self.endurance_s is None:
            return pack
        return replace(pack, capacity_mah=self.endurance_s * pack.cruise_a / SECONDS_PER_MAH_A)

    def home_of(self, k: int) -> Home:
        """Home of the k-th vehicle of this process."""
        if self.homes:
            return self.homes[k]
        instance = self.instance + k
        lat, lon = geo.offset(self.home.lat, self.home.lon, 0.0, instance * self.spacing_m)
        return Home(lat, lon, self.home.alt)

    def check(self) -> None:
        """Raise ValueError naming the first bad setting."""
        if not 0 <= self.instance <= 248:
            raise ValueError("instance must be 0-248 (system ids 1-249)")
        if not 1 <= self.count <= 249 - self.instance:
            raise ValueError("count must be >= 1 and keep every system id <= 249")
        if not 0.01 <= self.speedup <= 1000:
            raise ValueError("speedup must be between 0.01 and 1000")
        if not geo.valid_lat_lon(self.home.lat, self.home.lon) or not -500 <= self.home.alt <= 9000:
            raise ValueError(
                "home must be LAT,LON,ALT: lat -90..90, lon -180..180, alt -500..9000 m"
            )
        top = self.instance + self.count - 1
        if not (self.mavlink_port >= 1 and self.mavlink_port + top <= 65535):
            raise ValueError("mavlink port base out of range")
        if self.local_port and not (self.local_port >= 1 and self.local_port + top <= 65535):
            raise ValueError("local port base out of range")
        if self.control_path is not None and len(os.fsencode(self.control_path)) > 107:
            raise ValueError(
                f"control path is too long for a Unix socket (max 107 bytes): {self.control_path}"
            )
        if self.profile not in PROFILES:
            raise ValueError(f"telemetry profile must be one of {sorted(PROFILES)}")
        if self.endurance_s is not None and not (
            MIN_ENDURANCE_S <= self.endurance_s <= MAX_ENDURANCE_S
        ):
            raise ValueError(
                f"endurance must be {MIN_ENDURANCE_S:g}-{MAX_ENDURANCE_S:g} s of flight"
            )
        if self.homes and len(self.homes) != self.count:
            raise ValueError(f"give one home per vehicle ({self.count}), or one for all")
        for home in self.homes:
            if not geo.valid_lat_lon(home.lat, home.lon) or not -500 <= home.alt <= 9000:
                raise ValueError(f"home {home} out of range")
        ParamStore(self.params)  # raises for unknown names or out-of-range values
        wrong = [
            f.describe()
            for f in self.faults
            if f.instance is not None and not self.instance <= f.instance <= top
        ]
        if wrong:
            raise ValueError(f"fault for an instance this process does not run: {', '.join(wrong)}")


class StubFleet:
    """The vehicles of one process; `async with` starts and stops them."""

    def __init__(self, config: StubConfig) -> None:
        config.check()
        self.config = config
        self.clock = SimClock(config.speedup)
        self.autopilots: list[Autopilot] = []
        self.endpoints: list[VehicleEndpoint] = []
        self._control: ControlServer | None = None
        self._ticker: asyncio.Task[None] | None = None

    async def __aenter__(self) -> StubFleet:
        try:
            await self._start()
        except BaseException:
            await self.close()
            raise
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    async def _start(self) -> None:
        c = self.config
        loop = asyncio.get_running_loop()
        vehicle = replace(c.vehicle, battery=c.battery())
        for k in range(c.count):
            instance = c.instance + k
            home = c.home_of(k)
            autopilot = Autopilot(
                instance,
                home,
                speedup=c.speedup,
                profile=c.profile,
                params=c.params,
                config=vehicle,
                faults=c.faults,
                camera=c.camera,
                gimbal=c.gimbal,
            )
            local = c.local_port + instance if c.local_port else 0
            endpoint = VehicleEndpoint(autopilot, c.mavlink_port + instance, self.clock.now)
            try:
                _, protocol = await loop.create_datagram_endpoint(
                    _factory(endpoint), local_addr=(LOOPBACK, local)
                )
            except OSError as exc:
                if exc.errno == errno.EADDRINUSE:
                    raise OSError(
                        exc.errno,
                        f"UDP port {local} is in use (instance {instance}); "
                        "pick another --local-port base or 0",
                    ) from exc
                raise
            self.autopilots.append(autopilot)
            self.endpoints.append(protocol)
            log.info(
                "stub_vehicle_started",
                instance=instance,
                sysid=autopilot.sysid,
                local_port=protocol.local_port,
                remote=f"{LOOPBACK}:{c.mavlink_port + instance}",
                home=[round(home.lat, 7), round(home.lon, 7), home.alt],
                speedup=c.speedup,
                camera=c.camera.name,
                battery_mah=round(vehicle.battery.capacity_mah),
            )
        if c.control_path:
            self._control = ControlServer(c.control_path, self)
            await self._control.start()
            log.info("control_channel_listening", path=c.control_path)
        self._ticker = asyncio.create_task(self._tick_forever(), name="stub-tick")

    async def close(self) -> None:
        if self._ticker is not None:
            self._ticker.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._ticker
            self._ticker = None
        if self._control is not None:
            await self._control.close()
            self._control = None
        for endpoint in self.endpoints:
            if endpoint.transport is not None:
                endpoint.transport.close()
        self.endpoints.clear()

    async def _tick_forever(self) -> None:
        loop = asyncio.get_running_loop()
        fastest = max(profile_rates(PROFILES[self.config.profile], self.config.speedup))
        period = 1.0 / min(MAX_TICK_HZ, max(MIN_TICK_HZ, fastest))
        next_at = loop.time()
        while True:
            now = self.clock.now()
            for endpoint in self.endpoints:
                try:
                    endpoint.send(endpoint.autopilot.tick(now))
                except Exception:
                    log.exception("vehicle_tick_failed", instance=endpoint.autopilot.instance)
            next_at = max(next_at + period, loop.time())
            await asyncio.sleep(next_at - loop.time())

    # --- control channel ----------------------------------------------------------------

    def control(self, request: dict[str, Any]) -> dict[str, Any]:
        """Answer one control request (see mavlink_sim.control for the protocol)."""
        cmd = request["cmd"]
        now = self.clock.now()
        targets = self._targets(request.get("instance"))
        if cmd == "ping":
            return {
                "ok": True,
                "instances": [a.instance for a in self.autopilots],
                "speedup": self.config.speedup,
                "sim_time_s": round(now.sim, 3),
                "ports": {
                    str(e.autopilot.instance): {"local": e.local_port, "remote": e.remote[1]}
                    for e in self.endpoints
                },
                "datagrams": {
                    str(e.autopilot.instance): {"sent": e.sent, "received": e.received}
                    for e in self.endpoints
                },
            }
        if cmd == "state":
            return {"ok": True, "vehicles": [a.snapshot(now) for a in targets]}
        if cmd == "fault":
            spec = parse_fault(str(request.get("spec", "")))
            if spec.instance is not None:
                targets = self._targets(spec.instance)
            applied: list[int] = []
            scheduled: list[int] = []
            for autopilot in targets:
                endpoint = self.endpoints[self.autopilots.index(autopilot)]
                endpoint.send(autopilot.inject(spec, now))
                (scheduled if spec.trigger else applied).append(autopilot.instance)
            return {
                "ok": True,
                "fault": spec.describe(),
                "applied": applied,
                "scheduled": scheduled,
            }
        if cmd == "clear":
            kind = str(request.get("fault", ""))
            for autopilot in targets:
                self.endpoints[self.autopilots.index(autopilot)].send(autopilot.clear(kind, now))
            return {"ok": True, "cleared": kind, "instances": [a.instance for a in targets]}
        if cmd == "param":
            name = str(request.get("name", ""))
            values = {}
            for autopilot in targets:
                if "value" in request:
                    value = float(request["value"])
                    if not autopilot.params.set(name, value):
                        raise ValueError(f"parameter {name}={value!r} is unknown or out of range")
                try:
                    values[str(autopilot.instance)] = autopilot.params[name]
                except KeyError:
                    raise ValueError(f"unknown parameter {name!r}") from None
            return {"ok": True, "name": name, "values": values}
        if cmd == "swap-battery":
            refused = [
                f"instance {a.instance}: {why}"
                for a in targets
                if (why := a.swap_refusal()) is not None
            ]
            if refused:  # all or none: a crew swaps the batteries it was told to
                raise ValueError("battery swap refused: " + "; ".join(refused))
            for autopilot in targets:
                autopilot.swap_battery(now)
            return {"ok": True, "swapped": [a.instance for a in targets]}
        raise ValueError(
            f"unknown cmd {cmd!r} (ping, state, fault, clear, param, swap-battery)"
        )

    def _targets(self, instance: object) -> list[Autopilot]:
        if instance is None:
            return list(self.autopilots)
        if not isinstance(instance, int) or isinstance(instance, bool):
            raise ValueError("instance must be an integer")
        found = [a for a in self.autopilots if a.instance == instance]
        if not found:
            raise ValueError(
                f"no vehicle with instance {instance} here "
                f"(instances {[a.instance for a in self.autopilots]})"
            )
        return found


def _factory(endpoint: VehicleEndpoint) -> Callable[[], VehicleEndpoint]:
    return lambda: endpoint


async def run(config: StubConfig, stop: asyncio.Event) -> None:
    """Run the vehicles until `stop` is set."""
    async with StubFleet(config):
        await stop.wait()


def parse_faults(texts: list[str]) -> list[FaultSpec]:
    return [parse_fault(t) for t in texts]
