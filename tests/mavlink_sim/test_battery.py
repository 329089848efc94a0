"""Batteries for many sorties: the pack sized by endurance, swapped on the ground through the
control socket (refused in the air), and what MAVSDK then reads."""

from __future__ import annotations

from typing import Any

import pytest
from mavsdk.asyncio.plugins.param import ParamAsync

from mavlink_sim import control
from mavlink_sim.runner import StubConfig
from tests.mavlink_sim.support import Sim, airborne, first, healthy

CRUISE_A = 14.0  # the default airframe's draw at cruise


async def test_a_swap_is_refused_in_the_air_and_gives_a_full_battery_once_landed(
    start_stub: Any, mavsdk_to: Any
) -> None:
    stub = await start_stub(speedup=20.0, endurance_s=600.0)
    drone = await mavsdk_to(stub.port)
    capacity = await ParamAsync(drone.system).get_param_float("BAT1_CAPACITY")
    assert capacity == pytest.approx(600.0 * CRUISE_A / 3.6, abs=0.5)
    await airborne(drone)
    await control.request(stub.control, {"cmd": "fault", "spec": "battery:40"})
    await first(drone.telemetry.subscribe_battery(), lambda b: b.remaining_percent < 41)
    reply = await control.request(stub.control, {"cmd": "swap-battery"})
    assert not reply["ok"] and "in the air" in reply["error"]
    await drone.action.land()
    await first(drone.telemetry.subscribe_armed(), lambda armed: not armed)
    reply = await control.request(stub.control, {"cmd": "swap-battery", "instance": 0})
    assert reply == {"ok": True, "swapped": [0]}
    battery = await first(drone.telemetry.subscribe_battery(), lambda b: b.remaining_percent > 99)
    assert battery.remaining_percent == pytest.approx(100.0)
    assert stub.state()["battery_swaps"] == 1
    await healthy(drone)  # armable again for the next sortie
    await drone.action.arm()


def test_a_swap_is_refused_while_armed_on_the_ground_and_clears_the_low_battery_state() -> None:
    sim = Sim(speedup=10.0)
    sim.ap.vehicle.battery.set_remaining(0.10)
    sim.run(0.2)
    assert sim.ap.commander.preflight_failures() == ["Preflight Fail: low battery"]
    sim.ap.vehicle.battery.set_remaining(0.50)
    sim.ap.commander.arm(sim.link)
    assert sim.ap.swap_battery(sim.now()) == "the vehicle is armed"
    sim.ap.commander.disarm()
    sim.ap.vehicle.battery.set_remaining(0.10)
    assert sim.ap.swap_battery(sim.now()) is None
    assert sim.ap.vehicle.battery.remaining == 1.0 and sim.ap.vehicle.battery.consumed_mah == 0
    sim.run(0.2)
    assert sim.ap.commander.preflight_failures() == []
    warnings = sim.texts().count("Low battery level! Return advised")
    sim.ap.vehicle.battery.set_remaining(0.10)  # the next sortie's battery runs low: warned anew
    sim.run(0.2)
    assert sim.texts().count("Low battery level! Return advised") == warnings + 1


def test_endurance_sizes_the_pack_for_that_many_seconds_of_cruise() -> None:
    config = StubConfig(endurance_s=1800.0)
    assert config.battery().capacity_mah == pytest.approx(1800.0 * CRUISE_A / 3.6)
    with pytest.raises(ValueError, match="endurance"):
        StubConfig(endurance_s=5.0).check()
