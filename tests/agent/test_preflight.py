"""The pre-flight in the executor, on a fake vehicle and a manual clock (`executor_rig`):
the mission's fence and rally points go up before the drone arms; a failsafe set that fights
the agent means it never arms and hands its work off naming the parameter; parameters are
read again before every take-off; a fence the agent put up for an earlier mission does not
outlive it."""

from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path

import numpy as np

from agent.kb.facts import Facts, MissionSpec, Target
from agent.kb.safety import FenceCircle, FencePolygon, RallyPoint, SafetyVolumes
from agent.testing import FAKE_PARAMS, FakeSafety
from auction.geo import LocalFrame
from tests.agent.executor_rig import ME, Rig, assign, executor_rig

HOME = (37.4400, -5.9900)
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


@asynccontextmanager
async def preflight_rig(tmp_path: Path, spec: MissionSpec, route: list[str],
                        **params: float) -> AsyncIterator[tuple[Rig, FakeSafety]]:
    """The executor on `spec` with `route`, its vehicle's failsafes FAKE_PARAMS but `params`."""
    async with executor_rig(tmp_path, spec, HOME, params={**FAKE_PARAMS, **params}) as rig:
        assert rig.safety is not None
        await rig.kb.apply(assign(spec, route))
        yield rig, rig.safety


def landed(rig: Rig) -> bool:
    return not rig.vehicle.telemetry.in_air and "arm" in rig.vehicle.commands


async def test_the_fence_and_rally_points_go_up_before_the_drone_arms(tmp_path: Path) -> None:
    async with preflight_rig(tmp_path, mission("fenced"), ["w1", "w2"]) as (rig, safety):
        assert await rig.clock.run_until(lambda: landed(rig))
        assert rig.vehicle.commands[:4] == ["upload_fence 5", "upload_rally 2", "arm",
                                            "takeoff 20"]
        assert safety.fence == VOLUMES and safety.rally == VOLUMES


async def test_a_dangerous_failsafe_set_never_arms_and_hands_the_work_off(
    tmp_path: Path,
) -> None:
    async with preflight_rig(tmp_path, mission("fenced"), ["w1", "w2"], NAV_DLL_ACT=0) as (
            rig, _):
        assert await rig.clock.run_until(lambda: bool(rig.kb.state.retired(ME))
                                         and rig.executor.state != "idle")
        await rig.clock.settle()
        reason = rig.kb.state.retired(ME)
        assert reason.startswith("pre-flight: NAV_DLL_ACT = 0: refuse (data-link-loss action")
        assert "arm" not in rig.vehicle.commands
        assert rig.executor.state == f"retired: {reason}"


async def test_parameters_are_read_again_before_every_take_off(tmp_path: Path) -> None:
    first = mission("first")
    async with preflight_rig(tmp_path, first, ["w1"]) as (rig, safety):
        assert await rig.clock.run_until(lambda: landed(rig))
        safety.params["GF_ACTION"] = 1  # a crew changed it between two flights
        await rig.kb.apply(assign(first, ["w2"], epoch=2))
        assert await rig.clock.run_until(lambda: bool(rig.kb.state.retired(ME)))
        assert "GF_ACTION = 1: refuse" in rig.kb.state.retired(ME)
        assert rig.vehicle.commands.count("arm") == 1


async def test_home_outside_the_fence_is_refused_before_anything_is_uploaded(
    tmp_path: Path,
) -> None:
    away = SafetyVolumes(polygons=(square(50.0, east=500.0),))
    async with preflight_rig(tmp_path, mission("away", away), ["w1"]) as (rig, _):
        assert await rig.clock.run_until(lambda: bool(rig.kb.state.retired(ME)))
        assert rig.kb.state.retired(ME) == ("pre-flight: home is outside the geofence's "
                                            "inclusion area")
        assert rig.vehicle.commands == []


async def test_a_fence_put_up_for_an_earlier_mission_is_cleared_by_one_without(
    tmp_path: Path,
) -> None:
    async with preflight_rig(tmp_path, mission("fenced"), ["w1"]) as (rig, safety):
        assert await rig.clock.run_until(lambda: landed(rig))
        plain = MissionSpec.create("fleet", "plain", 2.0, 20.0, TARGETS)
        await rig.kb.apply(Facts(plain.mission_id, spec=plain))
        await rig.kb.apply(assign(plain, ["w2"]))
        assert await rig.clock.run_until(lambda: rig.vehicle.commands.count("arm") == 2)
        assert rig.vehicle.commands.count("upload_fence 0") == 1
        assert not safety.fence.has_fence and not safety.rally.rally
        assert safety.params == FAKE_PARAMS
