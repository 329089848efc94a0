"""The agent's safety side against the stub autopilot through MAVSDK: failsafe parameters read
as PX4 v1.16 has them (its defaults are refused: the data-link-loss action is off), the
mission's fence and rally points uploaded and held by the vehicle, and cleared again."""

from __future__ import annotations

import asyncio
import json
import sys
from collections.abc import AsyncIterator
from pathlib import Path

import pytest

from agent.autopilot import Autopilot
from agent.failsafe_rules import FAILSAFE_PARAMS, params_file
from agent.kb.facts import MissionSpec, Target
from agent.kb.safety import FenceCircle, FencePolygon, RallyPoint, SafetyVolumes
from agent.preflight import Preflight, PreflightRefused
from mavlink_sim import control
from tests.support import ProcessGroup, free_port


async def stub_autopilot(procs: ProcessGroup, tmp_path: Path, params: str | None
                         ) -> AsyncIterator[tuple[Autopilot, Path]]:
    port, sock = free_port(), tmp_path / "stub.sock"
    extra = []
    if params is not None:
        (tmp_path / "vehicle.params").write_text(params)
        extra = ["--params", str(tmp_path / "vehicle.params")]
    stub = procs.start([sys.executable, "-m", "pvswarm", "--log-format", "json",
                        "stub-autopilot", "--mavlink-port", str(port), "--local-port", "0",
                        "--speedup", "10", "--control", str(sock), *extra])
    assert stub.stdout is not None
    json.loads(stub.stdout.readline())
    autopilot = Autopilot(f"udpin://127.0.0.1:{port}", drone_id="1")
    await autopilot.connect(timeout_s=15)
    await autopilot.wait_healthy(timeout_s=20)
    try:
        yield autopilot, sock
    finally:
        await autopilot.close()


@pytest.fixture
async def px4_defaults(procs: ProcessGroup, tmp_path: Path
                       ) -> AsyncIterator[tuple[Autopilot, Path]]:
    async for pair in stub_autopilot(procs, tmp_path, None):
        yield pair


@pytest.fixture
async def recommended(procs: ProcessGroup, tmp_path: Path
                      ) -> AsyncIterator[tuple[Autopilot, Path]]:
    async for pair in stub_autopilot(procs, tmp_path, params_file()):
        yield pair


async def test_px4s_default_failsafes_are_read_and_refused_naming_nav_dll_act(
    px4_defaults: tuple[Autopilot, Path],
) -> None:
    autopilot, _ = px4_defaults
    values = await autopilot.safety.read_parameters(FAILSAFE_PARAMS)
    assert values["NAV_DLL_ACT"] == 0 and values["COM_DL_LOSS_T"] == 10
    assert values["GF_ACTION"] == 2 and values["COM_FAIL_ACT_T"] == pytest.approx(5.0)
    preflight = Preflight(autopilot.safety, lambda: autopilot.telemetry)
    await preflight.check()
    assert preflight.refusal.startswith("NAV_DLL_ACT = 0: refuse (data-link-loss action")


async def test_the_missions_fence_and_rally_points_are_on_the_vehicle_and_cleared(
    recommended: tuple[Autopilot, Path],
) -> None:
    autopilot, sock = recommended
    t = autopilot.telemetry
    d = 0.001
    square = FencePolygon(True, ((t.lat - d, t.lon - d), (t.lat - d, t.lon + d),
                                 (t.lat + d, t.lon + d), (t.lat + d, t.lon - d)))
    volumes = SafetyVolumes(polygons=(square,),
                            circles=(FenceCircle(False, t.lat + d / 2, t.lon, 5.0),),
                            rally=(RallyPoint(t.lat, t.lon + d / 2, 12.0),))
    spec = MissionSpec.create("fleet", "fenced", 1.0, 20.0, (Target("w1", t.lat, t.lon),),
                              safety=volumes)
    preflight = Preflight(autopilot.safety, lambda: autopilot.telemetry)
    await preflight.prepare(spec, arming=True)
    state = (await asyncio.to_thread(control.state, sock))[0]
    assert (state["fence_items"], state["rally_points"]) == (5, 1)
    assert await autopilot.safety.fence_areas() == 2

    plain = MissionSpec.create("fleet", "plain", 2.0, 20.0, spec.waypoints)
    await preflight.prepare(plain, arming=True)
    state = (await asyncio.to_thread(control.state, sock))[0]
    assert (state["fence_items"], state["rally_points"]) == (0, 0)

    await asyncio.to_thread(control.set_param, sock, "GF_ACTION", 0)
    with pytest.raises(PreflightRefused, match="GF_ACTION = 0: refuse"):
        await Preflight(autopilot.safety, lambda: autopilot.telemetry).prepare(
            spec, arming=True)
