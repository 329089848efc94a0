"""The agent process: wires the autopilot, the swarm link, the knowledge base, the auction, the
policy's coordinator, the capture pipeline, the executor and the drone's presence together,
and runs them until told to stop. The only place that builds them; each is defined in its
own module (README, "Layout").

Start-up order follows what systemd is told: the watchdog first, then the autopilot
(connected and healthy), then the SwarmLink node; READY=1 only after both. On SIGTERM it
says STOPPING=1, lands, returns or hands off (`[service] on_stop`) and exits 0.
"""

from __future__ import annotations

import asyncio
import contextlib
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import msgspec
import structlog

import quality
from agent import policy
from agent.autopilot import Autopilot, route_mavsdk_logs
from agent.capture.folder_camera import DirectoryCamera
from agent.capture.mavlink_camera import MavlinkCamera
from agent.capture.pipeline import CapturePipeline
from agent.capture.sources import (
    SIM_FAULT_FILE,
    SIM_PLANT_FILE,
    Camera,
    OpenCVCamera,
    SimCamera,
)
from agent.capture.store import CaptureStore
from agent.capture.thumbnail import RejectThumbnails
from agent.config import AgentConfig, ConfigError
from agent.coordinator import Coordinator
from agent.executor import MissionExecutor
from agent.fleet import FleetView
from agent.kb.store import KnowledgeBase
from agent.link_stats import LinkStatsFile
from agent.messages import BatterySwapped, MissionAbort
from agent.payload import MavsdkPayload
from agent.policy import PolicySettings, Stranded
from agent.preflight import Preflight, PreflightRefused
from agent.presence import Presence
from agent.service.notify import SystemdNotifier
from agent.sync import MissionSync
from agent.track import TrackRecorder
from agent.vehicle import AutopilotError
from auction.behaviour import AuctionBehaviour
from auction.model import Participant
from swarmlink import SwarmLinkNode

log = structlog.get_logger(__name__)

MAVSDK_THREADS = 16  # MAVSDK's calls each hold a default-executor thread for up to their timeout


def build_camera(config: AgentConfig, executor: ThreadPoolExecutor,
                 payload: MavsdkPayload) -> Camera:
    """The configured camera; a MAVLink camera's images come from the sim renderer or the
    camera's folder, given the pose the camera reported."""
    cam = config.camera
    if cam.source == "mavlink":
        images = build_camera(msgspec.structs.replace(
            config, camera=msgspec.structs.replace(cam, source=cam.images)), executor, payload)
        return MavlinkCamera(payload, images, cam.timeout_s, camera_compid=cam.camera_component,
                             drone_id=config.drone_id)
    if cam.source == "sim":
        return SimCamera(cam.kind, cam.width, cam.height, executor,
                         fault_file=Path(config.data_dir) / SIM_FAULT_FILE,
                         viewpoint=config.drone_id, model=config.camera_model(),
                         plant_file=Path(config.data_dir) / SIM_PLANT_FILE)
    if cam.source == "dir":
        return DirectoryCamera(cam.kind, Path(cam.path), executor, cam.timeout_s,
                               window_s=cam.match_window_s, drone_id=config.drone_id)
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
        self.payload = MavsdkPayload(self.autopilot, drone_id=config.drone_id)
        self.camera = build_camera(config, self.capture_pool, self.payload)
        self.incarnation = 0

    def on_state(self, text: str) -> None:
        self.state_text = text
        self.notifier.status(text)

    async def run(self, stop: asyncio.Event) -> int:
        loop = asyncio.get_running_loop()
        loop.set_default_executor(ThreadPoolExecutor(max_workers=MAVSDK_THREADS,
                                                     thread_name_prefix="mavsdk"))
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
            await self.payload.start()
            await self.payload.hold_gimbal(self.config.camera.gimbal_pitch_deg)
            self.on_state("joining swarm")
            node = SwarmLinkNode(self.swarmlink_config)
            await node.start()
            await Behaviours(self, kb, node).run(stop)
            return 0
        except AutopilotError as exc:
            self.log.error("autopilot_unavailable", error=str(exc))
            return 1
        finally:
            self.notifier.stopping()
            if node is not None:
                await node.stop()
            await self.camera.close()
            await self.payload.close()
            await self.autopilot.close()
            await self.notifier.stop_watchdog()
            self.capture_pool.shutdown(wait=False)
            kb.close()


class Behaviours:
    """The behaviours of a running agent over one knowledge base and one SwarmLink node."""

    def __init__(self, agent: Agent, kb: KnowledgeBase, node: SwarmLinkNode) -> None:
        config = agent.config
        self.agent, self.config, self.kb = agent, config, kb
        self.client = node.client()
        self.sync = MissionSync(node.client(), kb)
        self.fleet = FleetView(node.client())
        autopilot = agent.autopilot
        settings = PolicySettings.from_config(config)

        def me() -> Participant | None:
            return policy.participant_from_telemetry(
                config.drone_id, autopilot.telemetry, settings,
                policy.participant_terms(kb.state, settings))

        self.behaviour = AuctionBehaviour(node.client(), config=config.auction.core_config(),
                                          min_epoch=kb.state.max_epoch(), my_state=me)
        self.coordinator = Coordinator(
            config=config, kb=kb, sync=self.sync, behaviour=self.behaviour, fleet=self.fleet,
            self_state=me, on_stranded=self._on_stranded,
        )
        store = CaptureStore(agent.data_dir / "captures")

        def know_mission(_facts: object = None) -> None:
            if kb.state.spec is not None:
                store.know_mission(kb.state.spec)

        kb.on_change(know_mission)
        know_mission()
        pipeline = CapturePipeline(
            config.drone_id, agent.camera, store,
            agent.thresholds, agent.capture_pool, model=config.camera_model(),
            thumbnails=RejectThumbnails(node.client(), agent.capture_pool),
        )
        self.preflight = Preflight(autopilot.safety, lambda: autopilot.telemetry,
                                   accepted=config.preflight.accept, drone_id=config.drone_id)
        self.executor = MissionExecutor(
            config=config, vehicle=autopilot, kb=kb, sync=self.sync, capture=pipeline,
            incarnation=agent.incarnation, on_state=self._on_executor_state,
            preflight=self.preflight,
            on_swapped=self.coordinator.back_from_swap,
        )
        self.track = TrackRecorder(agent.data_dir, autopilot, config.time_scale,
                                   work=lambda: self.executor.pilot.flying_along)
        self.presence = Presence(
            drone_id=config.drone_id, incarnation=agent.incarnation, client=self.client, kb=kb,
            sync=self.sync, vehicle=autopilot, executor=self.executor, track=self.track,
            state_text=lambda: agent.state_text, time_scale=config.time_scale,
            stranded=lambda: len(self.coordinator.stranded.work)
            if self.coordinator.stranded else 0,
        )
        self.client.register(MissionAbort, lambda msg, _s: self.executor.abort(msg.mission_id))
        self.link_stats = LinkStatsFile(node, agent.data_dir, config.drone_id, agent.incarnation)
        self.client.register(BatterySwapped, self._on_battery_swapped)

    def _on_battery_swapped(self, msg: BatterySwapped, _sender: str) -> None:
        if msg.drone_id == self.config.drone_id:
            self.executor.battery_swapped()

    def _describe(self) -> str:
        """The executor's state, and stranded work while there is some."""
        stranded = self.coordinator.stranded
        state = self.executor.state
        return state if stranded is None else f"{state}; {stranded.describe()}"

    def _on_executor_state(self, _state: str) -> None:
        self.agent.on_state(self._describe())

    def _on_stranded(self, _stranded: Stranded | None) -> None:
        self.agent.on_state(self._describe())

    async def _first_check(self) -> None:
        """The failsafe parameters judged at start-up, so a crew sees a refusal before any
        mission (the state line says it; every take-off checks again)."""
        try:
            await self.preflight.check(self.kb.state.spec)
        except PreflightRefused as exc:
            self.agent.log.error("preflight_unavailable", error=str(exc))
        self.agent.on_state(self.executor.resting_state())

    async def run(self, stop: asyncio.Event) -> None:
        agent = self.agent
        await self._first_check()
        await self.sync.start()
        await self.behaviour.start()
        executor = asyncio.create_task(self.executor.run(), name="executor")
        tasks = [
            executor,
            asyncio.create_task(self.coordinator.run(), name="coordinator"),
            asyncio.create_task(self.presence.run_status(), name="status"),
            asyncio.create_task(self.track.run(), name="track"),
            asyncio.create_task(self.presence.run_incarnation(), name="incarnation"),
            asyncio.create_task(self.link_stats.run(), name="link-stats"),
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
            await asyncio.gather(stopped, *tasks, return_exceptions=True)
            await self.behaviour.stop()
            await self.sync.stop()
            with contextlib.suppress(OSError):
                await self.link_stats.write()

    async def _leave_vehicle_safe(self) -> None:
        """On stop: land, return home, or hand the work to the fleet and return."""
        policy_on_stop = self.config.service.on_stop
        autopilot = self.agent.autopilot
        if not autopilot.telemetry.in_air:
            return
        try:
            if policy_on_stop == "hand-off":
                await self.executor.retire("agent stopped")
            if policy_on_stop == "land":
                await autopilot.land()
            else:
                await autopilot.return_to_launch()
        except AutopilotError as exc:
            self.agent.log.error("stop_manoeuvre_failed", policy=policy_on_stop, error=str(exc))
