"""The mission executor on a fake vehicle and a manual clock (agent.testing), with the real
knowledge base, mission sync and capture pipeline (real scoring with OpenCV, real files).
Frames are rendered once per defect and served again, since rendering is the one slow part
and not what the executor tests are about."""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import asynccontextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import quality
from agent.capture.pipeline import CapturePipeline
from agent.capture.sources import Exposure, Frame, Shot
from agent.capture.store import CaptureStore
from agent.config import parse_config
from agent.executor import MissionExecutor
from agent.kb.facts import AssignmentFact, Facts, MissionSpec
from agent.kb.store import KnowledgeBase
from agent.preflight import Preflight
from agent.sync import MissionSync
from agent.testing import FakeSafety, FakeVehicle, ManualClock, distance_m
from quality.synth import Defects, Glare, render
from survey.camera import CameraModel
from swarmlink import InProcNetwork

ME = "1"
FRAMES: dict[str, Frame] = {}
DEFECTS = {
    "clean": Defects(),
    "blur": Defects(motion_px=16.0, motion_angle_deg=25.0),
    "glare": Defects(glare=(Glare(x=0.45, y=0.5, radius=0.045, intensity=4.0),)),
}


class StillCamera:
    """Serves one rendered frame per defect; `defect` says which one the next shots get, and
    `shots` records every shot it was asked for."""

    kind = "rgb"

    def __init__(self) -> None:
        self.defect = "clean"
        self.shots: list[Shot] = []

    async def grab(self, shot: Shot) -> Exposure:
        self.shots.append(shot)
        if self.defect not in FRAMES:
            FRAMES[self.defect] = render("rgb", 640, 512, seed=7, defects=DEFECTS[self.defect])
        return Exposure(FRAMES[self.defect], shot)

    async def close(self) -> None:
        return None


def assign(spec: MissionSpec, route: list[str], drone: str = ME, epoch: int = 1,
           others: dict[str, list[str]] | None = None) -> Facts:
    """An auction of `epoch` giving `route` to `drone` (and `others` their routes)."""
    routes = {drone: route, **(others or {})}
    return Facts(spec.mission_id, assignments=tuple(
        AssignmentFact(w, d, f"{epoch}/1/0", epoch, "1", 0, seq)
        for d, r in routes.items() for seq, w in enumerate(r)))


@dataclass
class Rig:
    clock: ManualClock
    vehicle: FakeVehicle
    kb: KnowledgeBase
    executor: MissionExecutor
    camera: StillCamera
    states: list[str]
    captures: Path
    spec: MissionSpec
    published: list[Facts] = field(default_factory=list)
    safety: FakeSafety | None = None

    def route(self) -> list[str]:
        return self.executor.route()

    def assign(self, route: list[str], drone: str = ME, epoch: int = 1,
               others: dict[str, list[str]] | None = None) -> Facts:
        return assign(self.spec, route, drone, epoch, others)

    def inspected_here(self) -> set[str]:
        state = self.kb.state
        return {w for w in state.waypoints
                if any(i.drone_id == ME for i in state.inspections(w))}

    def rejected_here(self) -> list[str]:
        state = self.kb.state
        return [w for w in state.waypoints for r in state.rejections(w) if r.drone_id == ME]

    def at(self, target_id: str) -> bool:
        w = self.kb.state.waypoints[target_id]
        t = self.vehicle.telemetry
        return distance_m((t.lat, t.lon), (w.lat, w.lon)) < 1.0

    def landed(self) -> bool:
        return not self.vehicle.telemetry.in_air and self.vehicle.commands[-1:] != ["arm"]


@asynccontextmanager
async def executor_rig(tmp_path: Path, spec: MissionSpec, home: tuple[float, float], *,
                       model: CameraModel | None = None,
                       config: dict[str, Any] | None = None,
                       params: dict[str, float] | None = None) -> AsyncIterator[Rig]:
    """A running executor of drone ME on `spec`, its fake vehicle at `home`; with `params`
    (failsafe parameters), a pre-flight on the vehicle's FakeSafety."""
    cfg = parse_config({
        "drone_id": ME, "fleet_id": "fleet", "fleet_secret_file": "x",
        "data_dir": str(tmp_path), **(config or {}),
    })
    network = InProcNetwork()
    node = network.node(ME)
    await node.start()
    kb = KnowledgeBase(tmp_path / "kb.sqlite")
    sync = MissionSync(node.client(), kb)
    pool = ThreadPoolExecutor(max_workers=1)
    camera = StillCamera()
    captures = tmp_path / "captures"
    pipeline = CapturePipeline(ME, camera, CaptureStore(captures), quality.defaults("rgb"),
                               pool, model=model)
    clock = ManualClock()
    vehicle = FakeVehicle(clock, home=home, speed_m_s=cfg.flight.cruise_speed_m_s)
    states: list[str] = []
    safety = FakeSafety(vehicle, params) if params is not None else None
    preflight = (Preflight(safety, lambda: vehicle.telemetry, drone_id=ME)
                 if safety is not None else None)
    executor = MissionExecutor(config=cfg, vehicle=vehicle, kb=kb, sync=sync,
                               capture=pipeline, incarnation=0, on_state=states.append,
                               clock=clock, preflight=preflight)
    await kb.apply(Facts(spec.mission_id, spec=spec))
    rig = Rig(clock, vehicle, kb, executor, camera, states, captures / spec.mission_id, spec,
              safety=safety)
    publish = sync.publish

    async def recorded(facts: Facts) -> Facts:
        rig.published.append(facts)
        return await publish(facts)

    sync.publish = recorded  # type: ignore[method-assign]
    task = asyncio.create_task(executor.run())
    try:
        yield rig
    finally:
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)
        await node.stop()
        kb.close()
        pool.shutdown()
