"""Each injected fault, and what MAVSDK then sees."""

from __future__ import annotations

import time

import pytest
from mavsdk.plugins.action import ActionError, ActionResult
from mavsdk.plugins.telemetry import FlightMode

from mavlink_sim import control
from tests.mavlink_sim.support import Recorder, airborne, first, healthy


async def inject(stub, spec: str) -> dict:
    reply = await control.request(stub.control, {"cmd": "fault", "spec": spec})
    assert reply["ok"], reply
    return reply


async def test_crash_silences_the_vehicle_and_mavsdk_reports_it_disconnected(start_stub, mavsdk_to):
    stub = await start_stub()
    drone = await mavsdk_to(stub.port)
    await healthy(drone)
    states = Recorder(drone.system.is_connected_state())
    endpoint = stub.fleet.endpoints[0]
    await inject(stub, "crash")
    sent_at_crash, crashed_at = endpoint.sent, time.monotonic()
    assert await states.wait_for(lambda connected: connected is False, timeout_s=10) is False
    await states.stop()
    assert endpoint.sent == sent_at_crash  # not one more datagram after the crash
    assert time.monotonic() - crashed_at > 1.0  # MAVSDK waits for missing heartbeats
    assert stub.state()["faults"]["crashed"]


async def test_link_loss_disconnects_for_its_duration_then_reconnects(start_stub, mavsdk_to):
    stub = await start_stub()
    drone = await mavsdk_to(stub.port)
    await healthy(drone)
    states = Recorder(drone.system.is_connected_state())
    await inject(stub, "link-loss:3.5")
    await states.wait_for(lambda connected: connected is False, timeout_s=10)
    await states.wait_for(lambda connected: connected is True, timeout_s=10)
    await states.stop()
    assert states.values[:2] == [False, True]


async def test_battery_drop_shows_in_mavsdk_and_low_battery_blocks_arming(start_stub, mavsdk_to):
    stub = await start_stub()
    drone = await mavsdk_to(stub.port)
    await healthy(drone)
    texts = Recorder(drone.telemetry.subscribe_status_text())
    await inject(stub, "battery:30")
    battery = await first(drone.telemetry.subscribe_battery(), lambda b: b.remaining_percent < 50)
    assert battery.remaining_percent == pytest.approx(30.0, abs=0.5)
    await inject(stub, "battery:12")
    await first(drone.telemetry.subscribe_health(), lambda h: not h.is_armable)
    with pytest.raises(ActionError) as refused:
        await drone.action.arm()
    assert refused.value.result == ActionResult.COMMAND_DENIED
    await texts.wait_for(lambda t: "low battery" in t.text)
    await texts.stop()


async def test_battery_drop_in_flight_warns_low_battery(start_stub, mavsdk_to):
    stub = await start_stub()
    drone = await mavsdk_to(stub.port)
    await airborne(drone, 20.0)
    texts = Recorder(drone.telemetry.subscribe_status_text())
    await inject(stub, "battery:14")
    warning = await texts.wait_for(lambda t: "Low battery" in t.text)
    assert warning.type.name == "WARNING"
    await texts.stop()
    assert await first(drone.telemetry.subscribe_in_air())  # PX4's default: warn, keep flying


async def test_rejected_commands_raise_action_error_until_the_count_is_spent(start_stub, mavsdk_to):
    stub = await start_stub()
    drone = await mavsdk_to(stub.port)
    await healthy(drone)
    await inject(stub, "reject:2")
    for _ in range(2):
        with pytest.raises(ActionError) as refused:
            await drone.action.arm()
        assert refused.value.result == ActionResult.COMMAND_DENIED
    await drone.action.arm()
    assert await first(drone.telemetry.subscribe_armed(), bool)


async def test_gps_loss_clears_global_position_health_and_refuses_arming(start_stub, mavsdk_to):
    stub = await start_stub()
    drone = await mavsdk_to(stub.port)
    await healthy(drone)
    await inject(stub, "gps-loss:20")
    health = await first(drone.telemetry.subscribe_health(), lambda h: not h.is_global_position_ok)
    assert not health.is_armable
    gps = await first(drone.telemetry.subscribe_gps_info(), lambda g: g.num_satellites == 0)
    assert gps.fix_type.name == "NO_FIX"
    with pytest.raises(ActionError):
        await drone.action.arm()
    await first(drone.telemetry.subscribe_health_all_ok(), bool)  # back after 20 sim s
    await drone.action.arm()


async def test_gps_loss_in_flight_makes_px4_land(start_stub, mavsdk_to):
    stub = await start_stub()
    drone = await mavsdk_to(stub.port)
    await airborne(drone, 10.0)
    await inject(stub, "gps-loss")
    assert await first(drone.telemetry.subscribe_flight_mode(), lambda m: m == FlightMode.LAND)
    await first(drone.telemetry.subscribe_in_air(), lambda air: not air)


async def test_motor_failure_descends_lands_and_the_vehicle_cannot_fly_again(start_stub, mavsdk_to):
    stub = await start_stub()
    drone = await mavsdk_to(stub.port)
    await airborne(drone, 20.0)
    track = Recorder(drone.telemetry.subscribe_position())
    await inject(stub, "motor-failure")
    assert await first(drone.telemetry.subscribe_flight_mode(), lambda m: m == FlightMode.LAND)
    with pytest.raises(ActionError):
        await drone.action.return_to_launch()
    await first(drone.telemetry.subscribe_in_air(), lambda air: not air)
    await first(drone.telemetry.subscribe_armed(), lambda armed: not armed)
    await track.stop()
    assert track.values[-1].relative_altitude_m < 0.2
    with pytest.raises(ActionError):
        await drone.action.arm()


async def test_a_fault_plan_fires_at_its_simulated_time(start_stub, mavsdk_to):
    stub = await start_stub(faults=[], speedup=20.0)
    drone = await mavsdk_to(stub.port)
    await healthy(drone)
    reply = await inject(stub, "battery:40@airborne=10")
    assert reply["scheduled"] == [0]
    await drone.action.arm()
    await drone.action.takeoff()
    battery = await first(drone.telemetry.subscribe_battery(), lambda b: b.remaining_percent < 50)
    state = stub.state()
    assert state["in_air"] and battery.remaining_percent == pytest.approx(40.0, abs=0.5)
