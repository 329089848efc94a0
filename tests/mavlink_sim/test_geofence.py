"""Geofence and rally points: MAVSDK's geofence and mission_raw plugins store them on the
stub; the fence is enforced as PX4 does (GF_ACTION on breach, gotos beyond it not flown,
no arming outside it), RTL goes to the nearest rally point."""

from __future__ import annotations

import math

from mavsdk.asyncio.plugins.geofence import GeofenceAsync
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
from mavsdk.plugins.action import ActionError
from mavsdk.plugins.geofence import Circle, FenceType, GeofenceData, Point, Polygon
from mavsdk.plugins.mission_raw import MissionItem
from mavsdk.plugins.telemetry import FlightMode

from mavlink_sim import geo
from mavlink_sim.dialect import mavlink as M
from mavlink_sim.geofence import Circle as FenceCircle
from mavlink_sim.geofence import Geofence
from mavlink_sim.geofence import Polygon as FencePolygon
from mavlink_sim.mission import Mission
from mavlink_sim.mission_protocol import MissionProtocol
from mavlink_sim.runner import DEFAULT_HOME
from tests.mavlink_sim.support import GCS, Recorder, Sim, airborne, first, healthy

NAN = math.nan


def square(north: float, east: float, half_m: float) -> list[Point]:
    corners = [(-1, -1), (-1, 1), (1, 1), (1, -1)]
    lat, lon = DEFAULT_HOME.lat, DEFAULT_HOME.lon
    return [
        Point(*geo.offset(lat, lon, north + a * half_m, east + b * half_m)) for a, b in corners
    ]


def fence(half_m: float = 60.0) -> GeofenceData:
    keep_out = Circle(
        Point(*geo.offset(DEFAULT_HOME.lat, DEFAULT_HOME.lon, 30.0, -30.0)), 8.0,
        FenceType.EXCLUSION,
    )
    return GeofenceData([Polygon(square(0.0, 0.0, half_m), FenceType.INCLUSION)], [keep_out])


def rally_points(*points: tuple[float, float]) -> list[MissionItem]:
    """Rally items at (north, east) metres from home; MAVSDK wants seq 0..n-1."""
    items = []
    for seq, (north, east) in enumerate(points):
        lat, lon = geo.offset(DEFAULT_HOME.lat, DEFAULT_HOME.lon, north, east)
        items.append(MissionItem(
            seq, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_RALLY_POINT, 0, 1, 0, 0, 0,
            0, round(lat * 1e7), round(lon * 1e7), 10.0, M.MAV_MISSION_TYPE_RALLY,
        ))
    return items


async def test_geofence_and_rally_points_upload_download_and_clear(start_stub, mavsdk_to):
    stub = await start_stub()
    drone = await mavsdk_to(stub.port)
    geofence = GeofenceAsync(drone.system)
    await geofence.upload_geofence(fence())
    back = await geofence.download_geofence()
    assert [p.fence_type for p in back.polygons] == [FenceType.INCLUSION]
    assert len(back.polygons[0].points) == 4 and back.circles[0].radius == 8.0
    assert back.circles[0].fence_type == FenceType.EXCLUSION
    mission_raw = MissionRawAsync(drone.system)
    await mission_raw.upload_rally_points(rally_points((50.0, 0.0), (0.0, 50.0)))
    rally = await mission_raw.download_rallypoints()
    assert [(r.command, r.mission_type) for r in rally] == [(M.MAV_CMD_NAV_RALLY_POINT, 2)] * 2
    state = stub.state()
    assert (state["fence_items"], state["rally_points"]) == (5, 2)
    await geofence.clear_geofence()
    assert stub.state()["fence_items"] == 0


async def test_a_goto_beyond_the_fence_is_not_flown_and_a_breach_takes_gf_action(
    start_stub, mavsdk_to
):
    stub = await start_stub(speedup=20.0, params={"GF_ACTION": 3, "COM_FAIL_ACT_T": 0})
    drone = await mavsdk_to(stub.port)
    await airborne(drone)
    home = await first(drone.telemetry.subscribe_home())
    alt = home.absolute_altitude_m + 10.0
    await GeofenceAsync(drone.system).upload_geofence(fence(half_m=60.0))
    texts = Recorder(drone.telemetry.subscribe_status_text())
    beyond = geo.offset(home.latitude_deg, home.longitude_deg, 0.0, 90.0)
    await drone.action.goto_location(*beyond, alt, NAN)
    await texts.wait_for(lambda t: t.text.startswith("Reposition is outside geofence"))
    assert stub.state()["ground_speed_m_s"] < 0.5  # it holds where it was

    # A goto accepted before the fence existed flies into it: GF_ACTION 3 returns.
    await GeofenceAsync(drone.system).upload_geofence(fence(half_m=30.0))
    stub.fleet.autopilots[0].params.set("GF_ACTION", 0)
    across = geo.offset(home.latitude_deg, home.longitude_deg, 0.0, 50.0)
    await drone.action.goto_location(*across, alt, NAN)
    stub.fleet.autopilots[0].params.set("GF_ACTION", 3)
    await first(
        drone.telemetry.subscribe_flight_mode(), lambda m: m == FlightMode.RETURN_TO_LAUNCH
    )
    breach = await texts.wait_for(lambda t: t.text.startswith("Geofence breached"))
    await texts.stop()
    assert "outside the inclusion area" in breach.text
    state = stub.state()
    east = geo.north_east(home.latitude_deg, home.longitude_deg, state["lat"], state["lon"])[1]
    assert east < 31.0  # GF_PREDICT: caught at the braking point, before the line


async def test_arming_outside_the_fence_is_refused(start_stub, mavsdk_to):
    stub = await start_stub()
    drone = await mavsdk_to(stub.port)
    await healthy(drone)
    far_away = GeofenceData([Polygon(square(500.0, 500.0, 50.0), FenceType.INCLUSION)], [])
    await GeofenceAsync(drone.system).upload_geofence(far_away)
    texts = Recorder(drone.telemetry.subscribe_status_text())
    try:
        await drone.action.arm()
        raise AssertionError("armed outside the fence")
    except ActionError:
        pass
    await texts.wait_for(lambda t: "outside geofence" in t.text)
    await texts.stop()
    assert not stub.state()["armed"]


async def test_return_goes_to_the_nearest_rally_point(start_stub, mavsdk_to):
    stub = await start_stub(
        speedup=40.0, params={"RTL_RETURN_ALT": 15.0, "RTL_DESCEND_ALT": 10.0}
    )
    drone = await mavsdk_to(stub.port)
    await MissionRawAsync(drone.system).upload_rally_points(
        rally_points((60.0, 0.0), (-200.0, 0.0))
    )
    await airborne(drone)
    home = await first(drone.telemetry.subscribe_home())
    target = geo.offset(home.latitude_deg, home.longitude_deg, 45.0, 0.0)
    await drone.action.goto_location(*target, home.absolute_altitude_m + 10.0, NAN)
    await first(
        drone.telemetry.subscribe_position(),
        lambda p: geo.distance_m(p.latitude_deg, p.longitude_deg, *target) < 1.0,
    )
    await drone.action.return_to_launch()
    await first(drone.telemetry.subscribe_armed(), lambda armed: not armed, timeout_s=40)
    landed = await first(drone.telemetry.subscribe_position())
    rally = geo.offset(DEFAULT_HOME.lat, DEFAULT_HOME.lon, 60.0, 0.0)
    assert geo.distance_m(landed.latitude_deg, landed.longitude_deg, *rally) < 2.5


# --- the sans-IO fence --------------------------------------------------------------------


def test_inside_means_in_an_inclusion_and_out_of_every_exclusion_and_within_the_limits():
    lat, lon = DEFAULT_HOME.lat, DEFAULT_HOME.lon
    corners = ((-50, -50), (-50, 50), (50, 50), (50, -50))
    ring = tuple(geo.offset(lat, lon, n, e) for n, e in corners)
    keep_out = FenceCircle(False, *geo.offset(lat, lon, 20, 0), 5.0)
    fence_ = Geofence((FencePolygon(True, ring), keep_out))

    def breach(n: float, e: float, alt: float = 10.0, hor: float = 0.0, ver: float = 0.0):
        return fence_.breach(
            *geo.offset(lat, lon, n, e), alt, home=(lat, lon), max_hor_m=hor, max_ver_m=ver
        )

    assert breach(0, 0) is None
    assert breach(0, 60) == "outside the inclusion area"
    assert breach(20, 2) == "inside an exclusion area"
    assert breach(30, 30, hor=40.0) == "more than 40 m from home"
    assert breach(0, 0, alt=130.0, ver=120.0) == "more than 120 m above home"


def test_a_fence_polygon_whose_vertices_disagree_is_refused_and_the_old_fence_kept():
    proto = MissionProtocol(sysid=1)

    def vertex(seq: int, count: int, n: float, e: float):
        lat, lon = geo.offset(DEFAULT_HOME.lat, DEFAULT_HOME.lon, n, e)
        return M.MAVLink_mission_item_int_message(
            1, 1, seq, M.MAV_FRAME_GLOBAL_INT, M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
            0, 0, count, 0, 0, 0, round(lat * 1e7), round(lon * 1e7), 0, 1,
        )

    proto.handle(M.MAVLink_mission_count_message(1, 1, 4, 1), GCS, 0.0)
    out = []
    for seq, (count, n, e) in enumerate([(4, 0, 0), (4, 0, 9), (3, 9, 9), (4, 9, 0)]):
        out += proto.handle(vertex(seq, count, n, e), GCS, 0.0)
    acks = [m for m in out if getattr(m, "get_type", lambda: "")() == "MISSION_ACK"]
    assert [a.type for a in acks] == [M.MAV_MISSION_ERROR]
    assert proto.plans[M.MAV_MISSION_TYPE_FENCE] == Mission()
    out = proto.handle(M.MAVLink_mission_count_message(1, 1, 1, 1), GCS, 0.0)
    out = proto.handle(vertex(0, 2, 0, 0), GCS, 0.0)  # fewer than 3 vertices: PX4's ERROR
    assert [m.type for m in out if hasattr(m, "type")] == [M.MAV_MISSION_ERROR]


def test_a_mission_with_a_waypoint_beyond_the_fence_is_refused_at_start():
    sim = Sim(speedup=10.0)
    ap = sim.ap
    home = ap.vehicle.home
    corners = ((-30, -30), (-30, 30), (30, 30), (30, -30))
    ring = tuple(geo.offset(home.lat, home.lon, n, e) for n, e in corners)
    ap.commander.geofence = Geofence((FencePolygon(True, ring),))
    lat, lon = geo.offset(home.lat, home.lon, 50.0, 0.0)
    sim.send(M.MAVLink_mission_count_message(1, 1, 1, 0))
    sim.send(M.MAVLink_mission_item_int_message(
        1, 1, 0, 6, M.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 2, 0, NAN,
        round(lat * 1e7), round(lon * 1e7), 10.0, 0,
    ))
    start = M.MAVLink_command_long_message(1, 1, M.MAV_CMD_MISSION_START, 0, 0, 0, *[NAN] * 5)
    out = sim.send(start)
    assert [m.result for m in out if m.get_type() == "COMMAND_ACK"] == [
        M.MAV_RESULT_TEMPORARILY_REJECTED
    ]
    texts = [m.text for m in out if m.get_type() == "STATUSTEXT"]
    assert texts == ["Geofence violation for waypoint 1\t"]
    ap.params.set("GF_ACTION", 0)  # no fence action: PX4 does not check the mission
    assert sim.command(M.MAV_CMD_MISSION_START, 0, 0) == M.MAV_RESULT_ACCEPTED
