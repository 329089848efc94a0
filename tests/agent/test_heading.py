"""Row-aligned headings: a panel row's points flown at the row's heading (either way along
it the same, no yaw at the row's end), plus `[flight] heading_offset_deg`, on passes too."""

from __future__ import annotations

from collections.abc import AsyncIterator
from pathlib import Path

import numpy as np
import pytest

from agent.heading import flown_heading, row_headings
from agent.kb.facts import MissionSpec, Target
from auction.geo import LocalFrame
from tests.agent.executor_rig import Rig, assign, executor_rig
from tests.agent.plans import RGB_640, coverage_mission, small_plan

HOME = (37.4400, -5.9900)


def point(ident: str, east: float, north: float, row: str) -> Target:
    lat, lon, _ = LocalFrame(*HOME).to_geodetic(np.array([[east, north, 0.0]]))[0]
    return Target(ident, float(lat), float(lon), row=row)


# Row A runs 30 deg east of north, row B from east to west, C is a single point.
ROW_A = [point(f"A-{k}", 10 + 10 * k * 0.5, 10 + 10 * k * 0.8660254, "A") for k in range(3)]
ROW_B = [point(f"B-{k}", 40 - 15 * k, 60, "B") for k in range(2)]
LONE = point("C-0", -20, 30, "C")
SPEC = MissionSpec.create("fleet", "rows", 1.0, 20.0, (*ROW_A, *ROW_B, LONE))


def test_a_row_heading_is_its_axis_whichever_way_it_was_given() -> None:
    headings = row_headings(SPEC.waypoints)
    assert headings["A"] == pytest.approx(30.0, abs=0.01)
    assert headings["B"] == pytest.approx(90.0, abs=0.01)  # given west-going: the same line
    assert "C" not in headings  # one point has no direction: the autopilot decides
    assert flown_heading(headings["B"], 90.0) == pytest.approx(180.0, abs=0.01)
    assert flown_heading(350.0, 20.0) == pytest.approx(10.0)


@pytest.fixture
async def rig(tmp_path: Path) -> AsyncIterator[Rig]:
    async with executor_rig(tmp_path, SPEC, HOME,
                            config={"flight": {"heading_offset_deg": -10.0}}) as running:
        yield running


async def test_points_are_flown_at_their_row_heading_plus_the_offset(rig: Rig) -> None:
    route = ["A-0", "A-1", "A-2", "B-0", "B-1", "C-0"]
    await rig.kb.apply(assign(SPEC, route))
    assert await rig.clock.run_until(lambda: rig.inspected_here() == set(route))
    yaws = [c.partition(" yaw ")[2] for c in rig.vehicle.commands if c.startswith("goto")]
    assert [float(y) for y in yaws[:5]] == pytest.approx([20.0] * 3 + [80.0] * 2, abs=0.01)
    assert yaws[5] == ""  # the lone point: no row heading
    assert all(abs((s.yaw_deg - 20.0 + 180) % 360 - 180) < 1.0 for s in rig.camera.shots[:3])


PLAN = small_plan(rows=2)


async def test_passes_take_the_offset_too(tmp_path: Path) -> None:
    spec = coverage_mission(PLAN)
    west = PLAN.frame.to_lonlat([[-40.0, -10.0]])[0]
    async with executor_rig(tmp_path, spec, (float(west[1]), float(west[0])), model=RGB_640,
                            config={"flight": {"heading_offset_deg": 90.0}}) as rig:
        first = PLAN.passes[0]
        await rig.kb.apply(assign(spec, [first.id]))
        assert await rig.clock.run_until(lambda: rig.kb.state.remaining_stretch(first.id)
                                         is None or len(rig.camera.shots) >= first.captures)
        expected = (first.heading_deg + 90.0) % 360.0
        gotos = [c for c in rig.vehicle.commands if c.startswith("goto")]
        assert len(gotos) == 2 and all(c.endswith(f"yaw {expected:g}") for c in gotos)
