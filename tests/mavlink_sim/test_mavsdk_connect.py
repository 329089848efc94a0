"""MAVSDK connects to the stub as it does to PX4 SITL and reads its telemetry."""

from __future__ import annotations

from typing import Any

from mavsdk.asyncio import Autopilot, ComponentType, Configuration, Vehicle
from mavsdk.plugins.telemetry import FixType, FlightMode

from mavlink_sim import DEFAULT_HOME
from mavlink_sim.dialect import mavlink as M
from tests.mavlink_sim.support import Sim, connect, destroy_all, first, healthy


async def test_mavsdk_finds_a_px4_multicopter_with_system_id_instance_plus_one(
    start_stub, mavsdk_to
):
    stub = await start_stub(instance=3)
    drone = await mavsdk_to(stub.port + 3)
    assert await drone.system.get_system_id() == 4
    assert await drone.system.autopilot_type() == Autopilot.PX4
    assert await drone.system.vehicle_type() == Vehicle.MULTICOPTER
    assert await drone.system.is_connected()


async def test_health_is_all_ok_after_boot(start_stub, mavsdk_to):
    stub = await start_stub()
    drone = await mavsdk_to(stub.port)
    await healthy(drone)
    health = await first(drone.telemetry.subscribe_health())
    assert health.is_global_position_ok and health.is_local_position_ok
    assert health.is_home_position_ok and health.is_armable
    assert health.is_gyrometer_calibration_ok and health.is_accelerometer_calibration_ok


async def test_telemetry_streams_deliver_position_battery_state_mode_and_home(
    start_stub, mavsdk_to
):
    stub = await start_stub()
    drone = await mavsdk_to(stub.port)
    t = drone.telemetry
    position = await first(t.subscribe_position())
    assert abs(position.latitude_deg - DEFAULT_HOME.lat) < 1e-6
    assert abs(position.longitude_deg - DEFAULT_HOME.lon) < 1e-6
    assert abs(position.absolute_altitude_m - DEFAULT_HOME.alt) < 0.01
    assert abs(position.relative_altitude_m) < 0.01
    battery = await first(t.subscribe_battery())
    assert battery.remaining_percent == 100.0 and 16.0 < battery.voltage_v < 16.3
    assert await first(t.subscribe_armed()) is False
    assert await first(t.subscribe_in_air()) is False
    assert await first(t.subscribe_flight_mode()) == FlightMode.HOLD
    home = await first(t.subscribe_home())
    assert abs(home.latitude_deg - DEFAULT_HOME.lat) < 1e-6
    assert abs(home.absolute_altitude_m - DEFAULT_HOME.alt) < 0.01
    gps = await first(t.subscribe_gps_info())
    assert gps.fix_type == FixType.FIX_3D and gps.num_satellites >= 10


async def test_vehicle_starts_spaced_east_of_home_by_instance(start_stub, mavsdk_to):
    stub = await start_stub(instance=2, spacing_m=10.0)
    drone = await mavsdk_to(stub.port + 2)
    position = await first(drone.telemetry.subscribe_position())
    assert abs(position.latitude_deg - DEFAULT_HOME.lat) < 1e-6
    assert position.longitude_deg > DEFAULT_HOME.lon + 1.5e-4  # ~20 m east at 35 deg N


async def test_a_companion_computer_sharing_the_vehicles_system_id_flies_it(start_stub):
    stub = await start_stub()
    instances: list[Any] = []
    config = Configuration.create_with_component_type(ComponentType.COMPANION_COMPUTER)
    assert (config.system_id, config.component_id) == (1, 195)  # the vehicle's own sysid
    try:
        drone = await connect(stub.port, sysid=1, compid=195, cleanup=instances)
        await healthy(drone)
        await drone.action.arm()
        assert await first(drone.telemetry.subscribe_armed(), bool)
    finally:
        destroy_all(instances)


def test_commands_for_another_system_are_left_alone():
    sim = Sim()
    out = sim.send(M.MAVLink_command_long_message(7, 1, 400, 0, 1, *[float("nan")] * 6))
    assert out == [] and not sim.ap.vehicle.armed
