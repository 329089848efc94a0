"""Flying passes on a fake vehicle and a manual clock (`executor_rig`): entry by the nearer end,
a constant row-aligned heading both ways, captures at the planned points, coverage published
every few frames, and what a pass leaves when the flight is cut short or its frames fail."""

from __future__ import annotations

import json
from collections.abc import AsyncIterator
from pathlib import Path

import numpy as np
import pytest

from agent.kb.facts import CoverageFact, Facts
from agent.pass_flight import OFF_TRACK, PUBLISH_EVERY
from agent.work import RUN_UP_M
from survey.planner import CoveragePlan
from tests.agent.executor_rig import ME, Rig, executor_rig
from tests.agent.plans import RGB_640, coverage_mission, small_plan

PLAN: CoveragePlan = small_plan(rows=3)
SPEC = coverage_mission(PLAN)
SOUTH, NORTH = (p.id for p in PLAN.passes)
PASSES = {p.id: p for p in PLAN.passes}
WEST_OF_PLANT = PLAN.frame.to_lonlat([[-40.0, -10.0]])[0]
EAST_OF_PLANT = PLAN.frame.to_lonlat([[40.0, -10.0]])[0]
ALONG_TOLERANCE_M = 0.5
"""A capture is triggered when the drone has reached its point: at 1.875 m/s and 10 Hz of
telemetry it is at most 0.19 m past it."""


def latlon(lonlat: np.ndarray) -> tuple[float, float]:
    return float(lonlat[1]), float(lonlat[0])


@pytest.fixture
async def rig(tmp_path: Path) -> AsyncIterator[Rig]:
    async with executor_rig(tmp_path, SPEC, latlon(WEST_OF_PLANT), model=RGB_640,
                            config={"mission": {"bad_camera_after": 50}}) as running:
        yield running


@pytest.fixture
async def east_rig(tmp_path: Path) -> AsyncIterator[Rig]:
    async with executor_rig(tmp_path, SPEC, latlon(EAST_OF_PLANT), model=RGB_640,
                            config={"mission": {"bad_camera_after": 50}}) as running:
        yield running


def sidecars(rig: Rig) -> list[dict[str, object]]:
    docs = [json.loads(p.read_text()) for p in sorted(rig.captures.glob("*.json"))]
    return sorted(docs, key=lambda d: float(d["at"]))  # type: ignore[arg-type]


def along_error_m(doc: dict[str, object]) -> float:
    """How far past its planned point (along the pass's line) a capture was shot."""
    planned = PASSES[str(doc["waypoint_id"])]
    east, north = PLAN.frame.to_enu([[doc["lon"], doc["lat"]]])[0]
    point = planned.capture_points()[int(doc["shot"])]  # type: ignore[call-overload]
    return float(abs(np.dot(np.array([east, north]) - point, planned.direction)))


def flown(rig: Rig, pass_id: str) -> bool:
    return rig.kb.state.remaining_stretch(pass_id) is None


async def test_a_pass_is_entered_by_its_nearer_end(east_rig: Rig) -> None:
    rig = east_rig
    await rig.kb.apply(rig.assign([SOUTH]))
    assert await rig.clock.run_until(lambda: flown(rig, SOUTH))
    shots = [s.shot for s in rig.camera.shots]
    last = PASSES[SOUTH].captures - 1
    assert shots == list(range(last, -1, -1))  # entered by its east end, flown west
    first_goto = next(c for c in rig.vehicle.commands if c.startswith("goto"))
    lat, lon = (float(v) for v in first_goto.split()[1:3])
    east, _ = PLAN.frame.to_enu([[lon, lat]])[0]
    assert east == pytest.approx(PASSES[SOUTH].end[0] + RUN_UP_M, abs=0.05)  # the run-up


async def test_passes_are_flown_at_the_row_heading_both_ways_at_their_speed(rig: Rig) -> None:
    await rig.kb.apply(rig.assign([SOUTH, NORTH]))
    assert await rig.clock.run_until(lambda: flown(rig, SOUTH) and flown(rig, NORTH))
    heading = PASSES[SOUTH].heading_deg
    shots = rig.camera.shots
    assert [s.shot for s in shots[:11]] == list(range(11))  # west to east
    assert [s.shot for s in shots[11:]] == list(range(10, -1, -1))  # and back, east to west
    assert all(abs((s.yaw_deg - heading + 180) % 360 - 180) < 1.0 for s in shots)
    gotos = [c for c in rig.vehicle.commands if c.startswith("goto")]
    assert gotos and all(c.endswith(f"yaw {heading:g}") for c in gotos)  # no yaw at row ends
    speeds = [c for c in rig.vehicle.commands if c.startswith("speed")]
    pass_speed = f"speed {PASSES[SOUTH].speed_m_s:g}"
    assert speeds == ["speed 8", pass_speed, "speed 8", pass_speed]  # run-ups at cruise


async def test_captures_are_shot_at_the_planned_points_and_cover_the_pass(rig: Rig) -> None:
    await rig.kb.apply(rig.assign([SOUTH]))
    assert await rig.clock.run_until(lambda: flown(rig, SOUTH))
    docs = sidecars(rig)
    assert sorted(int(d["shot"]) for d in docs) == list(range(PASSES[SOUTH].captures))  # type: ignore[call-overload]
    assert max(along_error_m(d) for d in docs) < ALONG_TOLERANCE_M
    assert all(d["ok"] and d["footprint"] for d in docs)
    assert all(2.8 < float(d["gsd_cm"]) <= 3.0001 for d in docs)  # type: ignore[arg-type]
    state = rig.kb.state
    (fact,) = state.coverage(SOUTH)  # one fact per flight, however many frames
    assert fact.cells == ((0, PASSES[SOUTH].captures - 1),)
    assert state.status(SOUTH, 3).state.value == "inspected"
    restated = [f for facts in rig.published for f in facts.covered]
    assert 2 <= len(restated) <= PASSES[SOUTH].captures // PUBLISH_EVERY + 1
    assert rig.executor.inspected == 1


async def test_a_new_route_re_targets_mid_pass_and_the_covered_part_stays(rig: Rig) -> None:
    await rig.kb.apply(rig.assign([SOUTH, NORTH]))
    assert await rig.clock.run_until(lambda: len(rig.camera.shots) >= 8)
    await rig.kb.apply(rig.assign([NORTH, SOUTH], epoch=2))  # a newer auction: NORTH first
    assert await rig.clock.run_until(lambda: flown(rig, NORTH))
    state = rig.kb.state
    rest = state.remaining_stretch(SOUTH)
    assert rest is not None and rest[0] >= 4 and rest[1] == PASSES[SOUTH].captures - 1
    assert state.rejections(SOUTH) == frozenset()  # leaving is not a failed attempt
    assert await rig.clock.run_until(lambda: flown(rig, SOUTH))  # then what is left of SOUTH
    second = [f for f in state.coverage(SOUTH) if f.cells and f.cells[0][0] > 0]
    assert second, "the second flight covered only the rest"


async def test_a_pass_handed_to_another_drone_mid_pass_is_left_at_once(rig: Rig) -> None:
    await rig.kb.apply(rig.assign([SOUTH]))
    assert await rig.clock.run_until(lambda: len(rig.camera.shots) >= 7)
    shot_before = len(rig.camera.shots)
    await rig.kb.apply(rig.assign([SOUTH], drone="2", epoch=2))
    assert await rig.clock.run_until(rig.landed)
    assert len(rig.camera.shots) <= shot_before + 1
    state = rig.kb.state
    rest = state.remaining_stretch(SOUTH)
    assert rest is not None and 0 < rest[0] <= rest[1]
    assert state.rejections(SOUTH) == frozenset()


async def test_low_battery_mid_pass_hands_off_what_is_left(rig: Rig) -> None:
    await rig.kb.apply(rig.assign([SOUTH, NORTH]))
    assert await rig.clock.run_until(lambda: len(rig.camera.shots) >= 7)
    rig.vehicle.set_battery(26.0)
    assert await rig.clock.run_until(lambda: bool(rig.kb.state.retired(ME)))
    assert rig.kb.state.retired(ME) == "low battery: 26 %"
    assert await rig.clock.run_until(rig.landed)
    rest = rig.kb.state.remaining_stretch(SOUTH)
    assert rest is not None and rest[0] > 0  # the frames it took still count
    assert rig.kb.state.remaining_stretch(NORTH) == (0, PASSES[NORTH].captures - 1)


async def test_blurred_frames_leave_a_gap_that_is_a_failed_attempt(rig: Rig) -> None:
    await rig.kb.apply(rig.assign([SOUTH]))
    assert await rig.clock.run_until(lambda: len(rig.camera.shots) >= 4)
    rig.camera.defect = "blur"
    assert await rig.clock.run_until(lambda: bool(rig.rejected_here()))
    state = rig.kb.state
    (rejection,) = state.rejections(SOUTH)
    assert any("blur" in reason for reason in rejection.reasons)
    rest = state.remaining_stretch(SOUTH)
    assert rest is not None and rest[1] == PASSES[SOUTH].captures - 1
    (where,) = [r for r in rejection.reasons if r.startswith("cells ")]
    assert where.startswith(f"cells {rest[0]}-{rest[1]} of {SOUTH} not covered: [")
    lon, lat = PLAN.frame.to_lonlat(PASSES[SOUTH].capture_points()[rest[0]:rest[0] + 1])[0]
    assert f"[{lon:.7f}, {lat:.7f}] to" in where
    assert rig.route() == []  # it waits for an auction to give the gap out again


async def test_frames_shot_off_track_leave_a_gap(rig: Rig) -> None:
    await rig.kb.apply(rig.assign([SOUTH]))
    assert await rig.clock.run_until(lambda: len(rig.camera.shots) >= 3)
    rig.vehicle.push(0.0, 9.0)  # a gust: the rest of the pass is flown 9 m north of its line
    assert await rig.clock.run_until(lambda: bool(rig.rejected_here()))
    (rejection,) = rig.kb.state.rejections(SOUTH)
    assert OFF_TRACK in rejection.reasons
    rest = rig.kb.state.remaining_stretch(SOUTH)
    assert rest is not None and rest[0] >= 3


async def test_a_partly_covered_pass_is_flown_only_for_its_stretch_left(rig: Rig) -> None:
    done = CoverageFact(SOUTH, "2", "earlier", 1, 10.0, cells=((0, 5),), shots=((0, 5),))
    await rig.kb.apply(Facts(SPEC.mission_id, coverage=(done,)))
    await rig.kb.apply(rig.assign([SOUTH]))
    assert await rig.clock.run_until(lambda: flown(rig, SOUTH))
    assert [s.shot for s in rig.camera.shots] == list(range(6, PASSES[SOUTH].captures))
