"""MAVSDK's Action plugin flies the stub: arm, takeoff altitude, takeoff, goto, land, RTL."""

from __future__ import annotations

import asyncio
import math

import pytest
from mavsdk.plugins.telemetry import FlightMode

from mavlink_sim import geo
from tests.mavlink_sim.support import Recorder, airborne, first, healthy


async def test_takeoff_altitude_set_is_read_back_and_used_as_mis_takeoff_alt(start_stub, mavsdk_to):
    stub = await start_stub()
    drone = await mavsdk_to(stub.port)
    await drone.action.set_takeoff_altitude(17.5)
    assert await drone.action.get_takeoff_altitude() == 17.5
    assert stub.fleet.autopilots[0].params["MIS_TAKEOFF_ALT"] == 17.5


async def test_arm_then_takeoff_climbs_to_the_takeoff_altitude_and_hovers(start_stub, mavsdk_to):
    stub = await start_stub()
    drone = await mavsdk_to(stub.port)
    await healthy(drone)
    await drone.action.set_takeoff_altitude(12.0)
    await drone.action.arm()
    assert await first(drone.telemetry.subscribe_armed(), bool)
    await drone.action.takeoff()
    assert await first(drone.telemetry.subscribe_flight_mode(), lambda m: m == FlightMode.TAKEOFF)
    assert await first(drone.telemetry.subscribe_in_air(), bool)
    top = await first(drone.telemetry.subscribe_position(), lambda p: p.relative_altitude_m > 11.9)
    assert top.relative_altitude_m < 12.5
    assert stub.state()["landed_state"] == 3  # MAV_LANDED_STATE_TAKEOFF while hovering, as PX4


async def test_goto_location_flies_to_the_point_and_holds_there(start_stub, mavsdk_to):
    stub = await start_stub()
    drone = await mavsdk_to(stub.port)
    await airborne(drone)
    home = await first(drone.telemetry.subscribe_home())
    lat, lon = geo.offset(home.latitude_deg, home.longitude_deg, 60.0, -30.0)
    await drone.action.goto_location(lat, lon, home.absolute_altitude_m + 25.0, 90.0)
    assert await first(drone.telemetry.subscribe_flight_mode(), lambda m: m == FlightMode.HOLD)
    there = await first(
        drone.telemetry.subscribe_position(),
        lambda p: geo.distance_m(p.latitude_deg, p.longitude_deg, lat, lon) < 0.5,
    )
    assert abs(there.relative_altitude_m - 25.0) < 0.5
    heading = await first(drone.telemetry.subscribe_heading())
    assert abs(heading.heading_deg - 90.0) < 2.0


async def test_land_descends_lands_and_auto_disarms(start_stub, mavsdk_to):
    stub = await start_stub()
    drone = await mavsdk_to(stub.port)
    await airborne(drone)
    await drone.action.land()
    assert await first(drone.telemetry.subscribe_flight_mode(), lambda m: m == FlightMode.LAND)
    assert await first(drone.telemetry.subscribe_in_air(), lambda air: not air) is False
    assert await first(drone.telemetry.subscribe_armed(), lambda armed: not armed) is False
    position = await first(drone.telemetry.subscribe_position())
    assert abs(position.relative_altitude_m) < 0.1


async def test_return_to_launch_climbs_flies_home_and_lands(start_stub, mavsdk_to):
    stub = await start_stub(speedup=40.0, params={"RTL_RETURN_ALT": 30.0, "RTL_DESCEND_ALT": 15.0})
    drone = await mavsdk_to(stub.port)
    await airborne(drone)
    home = await first(drone.telemetry.subscribe_home())
    lat, lon = geo.offset(home.latitude_deg, home.longitude_deg, -80.0, 40.0)
    await drone.action.goto_location(lat, lon, home.absolute_altitude_m + 10.0, math.nan)
    await first(
        drone.telemetry.subscribe_position(),
        lambda p: geo.distance_m(p.latitude_deg, p.longitude_deg, lat, lon) < 1.0,
    )
    track = Recorder(drone.telemetry.subscribe_position())
    await drone.action.return_to_launch()
    assert await first(
        drone.telemetry.subscribe_flight_mode(), lambda m: m == FlightMode.RETURN_TO_LAUNCH
    )
    await first(drone.telemetry.subscribe_armed(), lambda armed: not armed, timeout_s=40)
    await track.stop()
    assert max(p.relative_altitude_m for p in track.values) > 29.0  # climbed to RTL_RETURN_ALT
    last = track.values[-1]
    assert (
        geo.distance_m(last.latitude_deg, last.longitude_deg, home.latitude_deg, home.longitude_deg)
        < 2.5
    )
    assert abs(last.relative_altitude_m) < 0.2


async def test_goto_with_a_yaw_turns_to_it_and_holds_it_all_along_the_leg(start_stub, mavsdk_to):
    stub = await start_stub(speedup=20.0)
    drone = await mavsdk_to(stub.port)
    await airborne(drone)
    home = await first(drone.telemetry.subscribe_home())
    lat, lon = geo.offset(home.latitude_deg, home.longitude_deg, 80.0, 0.0)
    headings = Recorder(drone.telemetry.subscribe_heading())
    attitude = Recorder(drone.telemetry.subscribe_attitude_euler())
    track = Recorder(drone.telemetry.subscribe_position())
    await drone.action.goto_location(lat, lon, home.absolute_altitude_m + 10.0, 90.0)
    await track.wait_for(lambda p: geo.distance_m(p.latitude_deg, p.longitude_deg, lat, lon) < 0.3)
    await asyncio.sleep(0.3)  # and it keeps the heading once there
    for rec in (headings, attitude, track):
        await rec.stop()
    north = [geo.north_east(home.latitude_deg, home.longitude_deg, p.latitude_deg,
                            p.longitude_deg)[0] for p in track.values]
    assert max(north) > 79.0
    # The turn (60 deg/s) is done within the first metres; after it, 90 deg all along.
    assert abs(headings.values[-1].heading_deg - 90.0) < 0.5
    late = headings.values[len(headings.values) // 4 :]
    assert all(abs(h.heading_deg - 90.0) < 1.0 for h in late)
    assert all(abs(a.yaw_deg - 90.0) < 1.0 for a in attitude.values[len(attitude.values) // 4 :])


async def test_change_speed_holds_for_the_leg_and_the_next_goto_until_hold_is_left(
    start_stub, mavsdk_to
):
    stub = await start_stub(speedup=20.0)
    drone = await mavsdk_to(stub.port)
    await airborne(drone)
    home = await first(drone.telemetry.subscribe_home())
    alt = home.absolute_altitude_m + 10.0

    async def leg(north_m: float) -> float:
        """Fly to `north_m` north of home; the top ground speed on the way."""
        lat, lon = geo.offset(home.latitude_deg, home.longitude_deg, north_m, 0.0)
        speeds = Recorder(drone.telemetry.subscribe_velocity_ned())
        await drone.action.goto_location(lat, lon, alt, math.nan)
        await first(
            drone.telemetry.subscribe_position(),
            lambda p: geo.distance_m(p.latitude_deg, p.longitude_deg, lat, lon) < 0.3,
        )
        await speeds.stop()
        return max(math.hypot(v.north_m_s, v.east_m_s) for v in speeds.values)

    await drone.action.hold()  # after takeoff the vehicle is in TAKEOFF; entering HOLD
    await drone.action.set_current_speed(2.0)  # resets the speed, so set it once in HOLD
    assert await leg(40.0) == pytest.approx(2.0, abs=0.05)
    assert await leg(0.0) == pytest.approx(2.0, abs=0.05)  # still HOLD: still 2 m/s
    await drone.action.hold()
    await drone.action.return_to_launch()
    await first(drone.telemetry.subscribe_flight_mode(), lambda m: m == FlightMode.RETURN_TO_LAUNCH)
    assert await leg(40.0) == pytest.approx(5.0, abs=0.1)  # HOLD entered anew: MPC_XY_CRUISE
