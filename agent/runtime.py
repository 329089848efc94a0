"""The agent process: wires the autopilot, the swarm link, the knowledge base, the auction, the
capture pipeline and the executor together, and runs them until told to stop.

Start-up order follows what systemd is told: the watchdog first, then the autopilot
(connected and healthy), then the SwarmLink node; READY=1 only after both. On SIGTERM it
says STOPPING=1, lands, returns or hands off (`[service] on_stop`) and exits 0.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import structlog

import quality
from agent.autopilot import Autopilot, AutopilotError, Telemetry, route_mavsdk_logs
from agent.capture.pipeline import CapturePipeline
from agent.capture.sources import (
    SIM_FAULT_FILE,
    Camera,
    DirectoryCamera,
    OpenCVCamera,
    SimCamera,
)
from agent.capture.store import CaptureStore
from agent.config import AgentConfig, ConfigError
from agent.coordinator import Coordinator
from agent.executor import MissionExecutor
from agent.fleet import FleetView
from agent.kb.facts import DroneFact, Facts
from agent.kb.store import KnowledgeBase
from agent.messages import DroneStatus, MissionAbort
from agent.service.notify import SystemdNotifier
from agent.sync import MissionSync
from agent.track import TrackRecorder
from auction.behaviour import AuctionBehaviour
from auction.model import Participant
from swarmlink import SwarmLinkNode

log = structlog.get_logger(__name__)

STATUS_INTERVAL_S = 1.0  # in simulated seconds, but never faster than MIN_STATUS_WALL_S
MIN_STATUS_WALL_S = 0.2


def build_camera(config: AgentConfig, executor: ThreadPoolExecutor) -> Camera:
    cam = config.camera
    if cam.source == "sim":
        return SimCamera(cam.kind, cam.width, cam.height, executor,
                         fault_file=Path(config.data_dir) / SIM_FAULT_FILE,
                         viewpoint=config.drone_id)
    if cam.source == "dir":
        return DirectoryCamera(cam.kind, Path(cam.path), executor, cam.timeout_s)
    return OpenCVCamera(cam.kind, cam.path, executor)


def quality_thresholds(config: AgentConfig) -> quality.Thresholds:
    """The configured thresholds for the camera's kind (defaults where not set)."""
    table = config.quality.get(config.camera.kind, {})
    try:
        return quality.from_mapping(config.camera.kind, table)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None


class Agent:
    """One drone's agent; `await agent.run(stop)` until `stop` is set, returns the exit code."""

    def __init__(self, config: AgentConfig, notifier: SystemdNotifier | None = None) -> None:
        self.config = config
        self.notifier = notifier or SystemdNotifier.from_environment()
        self.log = log.bind(drone_id=config.drone_id)
        self.state_text = "starting"
        self.thresholds = quality_thresholds(config)
        self.swarmlink_config = config.swarmlink_config(config.read_fleet_secret())
        self.data_dir = Path(config.data_dir)
        self.capture_pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="capture")
        self.autopilot = Autopilot(
            config.autopilot.url, sysid=config.autopilot.mavsdk_sysid,
            compid=config.autopilot.mavsdk_compid, drone_id=config.drone_id,
            command_retries=config.autopilot.command_retries,
        )
        self.camera = build_camera(config, self.capture_pool)
        self.incarnation = 0

    def on_state(self, text: str) -> None:
        self.state_text = text
        self.notifier.status(text)

    async def run(self, stop: asyncio.Event) -> int:
        loop = asyncio.get_running_loop()
        # MAVSDK's calls each hold a default-executor thread for up to their timeout.
        loop.set_default_executor(ThreadPoolExecutor(max_workers=16, thread_name_prefix="mavsdk"))
        await loop.run_in_executor(None, lambda: self.data_dir.mkdir(parents=True, exist_ok=True))
        kb = await loop.run_in_executor(None, KnowledgeBase, self.data_dir / "kb.sqlite")
        route_mavsdk_logs()
        self.notifier.start_watchdog()
        node: SwarmLinkNode | None = None
        try:
            self.incarnation = int((await kb.get_local("incarnation")) or b"-1") + 1
            await kb.set_local("incarnation", str(self.incarnation).encode())
            self.log = self.log.bind(incarnation=self.incarnation)
            self.on_state("connecting to autopilot")
            await self.autopilot.connect(self.config.autopilot.connect_timeout_s)
            await self.autopilot.wait_healthy(self.config.autopilot.connect_timeout_s)
            self.on_state("joining swarm")
            node = SwarmLinkNode(self.swarmlink_config)
            await node.start()
            await Mission(self, kb, node).run(stop)
            return 0
        except AutopilotError as exc:
            self.log.error("autopilot_unavailable", error=str(exc))
            return 1
        finally:
            self.notifier.stopping()
            if node is not None:
                await node.stop()
            await self.camera.close()
            await self.autopilot.close()
            await self.notifier.stop_watchdog()
            self.capture_pool.shutdown(wait=False)
            kb.close()


class Mission:
    """The behaviours of a running agent over one knowledge base and one SwarmLink node."""

    def __init__(self, agent: Agent, kb: KnowledgeBase, node: SwarmLinkNode) -> None:
        config = agent.config
        self.agent, self.config, self.kb = agent, config, kb
        self.client = node.client()
        self.sync = MissionSync(node.client(), kb)
        self.fleet = FleetView(node.client())
        autopilot = agent.autopilot
        self.behaviour = AuctionBehaviour(
            node.client(), min_epoch=kb.state.max_epoch(),
            my_state=lambda: self_participant(config, autopilot.telemetry),
        )
        self.coordinator = Coordinator(
            config=config, kb=kb, sync=self.sync, behaviour=self.behaviour, fleet=self.fleet,
            self_state=lambda: self_participant(config, autopilot.telemetry),
        )
        pipeline = CapturePipeline(
            config.drone_id, agent.camera, CaptureStore(agent.data_dir / "captures"),
            agent.thresholds, agent.capture_pool,
        )
        self.executor = MissionExecutor(
            config=config, autopilot=autopilot, kb=kb, sync=self.sync, capture=pipeline,
            coordinator=self.coordinator, incarnation=agent.incarnation,
            on_state=agent.on_state,
        )
        self.track = TrackRecorder(agent.data_dir, autopilot, config.time_scale)
        self._mission_arrived = asyncio.Event()
        self.client.register(MissionAbort, lambda msg, _s: self.executor.abort(msg.mission_id))
        kb.on_change(lambda new: self._mission_arrived.set() if new.spec else None)

    async def run(self, stop: asyncio.Event) -> None:
        agent = self.agent
        await self.sync.start()
        await self.behaviour.start()
        executor = asyncio.create_task(self.executor.run(), name="executor")
        tasks = [
            executor,
            asyncio.create_task(self.coordinator.run(), name="coordinator"),
            asyncio.create_task(self._broadcast_status(), name="status"),
            asyncio.create_task(self.track.run(), name="track"),
            asyncio.create_task(self._announce_incarnation(), name="incarnation"),
        ]
        agent.notifier.ready(agent.state_text)
        agent.log.info("agent_ready", mission_id=self.kb.state.mission_id or None)
        stopped = asyncio.create_task(stop.wait())
        try:
            done, _ = await asyncio.wait([stopped, *tasks], return_when=asyncio.FIRST_COMPLETED)
            for task in done:
                if task is not stopped and task.exception() is not None:
                    agent.log.error("agent_task_died", task=task.get_name(),
                                    error=repr(task.exception()))
            agent.notifier.stopping(f"stopping ({self.config.service.on_stop})")
            executor.cancel()  # nothing new is flown from now on
            await self._leave_vehicle_safe()
        finally:
            stopped.cancel()
            for task in tasks:
                task.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)
            await self.behaviour.stop()
            await self.sync.stop()

    async def _leave_vehicle_safe(self) -> None:
        """On stop: land, return home, or hand the work to the fleet and return."""
        policy = self.config.service.on_stop
        autopilot = self.agent.autopilot
        if not autopilot.telemetry.in_air:
            return
        try:
            if policy == "hand-off":
                await self.executor.retire("agent stopped")
            if policy == "land":
                await autopilot.land()
            else:
                await autopilot.return_to_launch()
        except AutopilotError as exc:
            self.agent.log.error("stop_manoeuvre_failed", policy=policy, error=str(exc))

    async def _announce_incarnation(self) -> None:
        """Tell the fleet, for each mission, that this incarnation of the drone takes part."""
        me, incarnation = self.config.drone_id, self.agent.incarnation
        while True:
            state = self.kb.state
            if state.spec is not None and state.incarnation(me) < incarnation:
                await self.sync.publish(
                    Facts(state.mission_id, drones=(DroneFact(me, incarnation),))
                )
            await self._mission_arrived.wait()
            self._mission_arrived.clear()

    async def _broadcast_status(self) -> None:
        autopilot, executor = self.agent.autopilot, self.executor
        while True:
            t = autopilot.telemetry
            state = self.kb.state
            status = DroneStatus(
                drone_id=self.config.drone_id, incarnation=self.agent.incarnation,
                mission_id=state.mission_id, state=self.agent.state_text,
                battery_pct=_finite(t.battery_pct), lat=_finite(t.lat), lon=_finite(t.lon),
                rel_alt_m=_finite(t.rel_alt_m), in_air=t.in_air,
                assigned=len(executor.route()), inspected=executor.inspected,
                rejected=executor.rejected, distance_m=self.track.distance_m,
                digest=state.digest() if state.spec else "", sent_at=time.time(),
            )
            with contextlib.suppress(ValueError, RuntimeError):
                self.client.forward(DroneStatus, status)
            await asyncio.sleep(max(MIN_STATUS_WALL_S, STATUS_INTERVAL_S / self.config.time_scale))


def self_participant(config: AgentConfig, t: Telemetry) -> Participant | None:
    """This drone as an auction participant, or None while it cannot fly."""
    if not (t.connected and t.has_position and math.isfinite(t.battery_pct)):
        return None
    flight = config.flight
    home = (t.home_lat, t.home_lon, 0.0) if t.has_home else None
    return Participant(
        config.drone_id, t.lat, t.lon, 0.0, max(0.0, min(100.0, t.battery_pct)),
        flight.cruise_speed_m_s, flight.endurance_s, flight.battery_reserve_pct, home,
    )


def _finite(value: float) -> float:
    return value if math.isfinite(value) else 0.0
