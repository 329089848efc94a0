"""The pre-flight in the executor, on a fake vehicle and a manual clock: the mission's fence
and rally points go up before the drone arms; a failsafe set that fights the agent means it
never arms and hands its work off naming the parameter; parameters are read again before
every take-off; a fence the agent put up for an earlier mission does not outlive it."""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

import quality
from agent.capture.pipeline import CapturePipeline
from agent.capture.sources import Frame, Shot
from agent.capture.store import CaptureStore
from agent.config import parse_config
from agent.executor import MissionExecutor
from agent.kb.facts import AssignmentFact, Facts, MissionSpec, Target
from agent.kb.safety import FenceCircle, FencePolygon, RallyPoint, SafetyVolumes
from agent.kb.store import KnowledgeBase
from agent.preflight import Preflight
from agent.sync import MissionSync
from agent.testing import FAKE_PARAMS, FakeSafety, FakeVehicle, ManualClock
from auction.geo import LocalFrame
from quality.synth import render
from swarmlink import InProcNetwork

HOME = (37.4400, -5.9900)
ME = "1"
FRAME = LocalFrame(*HOME)


def at(east: float, north: float) -> tuple[float, float]:
    lat, lon, _ = FRAME.to_geodetic(np.array([[east, north, 0.0]]))[0]
    return float(lat), float(lon)


def square(half_m: float, east: float = 0.0, north: float = 0.0) -> FencePolygon:
    corners = [(-1, -1), (1, -1), (1, 1), (-1, 1)]
    return FencePolygon(True, tuple(at(east + a * half_m, north + b * half_m)
                                    for a, b in corners))


TARGETS = tuple(Target(f"w{i}", *at(e, n)) for i, (e, n) in enumerate([(30, 0), (30, 30)], 1))
VOLUMES = SafetyVolumes(polygons=(square(100.0),),
                        circles=(FenceCircle(False, *at(-50, -50), 10.0),),
                        rally=(RallyPoint(*at(60, 0), 15.0), RallyPoint(*at(0, 60), 15.0)))


def mission(name: str, volumes: SafetyVolumes | None = VOLUMES) -> MissionSpec:
    return MissionSpec.create("fleet", name, 1.0, 20.0, TARGETS, safety=volumes)


def assign(spec: MissionSpec, route: list[str], epoch: int = 1) -> Facts:
    return Facts(spec.mission_id, assignments=tuple(
        AssignmentFact(w, ME, f"{epoch}/1/0", epoch, "1", 0, seq) for seq, w in enumerate(route)))


class StillCamera:
    kind = "rgb"
    frame: Frame | None = None

    async def grab(self, shot: Shot) -> Frame:
        if StillCamera.frame is None:
            StillCamera.frame = render("rgb", 640, 512, seed=7)
        return StillCamera.frame

    async def close(self) -> None:
        return None


@dataclass
class Rig:
    clock: ManualClock
    vehicle: FakeVehicle
    safety: FakeSafety
    kb: KnowledgeBase
    executor: MissionExecutor

    async def start(self, spec: MissionSpec, route: list[str]) -> None:
        await self.kb.apply(Facts(spec.mission_id, spec=spec))
        await self.kb.apply(assign(spec, route))

    def landed(self) -> bool:
        return not self.vehicle.telemetry.in_air and "arm" in self.vehicle.commands


@pytest.fixture
async def rig(tmp_path: Path) -> AsyncIterator[Rig]:
    config = parse_config({"drone_id": ME, "fleet_id": "fleet", "fleet_secret_file": "x",
                           "data_dir": str(tmp_path)})
    node = InProcNetwork().node(ME)
    await node.start()
    kb = KnowledgeBase(tmp_path / "kb.sqlite")
    pool = ThreadPoolExecutor(max_workers=1)
    pipeline = CapturePipeline(ME, StillCamera(), CaptureStore(tmp_path / "captures"),
                               quality.defaults("rgb"), pool)
    clock = ManualClock()
    vehicle = FakeVehicle(clock, home=HOME)
    safety = FakeSafety(vehicle)
    preflight = Preflight(safety, lambda: vehicle.telemetry, drone_id=ME)
    executor = MissionExecutor(config=config, vehicle=vehicle, kb=kb,
                               sync=MissionSync(node.client(), kb), capture=pipeline,
                               incarnation=0, on_state=lambda _s: None, clock=clock,
                               preflight=preflight)
    task = asyncio.create_task(executor.run())
    try:
        yield Rig(clock, vehicle, safety, kb, executor)
    finally:
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)
        await node.stop()
        kb.close()
        pool.shutdown()


async def test_the_fence_and_rally_points_go_up_before_the_drone_arms(rig: Rig) -> None:
    await rig.start(mission("fenced"), ["w1", "w2"])
    assert await rig.clock.run_until(rig.landed)
    assert rig.vehicle.commands[:4] == ["upload_fence 5", "upload_rally 2", "arm", "takeoff 20"]
    assert rig.safety.fence == VOLUMES and rig.safety.rally == VOLUMES


async def test_a_dangerous_failsafe_set_never_arms_and_hands_the_work_off(rig: Rig) -> None:
    rig.safety.params["NAV_DLL_ACT"] = 0
    await rig.start(mission("fenced"), ["w1", "w2"])
    assert await rig.clock.run_until(lambda: bool(rig.kb.state.retired(ME)))
    await rig.clock.settle()
    reason = rig.kb.state.retired(ME)
    assert reason.startswith("pre-flight: NAV_DLL_ACT = 0: refuse (data-link-loss action")
    assert "arm" not in rig.vehicle.commands
    assert rig.executor.state == f"retired: {reason}"


async def test_parameters_are_read_again_before_every_take_off(rig: Rig) -> None:
    first = mission("first")
    await rig.start(first, ["w1"])
    assert await rig.clock.run_until(rig.landed)
    rig.safety.params["GF_ACTION"] = 1  # a crew changed it between two flights
    await rig.kb.apply(assign(first, ["w2"], epoch=2))
    assert await rig.clock.run_until(lambda: bool(rig.kb.state.retired(ME)))
    assert "GF_ACTION = 1: refuse" in rig.kb.state.retired(ME)
    assert rig.vehicle.commands.count("arm") == 1


async def test_home_outside_the_fence_is_refused_before_anything_is_uploaded(rig: Rig) -> None:
    away = SafetyVolumes(polygons=(square(50.0, east=500.0),))
    await rig.start(mission("away", away), ["w1"])
    assert await rig.clock.run_until(lambda: bool(rig.kb.state.retired(ME)))
    assert rig.kb.state.retired(ME) == ("pre-flight: home is outside the geofence's "
                                        "inclusion area")
    assert rig.vehicle.commands == []


async def test_a_fence_put_up_for_an_earlier_mission_is_cleared_by_one_without(rig: Rig) -> None:
    await rig.start(mission("fenced"), ["w1"])
    assert await rig.clock.run_until(rig.landed)
    plain = MissionSpec.create("fleet", "plain", 2.0, 20.0, TARGETS)
    await rig.start(plain, ["w2"])
    assert await rig.clock.run_until(lambda: rig.vehicle.commands.count("arm") == 2)
    assert rig.vehicle.commands.count("upload_fence 0") == 1
    assert not rig.safety.fence.has_fence and not rig.safety.rally.rally
    assert rig.safety.params == FAKE_PARAMS
