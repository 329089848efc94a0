"""The mission executor on points, on a fake vehicle and a manual clock (`executor_rig`):
minutes of flight in milliseconds, with the real knowledge base, mission sync and capture
pipeline."""

from __future__ import annotations

from collections.abc import AsyncIterator
from pathlib import Path

import numpy as np
import pytest

from agent.kb.facts import Facts, MissionSpec, Target
from auction.geo import LocalFrame
from tests.agent.executor_rig import ME, Rig, executor_rig
from tests.agent.executor_rig import assign as assign_in

HOME = (37.4400, -5.9900)


def targets(*east_north: tuple[float, float]) -> tuple[Target, ...]:
    frame = LocalFrame(*HOME)
    out = []
    for i, (east, north) in enumerate(east_north):
        lat, lon, _ = frame.to_geodetic(np.array([[east, north, 0.0]]))[0]
        out.append(Target(f"w{i + 1}", float(lat), float(lon)))
    return tuple(out)


SPEC = MissionSpec.create("fleet", "executor test", 1.0, 20.0,
                          targets((40, 0), (80, 0), (80, 40), (0, 60)))


def assign(route: list[str], drone: str = ME, epoch: int = 1,
           others: dict[str, list[str]] | None = None) -> Facts:
    """An auction of `epoch` giving `route` to `drone` (and `others` their routes)."""
    return assign_in(SPEC, route, drone, epoch, others)


@pytest.fixture
async def rig(tmp_path: Path) -> AsyncIterator[Rig]:
    async with executor_rig(tmp_path, SPEC, HOME,
                            config={"mission": {"bad_camera_after": 2}}) as running:
        yield running


async def test_flies_its_route_captures_each_target_and_lands(rig: Rig) -> None:
    await rig.kb.apply(assign(["w1", "w2", "w3"]))
    assert await rig.clock.run_until(lambda: rig.inspected_here() == {"w1", "w2", "w3"})
    assert await rig.clock.run_until(rig.landed)
    assert rig.executor.state == "waiting"  # w4 is nobody's yet: the mission is not done
    assert rig.vehicle.commands[:2] == ["arm", "takeoff 20"]
    assert [c.split()[0] for c in rig.vehicle.commands[2:]] == [
        "goto", "goto", "goto", "return_to_launch"]
    took_off = rig.states.index("taking off")
    assert rig.states[took_off + 1] == "inspecting 0/3"


async def test_a_new_route_re_targets_the_vehicle_mid_leg(rig: Rig) -> None:
    await rig.kb.apply(assign(["w2", "w1"]))
    assert await rig.clock.run_until(lambda: rig.vehicle.commands[-1].startswith("goto"))
    rig.clock.advance(2.0)  # on the way to w2, well short of it
    await rig.clock.settle()
    assert not rig.at("w2") and rig.vehicle.telemetry.in_air
    await rig.kb.apply(assign(["w4"], epoch=2, others={"2": ["w2", "w1"]}))  # a newer auction
    assert await rig.clock.run_until(lambda: rig.inspected_here() == {"w4"})
    w2, w4 = rig.kb.state.waypoints["w2"], rig.kb.state.waypoints["w4"]
    assert rig.vehicle.commands[2:4] == [f"goto {w2.lat:.6f} {w2.lon:.6f} 20",
                                         f"goto {w4.lat:.6f} {w4.lon:.6f} 20"]
    assert "w2" not in rig.inspected_here()


async def test_work_taken_over_by_a_peer_is_not_flown(rig: Rig) -> None:
    await rig.kb.apply(assign(["w1", "w2"]))
    assert await rig.clock.run_until(lambda: rig.inspected_here() == {"w1"})
    await rig.kb.apply(assign(["w2"], drone="2", epoch=2))
    assert await rig.clock.run_until(rig.landed)
    assert rig.inspected_here() == {"w1"}


async def test_low_battery_hands_the_route_off_and_returns(rig: Rig) -> None:
    await rig.kb.apply(assign(["w1", "w2", "w3", "w4"]))
    assert await rig.clock.run_until(lambda: rig.inspected_here() == {"w1"})
    rig.vehicle.set_battery(27.0)  # above the 25 % reserve, below what the rest needs
    assert await rig.clock.run_until(lambda: bool(rig.kb.state.retired(ME)))
    assert rig.kb.state.retired(ME) == "low battery: 27 %"
    assert await rig.clock.run_until(rig.landed)
    assert rig.inspected_here() == {"w1"}
    assert rig.executor.state == "retired: low battery: 27 %"


async def test_a_rejected_capture_is_left_until_reassigned_then_flown_again(rig: Rig) -> None:
    rig.camera.defect = "blur"
    await rig.kb.apply(assign(["w1", "w2"]))
    assert await rig.clock.run_until(lambda: rig.rejected_here() == ["w1"])
    assert await rig.clock.run_until(lambda: rig.route() == ["w2"])  # w1 waits for an auction
    rig.camera.defect = "clean"
    await rig.kb.apply(assign(["w1"], epoch=2))  # nobody else left: it comes back here
    assert await rig.clock.run_until(lambda: "w1" in rig.inspected_here())
    assert rig.rejected_here() == ["w1"]


async def test_captures_rejected_in_a_row_retire_the_drone_as_a_bad_camera(rig: Rig) -> None:
    rig.camera.defect = "glare"
    await rig.kb.apply(assign(["w1", "w2", "w3"]))
    assert await rig.clock.run_until(lambda: bool(rig.kb.state.retired(ME)))
    assert rig.kb.state.retired(ME) == "bad camera: 2 captures in a row rejected"
    assert sorted(rig.rejected_here()) == ["w1", "w2"]
    assert await rig.clock.run_until(rig.landed)


async def test_abort_returns_and_lands(rig: Rig) -> None:
    await rig.kb.apply(assign(["w1", "w2", "w3"]))
    assert await rig.clock.run_until(lambda: rig.vehicle.telemetry.in_air)
    rig.executor.abort(SPEC.mission_id)
    assert await rig.clock.run_until(rig.landed)
    assert rig.executor.state == "aborted"
    assert rig.vehicle.commands[-1] == "return_to_launch"
    assert rig.route() == []


async def test_new_work_on_the_way_home_turns_the_drone_around(rig: Rig) -> None:
    await rig.kb.apply(assign(["w1"]))
    assert await rig.clock.run_until(lambda: rig.vehicle.commands[-1] == "return_to_launch")
    await rig.kb.apply(assign(["w3"], epoch=2))
    assert await rig.clock.run_until(lambda: rig.inspected_here() == {"w1", "w3"})
    assert await rig.clock.run_until(rig.landed)
    first_return = rig.vehicle.commands.index("return_to_launch")
    w3 = rig.kb.state.waypoints["w3"]
    assert rig.vehicle.commands[first_return + 1] == f"goto {w3.lat:.6f} {w3.lon:.6f} 20"
    assert rig.vehicle.commands[-1] == "return_to_launch"


async def test_a_command_the_autopilot_refuses_hands_the_route_off(rig: Rig) -> None:
    rig.vehicle.fail_next("goto", "COMMAND_DENIED")
    await rig.kb.apply(assign(["w1", "w2"]))
    assert await rig.clock.run_until(lambda: bool(rig.kb.state.retired(ME)))
    assert rig.kb.state.retired(ME) == "autopilot: goto: COMMAND_DENIED"
    assert await rig.clock.run_until(rig.landed)


async def test_an_autopilot_failsafe_hands_the_route_off(rig: Rig) -> None:
    await rig.kb.apply(assign(["w1", "w2", "w3"]))
    assert await rig.clock.run_until(lambda: rig.inspected_here() == {"w1"})
    rig.vehicle.failsafe("RETURN_TO_LAUNCH")
    assert await rig.clock.run_until(lambda: bool(rig.kb.state.retired(ME)))
    assert rig.kb.state.retired(ME) == "autopilot failsafe: RETURN_TO_LAUNCH"


async def test_a_lost_autopilot_link_hands_the_route_off_after_a_while(rig: Rig) -> None:
    await rig.kb.apply(assign(["w1", "w2", "w3"]))
    assert await rig.clock.run_until(lambda: rig.vehicle.telemetry.in_air)
    assert await rig.clock.run_until(lambda: rig.vehicle.commands[-1].startswith("goto"))
    rig.vehicle.lose_link()  # mid-leg: no command fails, only the telemetry says so
    lost_at = rig.clock.monotonic()
    assert await rig.clock.run_until(lambda: bool(rig.kb.state.retired(ME)))
    assert rig.kb.state.retired(ME) == "autopilot link lost"
    assert rig.clock.monotonic() - lost_at > 5.0


async def test_a_leg_with_its_own_speed_is_flown_at_it_and_the_next_at_cruise(
    tmp_path: Path,
) -> None:
    w1, w2 = targets((40, 0), (80, 0))
    spec = MissionSpec.create("fleet", "speeds", 1.0, 20.0,
                              (Target(w1.id, w1.lat, w1.lon, speed_m_s=3.0), w2))
    async with executor_rig(tmp_path, spec, HOME) as rig:
        await rig.kb.apply(assign_in(spec, ["w1", "w2"]))
        assert await rig.clock.run_until(lambda: rig.inspected_here() == {"w1", "w2"})
        legs = [c.split()[0] + (" " + c.split()[1] if c.startswith("speed") else "")
                for c in rig.vehicle.commands if c.startswith(("goto", "speed"))]
        cruise = rig.executor.config.flight.cruise_speed_m_s
        assert legs[:4] == ["goto", "speed 3", "goto", f"speed {cruise:g}"]
