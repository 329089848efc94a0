"""Captures through MAVLink: MAVSDK's camera plugin and IMAGE_START_CAPTURE to the autopilot."""

from __future__ import annotations

import asyncio
import itertools
import json

import pytest
from mavsdk.asyncio.plugins.camera import CameraAsync
from mavsdk.asyncio.plugins.mavlink_direct import MavlinkDirectAsync
from mavsdk.plugins.mavlink_direct import MavlinkMessage

from mavlink_sim import geo
from mavlink_sim.dialect import mavlink as M
from survey.camera import camera_preset
from tests.mavlink_sim.support import Recorder, Sim, airborne, first, take_photo


async def test_mavsdk_take_photo_reports_the_capture_with_the_vehicle_position(
    start_stub, mavsdk_to
):
    stub = await start_stub()
    drone = await mavsdk_to(stub.port)
    await airborne(drone, 8.0)
    info = await take_photo(drone)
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


# --- the camera's model, distance triggering, missed captures -----------------------------


async def test_mavsdk_reads_the_configured_thermal_camera_model(start_stub, mavsdk_to):
    stub = await start_stub(camera=camera_preset("thermal-640"), gimbal=False)
    drone = await mavsdk_to(stub.port)
    camera = CameraAsync(drone.system)
    cameras = await first(camera.subscribe_camera_list(), lambda c: len(c.cameras) == 1)
    info = cameras.cameras[0]
    assert (info.horizontal_resolution_px, info.vertical_resolution_px) == (640, 512)
    assert info.focal_length_mm == pytest.approx(13.0)
    assert info.horizontal_sensor_size_mm == pytest.approx(640 * 12e-3)
    assert info.vertical_sensor_size_mm == pytest.approx(512 * 12e-3)
    assert info.model_name == "SimCam thermal-640"


async def test_distance_triggering_spaces_captures_as_asked_along_a_goto_leg(
    start_stub, mavsdk_to
):
    stub = await start_stub(speedup=20.0, gimbal=False)
    drone = await mavsdk_to(stub.port)
    await airborne(drone)
    home = await first(drone.telemetry.subscribe_home())
    direct = MavlinkDirectAsync(drone.system)
    triggers = Recorder(direct.subscribe_message("CAMERA_TRIGGER"))
    reports = Recorder(direct.subscribe_message("CAMERA_IMAGE_CAPTURED"))
    captures = Recorder(CameraAsync(drone.system).subscribe_capture_info())
    await asyncio.sleep(0.3)
    ack = await direct.send_command(trigger_distance(drone, 5.0))
    assert json.loads(ack.fields_json)["result"] == M.MAV_RESULT_ACCEPTED
    lat, lon = geo.offset(home.latitude_deg, home.longitude_deg, 42.0, 0.0)
    await drone.action.goto_location(lat, lon, home.absolute_altitude_m + 10.0, 0.0)
    await first(
        drone.telemetry.subscribe_position(),
        lambda p: geo.distance_m(p.latitude_deg, p.longitude_deg, lat, lon) < 0.3,
    )
    await direct.send_command(trigger_distance(drone, 0.0))  # 0 pauses the trigger
    await asyncio.sleep(0.5)
    for recorder in (captures, triggers, reports):
        await recorder.stop()
    # MAVSDK's camera plugin passes on both reports of a shot: the camera's (component 100)
    # and the autopilot's own (component 1), as from PX4 v1.16 with a MAVLink camera.
    shots = sorted((c for c in captures.values if c.component_id == 100), key=lambda c: c.index)
    from_autopilot = [c for c in captures.values if c.component_id == 1]
    assert [c.index for c in from_autopilot] == list(range(9))
    gaps = [
        geo.distance_m(
            a.position.latitude_deg, a.position.longitude_deg,
            b.position.latitude_deg, b.position.longitude_deg,
        )
        for a, b in itertools.pairwise(shots)
    ]
    assert len(shots) == 9  # the first where it was enabled, then every 5 m of 42 m
    assert all(abs(gap - 5.0) < 0.05 for gap in gaps), gaps
    assert all(c.is_success and abs(c.position.relative_altitude_m - 10.0) < 0.5 for c in shots)
    seqs = [json.loads(m.fields_json)["seq"] for m in triggers.values]
    assert seqs == list(range(9))
    assert stub.state()["camera_triggers"] == 9
    # PX4's own report of each trigger, from the autopilot: what a vehicle with no MAVLink
    # camera (PX4 SITL) gives, with the trigger's sequence number as its index.
    own = [json.loads(m.fields_json) for m in reports.values if m.component_id == 1]
    assert [r["image_index"] for r in own] == seqs
    assert [(r["lat"], r["lon"]) for r in own] == [
        (round(c.position.latitude_deg * 1e7), round(c.position.longitude_deg * 1e7))
        for c in shots
    ]


def trigger_distance(drone, metres: float) -> MavlinkMessage:
    fields = {
        "target_system": 1, "target_component": 1, "command": M.MAV_CMD_DO_SET_CAM_TRIGG_DIST,
        "confirmation": 0, "param1": metres, "param2": 0, "param3": 0, "param4": 0,
        "param5": 0, "param6": 0, "param7": 0,
    }
    return MavlinkMessage("COMMAND_LONG", 245, 190, 1, 1, json.dumps(fields))


def test_trigger_off_leaves_the_distance_command_unanswered_as_px4_does():
    sim = Sim(params={"TRIG_MODE": 0})
    command = M.MAV_CMD_DO_SET_CAM_TRIGG_DIST
    out = sim.send(M.MAVLink_command_long_message(1, 1, command, 0, 5, 0, 0, 0, 0, 0, 0))
    assert out == []
    assert sim.ap.trigger.seq == 0


def test_a_missed_capture_is_sent_again_when_asked_for_by_index():
    sim = Sim(speedup=10.0)
    nan = float("nan")
    for _ in range(3):
        sim.send(M.MAVLink_command_long_message(1, 100, 2000, 0, 0, 0, 1, 0, nan, nan, nan))
        sim.run(0.1)
    out = sim.send(M.MAVLink_command_long_message(1, 100, 512, 0, 263, 1, nan, nan, nan, nan, nan))
    assert [m.get_type() for m in out] == ["CAMERA_IMAGE_CAPTURED", "COMMAND_ACK"]
    assert out[0].image_index == 1 and out[1].result == M.MAV_RESULT_ACCEPTED
    out = sim.send(M.MAVLink_command_long_message(1, 100, 512, 0, 263, 99, nan, nan, nan, nan, nan))
    assert [m.result for m in out] == [M.MAV_RESULT_DENIED]


def test_a_trigger_faster_than_the_camera_reports_a_failed_capture():
    sim = Sim(speedup=10.0)
    nan = float("nan")
    shoot = M.MAVLink_command_long_message(1, 100, 2000, 0, 0, 0, 1, 0, nan, nan, nan)
    first_shot = sim.send(shoot)[1]
    second = sim.send(shoot)[1]  # no time for the camera to be ready again
    assert (first_shot.capture_result, second.capture_result) == (1, 0)
    assert second.image_index == 1 and second.file_url == ""
