"""QGroundControl plans: frames honoured, every item that is not flown as written noted with
the reason, Survey and Corridor Scan items as the coverage plan, geofence and rally points.

The fixtures are written by hand after QGC's plan format and its PX4 test plan
(`test/plans/PX4SITL-PX4-MultiRotor.plan`: home at 488 m AMSL, relative and AMSL waypoints,
terrain-mode items with a null altitude, a speed change, an ROI, a loiter, take-off, land)."""

from __future__ import annotations

import json
from typing import Any

import msgspec
import pytest

from ground.plan_file import PlanError, parse_plan_contents
from ground.plan_qgc import read_qgc_plan

HOME = [47.397, 8.5455, 488.0]
CAMERA = {"CameraName": "Sony RX100", "SensorWidth": 13.2, "SensorHeight": 8.8,
          "ImageWidth": 5472, "ImageHeight": 3648, "FocalLength": 10.4, "Landscape": True,
          "DistanceMode": 1, "DistanceToSurface": 40, "AdjustedFootprintSide": 20,
          "AdjustedFootprintFrontal": 8, "FrontalOverlap": 70, "SideOverlap": 60, "version": 2}


def simple(command: int, jump: int, frame: int, *at: float | None, p1: float = 0
           ) -> dict[str, Any]:
    """A SimpleItem at `at` = (lat, lon, alt)."""
    return {"type": "SimpleItem", "command": command, "doJumpId": jump, "frame": frame,
            "autoContinue": True, "params": [p1, 0, 0, None, *at]}


def plan(*items: dict[str, Any], fence: dict[str, Any] | None = None,
         rally: list[list[float]] | None = None) -> dict[str, Any]:
    return {"fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
            "geoFence": fence or {"circles": [], "polygons": [], "version": 2},
            "rallyPoints": {"points": rally or [], "version": 2},
            "mission": {"version": 2, "firmwareType": 12, "vehicleType": 2, "cruiseSpeed": 15,
                        "hoverSpeed": 5, "plannedHomePosition": HOME, "items": list(items)}}


def px4_test_plan() -> dict[str, Any]:
    return plan(simple(22, 1, 3, 47.3997, 8.5455, 30),
                simple(16, 2, 3, 47.3990, 8.5460, 60),
                {"type": "SimpleItem", "command": 178, "doJumpId": 3, "frame": 2,
                 "params": [1, 10, -1, 0, 0, 0, 0]},
                simple(16, 4, 0, 47.3980, 8.5470, 638.0),
                simple(195, 5, 3, 47.3975, 8.5470, 0),
                simple(16, 6, 0, 47.3975, 8.5470, None),
                simple(19, 7, 3, 47.3975, 8.5455, 100, p1=30),
                simple(16, 8, 0, 47.3975, 8.5440, 528.0),
                simple(16, 9, 3, 47.3990, 8.5440, 70),
                simple(21, 10, 3, 47.3997, 8.5455, 0))


def notes(contents: Any) -> dict[str, tuple[str, str]]:
    return {n.where: (n.action, n.why) for n in contents.notes}


def test_px4_test_plan_frames_are_honoured_and_every_other_item_is_noted() -> None:
    contents = read_qgc_plan(px4_test_plan())
    got = [(t.id, t.alt_m, t.speed_m_s) for t in contents.targets]
    assert got[0][2] is msgspec.UNSET
    assert [(i, a) for i, a, _ in got] == [("wp2", 60.0), ("wp8", 40.0), ("wp9", 70.0)]
    assert [s for _, _, s in got[1:]] == [10.0, 10.0]
    said = notes(contents)
    assert said["mission item 3 (wp4)"] == (
        "refused", "638 m AMSL is 150.0 m above home, over the 120 m ceiling")
    assert said["mission item 5 (wp6)"][0] == "refused"
    assert "terrain following is not supported" in said["mission item 5 (wp6)"][1]
    assert said["mission item 6"] == ("refused", "loiter (time) (command 19) is not flown by "
                                      "the fleet; make it a waypoint")
    assert said["mission item 0"][0] == said["mission item 4"][0] == "ignored"
    assert said["mission item 9"][0] == "ignored"
    assert contents.home is not None and contents.home.alt_m == 488.0


def test_terrain_frame_and_amsl_without_a_home_are_refused_not_guessed() -> None:
    doc = plan(simple(16, 1, 10, 47.39, 8.54, 50), simple(16, 2, 0, 47.39, 8.54, 520))
    del doc["mission"]["plannedHomePosition"]
    said = notes(read_qgc_plan(doc))
    assert "frame 10 (above terrain)" in said["mission item 0 (wp1)"][1]
    assert "no plannedHomePosition altitude" in said["mission item 1 (wp2)"][1]


def survey(angle: float = 90.0, **calc: Any) -> dict[str, Any]:
    d = 0.0006  # ~67 m north-south, ~45 m east-west
    corners = [[47.3970, 8.5460], [47.3970 + d, 8.5460], [47.3970 + d, 8.5460 + d],
               [47.3970, 8.5460 + d]]
    return {"type": "ComplexItem", "complexItemType": "survey", "version": 5, "angle": angle,
            "entryLocation": 0, "flyAlternateTransects": False, "polygon": corners,
            "TransectStyleComplexItem": {"CameraCalc": {**CAMERA, **calc}, "Items": [],
                                         "TurnAroundDistance": 10, "version": 2}}


def test_a_survey_becomes_the_coverage_plan_with_its_camera_spacing_and_angle() -> None:
    contents = read_qgc_plan(plan(simple(22, 1, 3, 47.397, 8.5455, 30), survey(),
                                  simple(16, 9, 3, 47.3990, 8.5440, 30)))
    coverage = contents.coverage
    assert coverage is not None and contents.targets == ()
    assert coverage.altitude_m == pytest.approx(40.0)
    assert coverage.line_spacing_m == pytest.approx(20.0)
    assert coverage.capture_spacing_m == pytest.approx(8.0)
    assert coverage.camera.focal_mm == 10.4 and coverage.camera.width_px == 5472
    assert coverage.speed_m_s <= 5.0
    assert {round(p.heading_deg) % 180 for p in coverage.passes} == {90}
    assert len(coverage.passes) >= 2
    said = notes(contents)
    assert said["mission item 1 (survey)"][0] == "planned"
    assert said["waypoint wp9"][0] == "ignored"


def test_an_amsl_survey_is_referred_to_home_and_a_manual_camera_is_refused() -> None:
    amsl = read_qgc_plan(plan(survey(DistanceMode=2, DistanceToSurface=528.0)))
    assert amsl.coverage is not None and amsl.coverage.altitude_m == pytest.approx(40.0)
    manual = read_qgc_plan(plan(survey(CameraName="Manual (no camera specs)")))
    assert manual.coverage is None
    assert "gives no sensor" in notes(manual)["mission item 0 (survey)"][1]
    terrain = read_qgc_plan(plan(survey(DistanceMode=3)))
    assert "follows the terrain" in notes(terrain)["mission item 0 (survey)"][1]
    tight = read_qgc_plan(plan(survey(AdjustedFootprintSide=100)))
    assert "side overlap" in notes(tight)["mission item 0 (survey)"][1]


def test_a_corridor_scan_is_flown_along_each_segment() -> None:
    corridor = {"type": "ComplexItem", "complexItemType": "CorridorScan", "version": 3,
                "CorridorWidth": 30, "EntryPoint": 0,
                "polyline": [[47.3970, 8.5460], [47.3990, 8.5460], [47.3990, 8.5490]],
                "TransectStyleComplexItem": {"CameraCalc": CAMERA, "Items": [], "version": 2}}
    coverage = read_qgc_plan(plan(corridor)).coverage
    assert coverage is not None
    headings = {round(p.heading_deg) % 180 for p in coverage.passes}
    assert headings == {0, 90}


def test_geofence_and_rally_points_are_the_missions_safety_volumes() -> None:
    fence = {"version": 2, "polygons": [{"inclusion": True, "version": 1, "polygon": [
        [47.396, 8.544], [47.400, 8.544], [47.400, 8.550], [47.396, 8.550]]}],
        "circles": [{"inclusion": False, "version": 1,
                     "circle": {"center": [47.398, 8.547], "radius": 8}}]}
    contents = read_qgc_plan(plan(simple(16, 1, 3, 47.3975, 8.5455, 30), fence=fence,
                                  rally=[[47.3972, 8.5458, 25], [47.3973, 8.5459, 500]]))
    volumes = contents.safety
    assert [p.inclusion for p in volumes.polygons] == [True]
    assert volumes.circles[0].radius_m == 8 and not volumes.circles[0].inclusion
    assert [r.alt_m for r in volumes.rally] == [25]
    assert "over the 120 m ceiling" in notes(contents)["rally point 1"][1]


@pytest.mark.parametrize(("change", "message"), [
    (lambda d: d["mission"]["items"].append({"type": "SimpleItem", "command": 16,
                                             "params": [0, 0]}), "mission item 1: params"),
    (lambda d: d["mission"]["items"].append(simple(16, 3, 3, 95.0, 8.5, 30)),
     r"mission item 1 \(wp3\): lat 95.0 outside"),
    (lambda d: d["geoFence"]["polygons"].append({"polygon": [[47, 8]]}),
     "geoFence polygon 0: needs a polygon"),
    (lambda d: d["mission"].update(plannedHomePosition="here"), "plannedHomePosition must"),
])
def test_malformed_items_are_one_line_errors_naming_the_item(change: Any, message: str) -> None:
    doc = plan(simple(16, 1, 3, 47.3975, 8.5455, 30))
    change(doc)
    with pytest.raises(PlanError, match=message):
        parse_plan_contents(json.dumps(doc), ".plan")


def test_a_plan_with_nothing_flyable_says_so() -> None:
    with pytest.raises(PlanError, match="no NAV_WAYPOINT, Survey or Corridor Scan"):
        read_qgc_plan(plan(simple(22, 1, 3, 47.39, 8.54, 30)))


def test_the_fixed_wing_test_plans_items_are_refused_or_noted_one_by_one() -> None:
    doc = plan(simple(16, 1, 3, 47.4104, 8.5654, 100),
               simple(18, 2, 0, 47.3700, 8.5853, None, p1=2),  # loiter turns, terrain mode
               simple(16, 3, 10, 47.3700, 8.5455, 100),  # terrain frame
               simple(31, 4, 3, 47.3700, 8.5056, 80))  # loiter to altitude
    doc["mission"]["vehicleType"] = 1
    contents = read_qgc_plan(doc)
    assert [t.id for t in contents.targets] == ["wp1"]
    said = notes(contents)
    assert said["mission"][0] == "ignored" and "vehicle type 1" in said["mission"][1]
    assert said["mission item 1"][1].startswith("loiter (turns) (command 18)")
    assert said["mission item 2 (wp3)"][1].startswith("frame 10 (above terrain)")
    assert said["mission item 3"][1].startswith("loiter to altitude (command 31)")
