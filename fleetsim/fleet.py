"""The simulated fleet's processes: one stub autopilot and one agent per drone, on loopback.

Each drone gets a work folder with its agent config, knowledge base, captures, track and
logs. Every process runs in its own session and is killed with its whole group, so a
killed drone leaves nothing behind and the launcher's exit leaves nothing running.
"""

from __future__ import annotations

import asyncio
import contextlib
import ctypes
import json
import os
import secrets
import signal
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import structlog

from agent.failsafe_rules import params_file
from fleetsim.ports import free_loopback_port
from survey.camera import PRESETS, CameraModel

log = structlog.get_logger(__name__)

PR_SET_PDEATHSIG = 1
STUB_START_S = 30.0  # a stub autopilot prints its ready line within this
STOP_GRACE_S = 10.0  # after SIGTERM, a process gets this long before SIGKILL
PIPE_CHUNK = 65536
LEASE_MS = 1000
LARGE_FLEET_ABOVE = 8
LARGE_FLEET_LEASE_MS = 30_000
LARGE_FLEET_ROUND_TIMEOUT_S = 30.0
LARGE_FLEET_AUCTION_TIMEOUT_S = 300.0
PVSWARM = [sys.executable, "-m", "pvswarm", "--log-format", "json"]


@dataclass
class SimDrone:
    """One simulated drone: its ids, ports, folder and processes."""

    drone_id: str
    instance: int
    folder: Path
    mavlink_port: int
    zenoh_port: int
    stub: asyncio.subprocess.Process | None = None
    agent: asyncio.subprocess.Process | None = None
    killed_at: float | None = None
    restarts: int = 0
    connect: list[str] = field(default_factory=list)

    @property
    def config_path(self) -> Path:
        return self.folder / "agent.toml"

    @property
    def control_path(self) -> Path:
        return self.folder / "stub.sock"

    @property
    def agent_log(self) -> Path:
        return self.folder / "agent.log"

    @property
    def alive(self) -> bool:
        return self.killed_at is None


@dataclass(frozen=True)
class AgentSettings:
    """What every simulated agent's config says beyond ids, ports and folders."""

    camera_kind: str = "rgb"
    partition_policy: str = "conservative"
    partition_grace_s: float = 60.0
    scope: str = "remaining"
    plugin: str = ""
    objective: str = "makespan"
    on_stranded: str = "wait"
    camera_model: CameraModel | None = None
    """The drones' camera (a coverage plan's); None: frames of `camera_kind`, no footprints."""
    mavlink_camera: bool = False
    """Shoot through the vehicle's MAVLink camera (poses from its CAMERA_IMAGE_CAPTURED),
    the sim renderer drawing the image at the reported pose."""
    endurance_s: float | None = None
    """Flight time on a full battery (the stubs' packs are sized for it); None: defaults."""
    swap_time_s: float = 0.0
    crews: int = 1

    def flight_toml(self) -> str:
        """The `[flight]` table's lines (empty: the defaults)."""
        lines = [f"endurance_s = {self.endurance_s}"] if self.endurance_s else []
        if self.swap_time_s > 0:
            lines += [f"swap_time_s = {self.swap_time_s}", f"crews = {self.crews}"]
        return "".join(f"{line}\n" for line in lines)

    def camera_toml(self) -> str:
        """The `[camera]` table's lines."""
        source = ('source = "mavlink"\nimages = "sim"\n' if self.mavlink_camera
                  else 'source = "sim"\n')
        return source + self._camera_model_toml()

    def _camera_model_toml(self) -> str:
        model = self.camera_model
        if model is None:
            return f'kind = "{self.camera_kind}"\nwidth = 640\nheight = 512\n'
        if PRESETS.get(model.name) == model:
            return f'preset = "{model.name}"\n'
        return (f'kind = "{model.kind}"\nwidth_px = {model.width_px}\n'
                f"height_px = {model.height_px}\npixel_pitch_um = {model.pixel_pitch_um}\n"
                f"focal_mm = {model.focal_mm}\nexposure_ms = {model.exposure_ms}\n")


@dataclass(frozen=True)
class FleetOptions:
    drones: int
    speedup: float
    home: tuple[float, float, float]
    agents: AgentSettings = field(default_factory=AgentSettings)
    autopilots: tuple[str, ...] = ()
    gossip: bool = True
    vehicle_params: dict[str, Path] = field(default_factory=dict)
    """Per drone id, a parameter file its stub starts with instead of the recommended
    failsafe set (`agent.failsafe_rules.RECOMMENDED`)."""
    pads: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    """Per drone id, where its stub stands (lat, lon; its home, at `home`'s altitude); a
    drone without one starts `instance` x 5 m east of `home`, as PX4's multi-SITL does."""
    telemetry: str | None = None
    """The stubs' stream rates: "px4", or "light" (fast streams at 10 Hz); None: light for a
    large fleet (a drone's MAVSDK and stub then cost about 2.7 % of a core less at idle at
    10x), PX4's otherwise."""

    @property
    def large(self) -> bool:
        """More drones than the machine runs at the small-fleet settings."""
        return self.drones > LARGE_FLEET_ABOVE

    @property
    def stream_rates(self) -> str:
        if self.telemetry is not None:
            return self.telemetry
        return "light" if self.large else "px4"

    @property
    def lease_ms(self) -> int:
        """Every agent's SwarmLink lease: longer for a large fleet, whose agents share the
        machine's cores with more processes (a drone starved of CPU for its lease is lost;
        with 10 s, 20 agents lost each other within 20 s of the mission while their first
        auction's bids were computed; a killed drone is still lost at once, by its
        liveliness token)."""
        return LARGE_FLEET_LEASE_MS if self.large else LEASE_MS

    @property
    def auction_toml(self) -> str:
        """`[auction]` lines beyond the agents' settings: a large fleet's rounds wait longer
        than its lease (30 s plus 0.25 s a member), so a member starved that long is lost
        by its lease first, and one only slow is not excluded: every drone merges the others'
        exclusions, so on a saturated machine quick suspicions emptied whole auctions. The
        whole auction is given time for its rounds at that pace."""
        if not self.large:
            return ""
        return (f"round_timeout_s = {LARGE_FLEET_ROUND_TIMEOUT_S}\n"
                f"auction_timeout_s = {LARGE_FLEET_AUCTION_TIMEOUT_S}\n")


class SimFleet:
    """Starts, kills and restarts the drones' processes; `async with` stops them all."""

    def __init__(self, work: Path, options: FleetOptions) -> None:
        self.work = work
        self.options = options
        self.secret_file = work / "fleet.key"
        self.drones: dict[str, SimDrone] = {}
        for i in range(options.drones):
            drone_id = str(i + 1)
            self.drones[drone_id] = SimDrone(
                drone_id, i, work / f"drone-{drone_id}",
                free_loopback_port(), free_loopback_port(),
            )
        self.zenoh_config = work / "zenoh-sim.json5"
        self.params_file = work / "px4-failsafe.params"
        self._drains: set[asyncio.Task[None]] = set()

    @property
    def endpoints(self) -> list[str]:
        return [f"tcp/127.0.0.1:{d.zenoh_port}" for d in self.drones.values()]

    def write_configs(self, connect: dict[str, list[str]] | None = None) -> None:
        """Fleet secret and one agent config per drone; `connect` overrides who dials whom."""
        self.work.mkdir(parents=True, exist_ok=True)
        self.secret_file.write_text(secrets.token_hex(32))
        os.chmod(self.secret_file, 0o600)
        self.params_file.write_text(params_file())
        # Loopback only; without gossip a node reaches exactly the endpoints it is given.
        self.zenoh_config.write_text(json.dumps({
            "scouting": {"multicast": {"enabled": False},
                         "gossip": {"enabled": self.options.gossip}},
        }))
        o, a = self.options, self.options.agents
        for drone in self.drones.values():
            drone.folder.mkdir(parents=True, exist_ok=True)
            drone.connect = (connect or {}).get(drone.drone_id) or [
                f"tcp/127.0.0.1:{d.zenoh_port}" for d in self.drones.values()
                if d.instance < drone.instance
            ]
            url = (o.autopilots[drone.instance] if o.autopilots
                   else f"udpin://127.0.0.1:{drone.mavlink_port}")
            drone.config_path.write_text(f"""\
drone_id = "{drone.drone_id}"
fleet_id = "sim"
fleet_secret_file = "{self.secret_file}"
data_dir = "{drone.folder}"
time_scale = {o.speedup}

[autopilot]
url = "{url}"
connect_timeout_s = 30.0

[swarmlink]
listen = ["tcp/127.0.0.1:{drone.zenoh_port}"]
connect = {json.dumps(drone.connect)}
zenoh_config = "{self.zenoh_config}"
lease_ms = {o.lease_ms}

[flight]
{a.flight_toml()}
[camera]
{a.camera_toml()}
[auction]
scope = "{a.scope}"
plugin = "{a.plugin}"
objective = "{a.objective}"
{o.auction_toml}
[mission]
partition_policy = "{a.partition_policy}"
partition_grace_s = {a.partition_grace_s}
on_stranded = "{a.on_stranded}"
""")

    # -- processes --------------------------------------------------------------------------

    async def _spawn(self, args: list[str], log_path: Path,
                     stdout: int | None = None) -> asyncio.subprocess.Process:
        handle = log_path.open("ab")
        try:
            return await asyncio.create_subprocess_exec(
                *args, stdout=stdout if stdout is not None else handle, stderr=handle,
                stdin=asyncio.subprocess.DEVNULL, start_new_session=True,
                preexec_fn=_die_with_parent,
            )
        finally:
            handle.close()

    async def start_stub(self, drone: SimDrone) -> None:
        lat, lon, alt = self.options.home
        pad = self.options.pads.get(drone.drone_id)
        # "--home=..." : a southern or western home starts with "-", which alone is an option
        where = ([f"--home={pad[0]},{pad[1]},{alt}", "--spacing", "0"] if pad
                 else [f"--home={lat},{lon},{alt}"])
        endurance = self.options.agents.endurance_s
        drone.stub = await self._spawn([
            *PVSWARM, "stub-autopilot", "--instance", str(drone.instance),
            # instance i sends to BASE + i, as PX4 SITL does
            "--mavlink-port", str(drone.mavlink_port - drone.instance), "--local-port", "0",
            "--speedup", f"{self.options.speedup:g}", *where,
            "--control", str(drone.control_path), *self._stub_camera(),
            "--telemetry", self.options.stream_rates,
            "--params", str(self.options.vehicle_params.get(drone.drone_id, self.params_file)),
            *(["--endurance", f"{endurance:g}"] if endurance else []),
        ], drone.folder / "stub.log", stdout=asyncio.subprocess.PIPE)
        assert drone.stub.stdout is not None
        try:
            line = await asyncio.wait_for(drone.stub.stdout.readline(), STUB_START_S)
        except TimeoutError:
            raise RuntimeError(f"stub autopilot of drone {drone.drone_id} did not start") from None
        if not line:
            raise RuntimeError(f"stub autopilot of drone {drone.drone_id} exited; "
                               f"see {drone.folder / 'stub.log'}")
        self._drains.add(asyncio.create_task(_drain(drone.stub.stdout)))

    def _stub_camera(self) -> list[str]:
        """The stub's MAVLink camera presents the drones' camera model, when a preset."""
        model = self.options.agents.camera_model
        return ["--camera", model.name] if model and PRESETS.get(model.name) == model else []

    async def start_agent(self, drone: SimDrone) -> None:
        drone.agent = await self._spawn(
            [*PVSWARM, "agent", "--config", str(drone.config_path)], drone.agent_log
        )
        drone.killed_at = None

    async def start(self) -> None:
        """Every stub (unless real autopilots were given), then every agent."""
        if not self.options.autopilots:
            await asyncio.gather(*(self.start_stub(d) for d in self.drones.values()))
        await asyncio.gather(*(self.start_agent(d) for d in self.drones.values()))

    def kill(self, drone_id: str, *, vehicle: bool = True) -> None:
        """SIGKILL the drone's agent (and its vehicle): the way a crash looks to the fleet."""
        drone = self.drones[drone_id]
        procs = [drone.agent, drone.stub if vehicle else None]
        for proc in procs:
            if proc is not None and proc.returncode is None:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(proc.pid, signal.SIGKILL)
        drone.killed_at = asyncio.get_running_loop().time()

    async def restart_agent(self, drone_id: str) -> None:
        drone = self.drones[drone_id]
        if drone.agent is not None:
            await drone.agent.wait()
        drone.restarts += 1
        await self.start_agent(drone)

    def exited(self) -> dict[str, int]:
        """Agents that exited on their own (not killed), with their exit codes."""
        return {
            d.drone_id: d.agent.returncode for d in self.drones.values()
            if d.alive and d.agent is not None and d.agent.returncode is not None
        }

    async def stop(self) -> None:
        """SIGTERM every agent (they land), then every stub; SIGKILL what lingers."""
        for task in self._drains:
            task.cancel()
        agents = [d.agent for d in self.drones.values() if d.agent is not None]
        stubs = [d.stub for d in self.drones.values() if d.stub is not None]
        for group in (agents, stubs):
            for proc in group:
                if proc.returncode is None:
                    with contextlib.suppress(ProcessLookupError):
                        os.killpg(proc.pid, signal.SIGTERM)
            for proc in group:
                try:
                    await asyncio.wait_for(proc.wait(), STOP_GRACE_S)
                except TimeoutError:
                    with contextlib.suppress(ProcessLookupError):
                        os.killpg(proc.pid, signal.SIGKILL)
                    await proc.wait()
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(proc.pid, signal.SIGKILL)

    async def __aenter__(self) -> SimFleet:
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.stop()


def _die_with_parent() -> None:
    """In the child: get SIGKILL if the launcher dies, so no drone outlives a crashed run."""
    with contextlib.suppress(OSError, AttributeError):
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL)


async def _drain(stream: asyncio.StreamReader) -> None:
    """Read and drop a child's stdout so it can never block on a full pipe."""
    while await stream.read(PIPE_CHUNK):
        pass
