"""Captures through MAVLink: MAVSDK's camera plugin and IMAGE_START_CAPTURE to the autopilot."""

from __future__ import annotations

import asyncio

import pytest
from mavsdk.asyncio.plugins.camera import CameraAsync

from mavlink_sim import geo
from mavlink_sim.dialect import mavlink as M
from tests.mavlink_sim.support import Recorder, Sim, first, healthy


async def test_mavsdk_take_photo_reports_the_capture_with_the_vehicle_position(
    start_stub, mavsdk_to
):
    stub = await start_stub()
    drone = await mavsdk_to(stub.port)
    await healthy(drone)
    await drone.action.set_takeoff_altitude(8.0)
    await drone.action.arm()
    await drone.action.takeoff()
    await first(drone.telemetry.subscribe_position(), lambda p: p.relative_altitude_m > 7.5)
    camera = CameraAsync(drone.system)
    await first(camera.subscribe_camera_list(), lambda cams: len(cams.cameras) == 1)
    captures = Recorder(camera.subscribe_capture_info())
    await asyncio.sleep(0.2)
    await camera.take_photo(100)
    info = await captures.wait_for(lambda c: c.is_success)
    await captures.stop()
    position = await first(drone.telemetry.subscribe_position())
    assert info.component_id == 100 and info.index == 0
    assert (
        geo.distance_m(
            info.position.latitude_deg,
            info.position.longitude_deg,
            position.latitude_deg,
            position.longitude_deg,
        )
        < 1.0
    )
    assert info.position.relative_altitude_m == pytest.approx(8.0, abs=0.5)
    assert stub.state()["images_captured"] == 1


def test_image_start_capture_to_the_autopilot_is_answered_with_the_picture():
    sim = Sim(speedup=10.0)
    nan = float("nan")
    out = sim.send(
        M.MAVLink_command_long_message(
            1, 1, M.MAV_CMD_IMAGE_START_CAPTURE, 0, 0, 0, 1, 7, nan, nan, nan
        )
    )
    kinds = [m.get_type() for m in out]
    assert kinds == ["COMMAND_ACK", "CAMERA_IMAGE_CAPTURED"]
    ack, captured = out
    assert ack.result == M.MAV_RESULT_ACCEPTED
    assert captured.capture_result == 1 and captured.image_index == 0
    assert abs(captured.lat * 1e-7 - sim.ap.vehicle.lat_lon[0]) < 1e-6


def test_an_interval_capture_takes_the_requested_number_of_pictures():
    sim = Sim(speedup=10.0)
    nan = float("nan")
    start = M.MAVLink_command_long_message(
        1, 100, M.MAV_CMD_IMAGE_START_CAPTURE, 0, 0, 2.0, 3, 0, nan, nan, nan
    )
    assert sim.send(start)[0].result == M.MAV_RESULT_ACCEPTED
    sim.run(2.0)  # 20 simulated seconds: room for ten, but three were asked for
    shots = [m for m in sim.sent if m.get_type() == "CAMERA_IMAGE_CAPTURED"]
    assert [m.image_index for m in shots] == [0, 1, 2]
