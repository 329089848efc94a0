"""The executor with battery swaps, on a fake vehicle and a manual clock: it ends each sortie
where the sortie planner does, lands, waits on the ground keeping its route, flies on once
the battery reads fresh (or the crew says so), and comes home early when the reading drops
below what the item and the return need."""

from __future__ import annotations

from collections.abc import AsyncIterator
from pathlib import Path

import pytest

from agent.sorties import AWAITING_SWAP, DroneStart, cut_sorties
from tests.agent.executor_rig import Rig, executor_rig
from tests.agent.plans import RGB_640, coverage_mission, small_plan

PLAN = small_plan(rows=6, tables=3)
SPEC = coverage_mission(PLAN)
PASSES = [p.id for p in PLAN.passes]
SITE_LONLAT = PLAN.frame.to_lonlat([[-30.0, -20.0]])[0]
SITE = (float(SITE_LONLAT[1]), float(SITE_LONLAT[0]))
SORTIES = {"flight": {"endurance_s": 300.0, "swap_time_s": 60.0},
           "mission": {"bad_camera_after": 50}}
DRAIN_PCT_PER_S = 0.85 * 100.0 / 300.0
"""A pack that lasts a little longer than the model says (as the stub's does)."""


@pytest.fixture
async def rig(tmp_path: Path) -> AsyncIterator[Rig]:
    async with executor_rig(tmp_path, SPEC, SITE, model=RGB_640, config=SORTIES) as running:
        running.vehicle.drain_pct_per_s = DRAIN_PCT_PER_S
        yield running


def done(rig: Rig) -> list[str]:
    return [p for p in PASSES if rig.kb.state.remaining_stretch(p) is None]


def waiting(rig: Rig) -> bool:
    return rig.executor.state.startswith(AWAITING_SWAP) and not rig.vehicle.telemetry.in_air


async def test_sorties_end_where_the_planner_cuts_them_and_resume_after_the_swap(
    rig: Rig,
) -> None:
    swapped: list[bool] = []
    rig.executor.on_swapped = swapped.append
    planned, _ = cut_sorties(rig.kb.state, PASSES, DroneStart("1", SITE, SITE),
                             rig.executor.sortie_settings())
    assert len(planned) >= 3
    await rig.kb.apply(rig.assign(PASSES))
    for k in range(2):  # two sorties and two swaps show the cycle (the plan needs more)
        assert await rig.clock.run_until(lambda: waiting(rig))
        assert done(rig) == [w for t in planned[:k + 1] for w in t.items]
        assert rig.executor.route() == [w for t in planned[k + 1:] for w in t.items]  # kept
        assert rig.executor.sortie_outlook()[:2] == (k + 1, len(planned))
        rig.clock.advance(600.0)  # nobody swaps: it waits
        assert waiting(rig)
        rig.vehicle.set_battery(100.0)
        assert await rig.clock.run_until(lambda: rig.vehicle.telemetry.in_air)
        assert rig.executor.sorties_flown == k + 2
    assert swapped == [False, False]  # planned swaps: nothing to re-auction


async def test_a_battery_that_drops_mid_pass_sends_the_drone_home_early_and_the_crew_resumes_it(
    rig: Rig,
) -> None:
    swapped: list[bool] = []
    rig.executor.on_swapped = swapped.append
    await rig.kb.apply(rig.assign(PASSES))
    assert await rig.clock.run_until(lambda: len(rig.camera.shots) >= 2)
    rig.vehicle.set_battery(50.0)  # the model says about 85 %
    assert await rig.clock.run_until(lambda: waiting(rig))
    assert len(rig.executor.landing_pct) == 1 and rig.executor.landing_pct[0] < 50.0
    assert done(rig) == []  # it left its first pass for later
    assert rig.executor.route() == PASSES
    rig.clock.advance(600.0)
    assert waiting(rig)  # its reading does not say fresh
    rig.executor.battery_swapped()  # the crew says so
    assert await rig.clock.run_until(lambda: rig.vehicle.telemetry.in_air)
    assert swapped == [True]
    assert "return_to_launch" in rig.vehicle.commands
