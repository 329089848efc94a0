"""MAVSDK's Mission plugin against the stub: upload, download, fly, progress, clear."""

from __future__ import annotations

import math

from mavsdk.plugins.mission import MissionItem, MissionPlan
from mavsdk.plugins.telemetry import FlightMode

from mavlink_sim import geo
from tests.mavlink_sim.support import Recorder, first, healthy

NAN = math.nan


def ten_items(lat: float, lon: float) -> list[MissionItem]:
    """A lawnmower over two panel rows; some items change speed, one takes a photo."""
    items = []
    for k in range(10):
        north, east = (0.0 if k % 4 in (0, 3) else 40.0), 12.0 * (k // 2)
        ilat, ilon = geo.offset(lat, lon, north + 10.0, east)
        items.append(
            MissionItem(
                ilat,
                ilon,
                15.0 + (k % 3),
                8.0 if k % 3 == 0 else NAN,
                k % 2 == 1,
                NAN,
                NAN,
                MissionItem.CameraAction.TAKE_PHOTO if k == 4 else MissionItem.CameraAction.NONE,
                1.0 if k == 7 else NAN,
                NAN,
                1.5,
                NAN,
                NAN,
                MissionItem.VehicleAction.NONE,
            )
        )
    return items


def same(a: float, b: float, tol: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or abs(a - b) <= tol


async def test_ten_item_mission_downloads_identical_to_what_was_uploaded(start_stub, mavsdk_to):
    stub = await start_stub()
    drone = await mavsdk_to(stub.port)
    await healthy(drone)
    home = await first(drone.telemetry.subscribe_home())
    items = ten_items(home.latitude_deg, home.longitude_deg)
    await drone.mission.upload_mission(MissionPlan(items))
    plan = await drone.mission.download_mission()
    assert len(plan.mission_items) == 10
    for sent, got in zip(items, plan.mission_items, strict=True):
        assert same(sent.latitude_deg, got.latitude_deg, 1e-7)  # 1e-7 deg: the wire's unit
        assert same(sent.longitude_deg, got.longitude_deg, 1e-7)
        assert same(sent.relative_altitude_m, got.relative_altitude_m, 1e-4)
        assert same(sent.speed_m_s, got.speed_m_s, 1e-4)
        assert sent.is_fly_through == got.is_fly_through
        assert sent.camera_action == got.camera_action
        assert same(sent.loiter_time_s, got.loiter_time_s, 1e-4)
        assert same(sent.acceptance_radius_m, got.acceptance_radius_m, 1e-4)


async def test_ten_item_mission_flies_every_item_and_progress_reaches_10_of_10(
    start_stub, mavsdk_to
):
    stub = await start_stub(speedup=25.0)
    drone = await mavsdk_to(stub.port)
    await healthy(drone)
    home = await first(drone.telemetry.subscribe_home())
    items = ten_items(home.latitude_deg, home.longitude_deg)
    await drone.mission.upload_mission(MissionPlan(items))
    track = Recorder(drone.telemetry.subscribe_position())
    progress = Recorder(drone.mission.subscribe_mission_progress())
    await drone.action.arm()
    await drone.mission.start_mission()  # from the ground: PX4 takes off into the mission
    assert await first(drone.telemetry.subscribe_flight_mode(), lambda m: m == FlightMode.MISSION)
    await progress.wait_for(lambda p: p.current == 10, timeout_s=60)
    assert await drone.mission.is_mission_finished()
    await track.stop()
    await progress.stop()
    currents = [p.current for p in progress.values]
    assert currents == sorted(currents) and currents[-1] == 10
    assert all(p.total == 10 for p in progress.values)
    for k, item in enumerate(items):
        closest = min(
            geo.distance_m(p.latitude_deg, p.longitude_deg, item.latitude_deg, item.longitude_deg)
            for p in track.values
        )
        assert closest < 2.5, f"item {k} missed by {closest:.1f} m"
        alt_there = min(
            track.values,
            key=lambda p: geo.distance_m(
                p.latitude_deg, p.longitude_deg, item.latitude_deg, item.longitude_deg
            ),
        ).relative_altitude_m
        assert abs(alt_there - item.relative_altitude_m) < 1.0
    assert stub.state()["images_captured"] == 1  # the TAKE_PHOTO item
    assert stub.state()["bad_frames"] == 0  # everything MAVSDK sent decoded cleanly


async def test_clear_mission_leaves_an_empty_plan(start_stub, mavsdk_to):
    stub = await start_stub()
    drone = await mavsdk_to(stub.port)
    await healthy(drone)
    home = await first(drone.telemetry.subscribe_home())
    await drone.mission.upload_mission(
        MissionPlan(ten_items(home.latitude_deg, home.longitude_deg))
    )
    assert stub.state()["mission"]["count"] > 10  # speeds and the photo are items of their own
    await drone.mission.clear_mission()
    assert (await drone.mission.download_mission()).mission_items == []
    assert stub.state()["mission"]["count"] == 0


async def test_set_current_mission_item_skips_ahead(start_stub, mavsdk_to):
    stub = await start_stub()
    drone = await mavsdk_to(stub.port)
    await healthy(drone)
    home = await first(drone.telemetry.subscribe_home())
    items = ten_items(home.latitude_deg, home.longitude_deg)
    await drone.mission.upload_mission(MissionPlan(items))
    await drone.mission.set_current_mission_item(6)
    progress = await first(drone.mission.subscribe_mission_progress(), lambda p: p.current == 6)
    assert progress.total == 10
