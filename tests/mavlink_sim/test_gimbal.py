"""The gimbal (protocol v2): MAVSDK's gimbal plugin finds it, takes control, points it and
reads its attitude; limits and control are enforced; captures carry heading x gimbal."""

from __future__ import annotations

import math

import pytest
from mavsdk.asyncio.plugins.gimbal import GimbalAsync
from mavsdk.plugins.gimbal import ControlMode, GimbalError, GimbalMode, SendMode

from mavlink_sim import geo
from mavlink_sim.dialect import mavlink as M
from mavlink_sim.gimbal import GIMBAL_COMPID, PITCH_MIN_DEG, Gimbal
from mavlink_sim.rotation import from_euler, to_euler
from tests.mavlink_sim.support import GCS, Sim, airborne, first, take_photo

NAN = math.nan


async def test_mavsdk_takes_control_points_the_gimbal_and_captures_carry_its_attitude(
    start_stub, mavsdk_to
):
    stub = await start_stub(speedup=20.0)
    drone = await mavsdk_to(stub.port)
    gimbal = GimbalAsync(drone.system)
    found = await first(gimbal.subscribe_gimbal_list(), lambda g: len(g.gimbals) == 1)
    item = found.gimbals[0]
    assert (item.gimbal_manager_component_id, item.gimbal_device_id) == (1, GIMBAL_COMPID)
    assert item.model_name == "SimGimbal 3-axis"
    with pytest.raises(GimbalError):  # nobody took control yet: PX4 denies
        await gimbal.set_angles(item.gimbal_id, 0, -30, 0, GimbalMode.YAW_FOLLOW, SendMode.ONCE)
    await gimbal.take_control(item.gimbal_id, ControlMode.PRIMARY)
    status = await first(
        gimbal.subscribe_control_status(), lambda s: s.control_mode == ControlMode.PRIMARY
    )
    assert (status.sysid_primary_control, status.compid_primary_control) == GCS
    with pytest.raises(GimbalError):  # beyond the device's +30 deg: refused, not clamped
        await gimbal.set_angles(item.gimbal_id, 0, 60, 0, GimbalMode.YAW_FOLLOW, SendMode.ONCE)

    await airborne(drone)
    home = await first(drone.telemetry.subscribe_home())
    lat, lon = geo.offset(home.latitude_deg, home.longitude_deg, 1.0, 1.0)
    await drone.action.goto_location(lat, lon, home.absolute_altitude_m + 10.0, 45.0)
    await first(drone.telemetry.subscribe_heading(), lambda h: abs(h.heading_deg - 45.0) < 0.5)
    await gimbal.set_angles(item.gimbal_id, 0, -60, 0, GimbalMode.YAW_FOLLOW, SendMode.ONCE)
    attitude = await first(
        gimbal.subscribe_attitude(), lambda a: abs(a.euler_angle_forward.pitch_deg + 60) < 0.5
    )
    assert attitude.euler_angle_north.yaw_deg == pytest.approx(45.0, abs=1.0)
    shot = await take_photo(drone)
    assert shot.attitude_euler_angle.pitch_deg == pytest.approx(-60.0, abs=0.5)
    assert shot.attitude_euler_angle.yaw_deg == pytest.approx(45.0, abs=1.0)
    assert stub.state()["gimbal"]["primary_control"] == list(GCS)


async def test_streamed_set_attitude_with_yaw_lock_holds_the_earth_heading(start_stub, mavsdk_to):
    stub = await start_stub(speedup=20.0)
    drone = await mavsdk_to(stub.port)
    gimbal = GimbalAsync(drone.system)
    found = await first(gimbal.subscribe_gimbal_list(), lambda g: len(g.gimbals) == 1)
    gid = found.gimbals[0].gimbal_id
    await gimbal.take_control(gid, ControlMode.PRIMARY)
    await gimbal.set_angles(gid, 0, -20, 30, GimbalMode.YAW_LOCK, SendMode.STREAM)
    attitude = await first(
        gimbal.subscribe_attitude(), lambda a: abs(a.euler_angle_north.yaw_deg - 30) < 0.5
    )
    assert attitude.euler_angle_forward.pitch_deg == pytest.approx(-20.0, abs=0.5)
    assert stub.state()["gimbal"]["yaw_deg"] == pytest.approx(30.0, abs=0.5)


# --- the sans-IO gimbal -------------------------------------------------------------------


def pitchyaw(pitch: float, yaw: float, flags: int = 0) -> object:
    return M.MAVLink_command_long_message(
        1, 1, M.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, 0, pitch, yaw, NAN, NAN, flags, NAN, 154
    )


def configure(sysid: float, compid: float) -> object:
    return M.MAVLink_command_long_message(
        1, 1, M.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE, 0, sysid, compid, -1, -1, NAN, NAN, 154
    )


def ack(out: list) -> int:
    return next(m.result for m in out if m.get_type() == "COMMAND_ACK")


def test_control_is_taken_released_only_by_its_holder_and_the_autopilot_can_take_it():
    sim = Sim()
    assert ack(sim.send(configure(*GCS))) == M.MAV_RESULT_ACCEPTED
    assert sim.ap.gimbal.primary == GCS
    other = [m for _, m in sim.ap.receive(configure(-3, -3), (9, 190), sim.now())]
    assert ack(other) == M.MAV_RESULT_ACCEPTED and sim.ap.gimbal.primary == GCS  # not its own
    sim.send(configure(-3, -3))
    assert sim.ap.gimbal.primary == (0, 0)
    sim.send(configure(-2, -2))
    assert sim.ap.gimbal.primary == (1, 1)  # -2: the autopilot itself


def test_pitch_beyond_the_limit_is_denied_and_the_attitude_unchanged():
    sim = Sim()
    sim.send(configure(*GCS))
    assert ack(sim.send(pitchyaw(-45, 0))) == M.MAV_RESULT_ACCEPTED
    sim.run(2.0)
    assert ack(sim.send(pitchyaw(PITCH_MIN_DEG - 1, 0))) == M.MAV_RESULT_DENIED
    sim.run(2.0)
    assert math.degrees(sim.ap.gimbal.pitch.angle) == pytest.approx(-45.0, abs=0.01)


def test_set_attitude_from_someone_not_in_control_is_ignored_and_counted():
    sim = Sim()
    q = list(from_euler(0, math.radians(-30), 0))
    msg = M.MAVLink_gimbal_manager_set_attitude_message(1, 1, 0, 154, q, NAN, NAN, NAN)
    sim.send(msg)
    sim.run(1.0)
    assert sim.ap.gimbal.pitch.angle == 0.0 and sim.ap.gimbal.ignored == 1
    sim.send(configure(*GCS))
    sim.send(msg)
    sim.run(1.0)
    assert math.degrees(sim.ap.gimbal.pitch.angle) == pytest.approx(-30.0, abs=0.01)


def test_the_gimbal_slews_at_its_rate_and_a_nan_angle_keeps_its_axis():
    gimbal = Gimbal(sysid=1)
    gimbal.point(roll=0, pitch=math.radians(-60), yaw=NAN, rates=(NAN,) * 3, flags=0, heading=0)
    gimbal.step(0.5, heading=0.0)
    assert math.degrees(gimbal.pitch.angle) == pytest.approx(-45.0)  # 90 deg/s
    gimbal.point(roll=NAN, pitch=NAN, yaw=math.radians(20), rates=(NAN,) * 3, flags=0, heading=0)
    gimbal.step(1.0, heading=0.0)
    roll, pitch, yaw = to_euler(gimbal.quaternion())
    assert math.degrees(pitch) == pytest.approx(-60.0, abs=0.01)
    assert math.degrees(yaw) == pytest.approx(20.0, abs=0.01)
    assert roll == pytest.approx(0.0, abs=1e-9)


def test_yaw_lock_counter_turns_as_the_vehicle_yaws():
    gimbal = Gimbal(sysid=1)
    lock = M.GIMBAL_MANAGER_FLAGS_YAW_LOCK
    gimbal.point(roll=0, pitch=0, yaw=math.radians(90), rates=(NAN,) * 3, flags=lock, heading=0)
    for heading in (0.0, 0.5, 1.0):
        gimbal.step(5.0, heading=heading)
        assert gimbal.yaw.angle == pytest.approx(math.radians(90) - heading)


def test_a_mission_takes_gimbal_control_obeys_its_gimbal_items_and_gives_control_back():
    sim = Sim(speedup=20.0)
    sim.send(configure(*GCS))
    lat, lon = geo.offset(sim.ap.vehicle.home.lat, sim.ap.vehicle.home.lon, 20.0, 0.0)
    items = [
        M.MAVLink_mission_item_int_message(
            1, 1, 0, M.MAV_FRAME_MISSION, M.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, 0, 1,
            -80, 0, NAN, NAN, 0, 0, 154, 0,
        ),
        M.MAVLink_mission_item_int_message(
            1, 1, 1, 6, M.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 2, 0, NAN,
            round(lat * 1e7), round(lon * 1e7), 10.0, 0,
        ),
    ]
    sim.send(M.MAVLink_mission_count_message(1, 1, len(items), 0))
    for item in items:
        sim.send(item)
    sim.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    sim.command(M.MAV_CMD_MISSION_START, 0, 0)
    assert sim.ap.gimbal.primary == (1, 1)  # PX4's navigator acquires it for the mission
    sim.run(2.0)
    assert math.degrees(sim.ap.gimbal.pitch.angle) == pytest.approx(-80.0, abs=0.1)
    sim.command(M.MAV_CMD_DO_SET_MODE, 129, 4, 3)  # HOLD
    assert sim.ap.gimbal.primary == (0, 0)
