"""QGroundControl `.plan` files: the mission's items with their `frame` honoured, the Survey
and Corridor Scan items as the mission's coverage plan (`ground.plan_survey`), `geoFence`
polygons and circles and `rallyPoints`.

Item by item (`mission item <k>` in every note):
* NAV_WAYPOINT (16): one waypoint `wp<doJumpId>`. Frame 3/6 (relative) is metres above home;
  frame 0/5 (AMSL) becomes metres above home by `plannedHomePosition`'s altitude; a terrain
  frame (10/11) or a null altitude (QGC's "calculated above terrain") is refused, as is an
  altitude at or below home or over the ceiling.
* DO_CHANGE_SPEED (178): the ground speed of the waypoints after it (`Target.speed_m_s`).
* take-off, land, return, region of interest, camera, gimbal and delay commands, DO_JUMP:
  ignored (the fleet takes off, captures, aims and returns its own way; each item is flown
  once).
* loiters and every other command: refused, naming the command.
With a Survey or Corridor Scan in the plan its passes are the work; simple waypoints are then
transit and ignored. Malformed items raise PlanError; nothing is returned partially.
"""

from __future__ import annotations

from typing import Any

from agent.kb.facts import MAX_SPEED_M_S, Target
from agent.kb.safety import FenceCircle, FencePolygon, RallyPoint, SafetyVolumes
from bounded import clip
from ground.plan_contents import Home, ItemNote, NoteAction, PlanContents
from ground.plan_survey import SurveyItems
from ground.plan_values import PlanError, altitude_problem, count, ident, lat_lon, number

MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_DO_CHANGE_SPEED = 178
FRAMES_RELATIVE = (3, 6)
FRAMES_AMSL = (0, 5)
FRAMES_TERRAIN = (10, 11)
IGNORED_COMMANDS = {
    20: "return to launch: the fleet returns each drone to its own launch point",
    21: "land: the fleet lands each drone where it took off",
    22: "take-off: the fleet takes off on its own",
    93: "delay: the fleet does not wait between items", 112: "delay: the fleet does not wait",
    177: "jump: each item is flown once",
    195: "region of interest: the camera looks where the mission's heading and gimbal say",
    197: "region of interest: the camera looks where the mission's heading and gimbal say",
    201: "region of interest: the camera looks where the mission's heading and gimbal say",
    203: "camera: the fleet captures at every work item",
    206: "camera trigger: the fleet captures at every work item",
    2000: "camera: the fleet captures at every work item",
    2001: "camera: the fleet captures at every work item",
    205: "gimbal: the fleet holds the gimbal at its configured pitch",
    1000: "gimbal: the fleet holds the gimbal at its configured pitch",
    530: "camera mode: the fleet sets its camera itself",
}
REFUSED_COMMANDS = {
    17: "loiter (unlimited)", 18: "loiter (turns)", 19: "loiter (time)",
    31: "loiter to altitude", 84: "VTOL take-off", 85: "VTOL land", 3000: "VTOL transition",
}
MULTIROTOR_TYPES = (2, 13, 14, 15)
"""MAV_TYPE quad, hexa, octo and tricopter: what the fleet flies."""


def _items(doc: dict[str, Any]) -> tuple[dict[str, Any], list[Any]]:
    mission = doc.get("mission")
    items = mission.get("items") if isinstance(mission, dict) else None
    if not isinstance(mission, dict) or not isinstance(items, list):
        raise PlanError("QGroundControl plan has no mission.items list")
    return mission, items


def _home(mission: dict[str, Any]) -> Home | None:
    home = mission.get("plannedHomePosition")
    if home is None:
        return None
    if not isinstance(home, list) or len(home) != 3:
        raise PlanError("plannedHomePosition must be [lat, lon, alt AMSL]")
    lat, lon = lat_lon(home[0], home[1], "plannedHomePosition")
    alt = None if home[2] is None else number(home[2], "alt", "plannedHomePosition")
    return Home(lat, lon, alt)


class _Reader:
    """One QGC plan's contents, item by item."""

    def __init__(self, home: Home | None, hover_speed: float | None) -> None:
        self.home = home
        self.targets: list[Target] = []
        self.notes: list[ItemNote] = []
        self.speed: float | None = None
        self.surveys = SurveyItems(home, hover_speed)

    def note(self, where: str, action: NoteAction, why: str) -> None:
        self.notes.append(ItemNote(where, action, why))

    def above_home(self, frame: Any, alt: Any, where: str) -> tuple[float | None, str]:
        """(metres above home, why it cannot be flown or '')."""
        if frame in FRAMES_TERRAIN:
            return None, f"frame {frame} (above terrain): terrain following is not supported"
        if alt is None:
            return None, ("no altitude (QGC's 'calculated above terrain' mode): terrain "
                          "following is not supported")
        value = number(alt, "altitude", where)
        if frame in FRAMES_RELATIVE:
            return value, altitude_problem(value)
        if frame in FRAMES_AMSL:
            if self.home is None or self.home.alt_m is None:
                return None, (f"altitude {value:g} m AMSL (frame {frame}) and the plan has no "
                              "plannedHomePosition altitude to refer it to")
            above = value - self.home.alt_m
            problem = altitude_problem(above)
            return above, f"{value:g} m AMSL is {problem}" if problem else ""
        return None, f"frame {clip(frame)} is not a global relative or AMSL frame"

    def simple(self, index: int, item: dict[str, Any]) -> None:
        where = f"mission item {index}"
        command = item.get("command")
        params = item.get("params")
        if isinstance(command, bool) or not isinstance(command, int):
            raise PlanError(f"{where}: command {clip(command)} is not a MAVLink command number")
        if not isinstance(params, list) or len(params) != 7:
            raise PlanError(f"{where}: params must be a list of 7 values")
        if command == MAV_CMD_DO_CHANGE_SPEED:
            self.speed_change(where, params)
        elif command == MAV_CMD_NAV_WAYPOINT:
            self.waypoint(index, where, item, params)
        elif command in IGNORED_COMMANDS:
            self.note(where, "ignored", IGNORED_COMMANDS[command])
        elif command in REFUSED_COMMANDS:
            self.note(where, "refused", f"{REFUSED_COMMANDS[command]} (command {command}) "
                      "is not flown by the fleet; make it a waypoint")
        else:
            self.note(where, "refused", f"command {command} is not supported")

    def speed_change(self, where: str, params: list[Any]) -> None:
        speed = number(params[1], "speed", where)
        if speed == -1:  # QGC/PX4: -1 is "no change"
            return
        if not 0 < speed <= MAX_SPEED_M_S:
            self.note(where, "refused", f"speed {speed:g} m/s outside (0, {MAX_SPEED_M_S:g}]")
            return
        self.speed = speed
        self.note(where, "planned", f"the waypoints after it are flown at {speed:g} m/s")

    def waypoint(self, index: int, where: str, item: dict[str, Any], params: list[Any]) -> None:
        jump = item.get("doJumpId", index + 1)
        if isinstance(jump, bool) or not isinstance(jump, int | str):
            raise PlanError(f"{where}: doJumpId {clip(jump)} is not a number or name")
        wid = ident(f"wp{jump}", where, "waypoint id wp<doJumpId>")
        where = f"{where} ({wid})"
        lat, lon = lat_lon(params[4], params[5], where)
        alt, problem = self.above_home(item.get("frame", FRAMES_RELATIVE[0]), params[6], where)
        if problem:
            self.note(where, "refused", problem)
            return
        if self.speed is None:
            self.targets.append(Target(wid, lat, lon, alt))
        else:
            self.targets.append(Target(wid, lat, lon, alt, speed_m_s=self.speed))
        count(self.targets, where)


def _fence(doc: dict[str, Any]) -> tuple[list[FencePolygon], list[FenceCircle]]:
    fence = doc.get("geoFence") or {}
    if not isinstance(fence, dict):
        raise PlanError("geoFence must be an object")
    polygons, circles = [], []
    for k, entry in enumerate(fence.get("polygons") or []):
        where = f"geoFence polygon {k}"
        ring = entry.get("polygon") if isinstance(entry, dict) else None
        if not isinstance(ring, list) or len(ring) < 3:
            raise PlanError(f"{where}: needs a polygon of at least 3 [lat, lon] corners")
        inclusion = entry.get("inclusion", True)
        if not isinstance(inclusion, bool):
            raise PlanError(f"{where}: inclusion {clip(inclusion)} is not true or false")
        corners = []
        for c, corner in enumerate(ring):
            if not isinstance(corner, list) or len(corner) < 2:
                raise PlanError(f"{where} corner {c}: not [lat, lon]")
            corners.append(lat_lon(corner[0], corner[1], f"{where} corner {c}"))
        polygons.append(FencePolygon(inclusion, tuple(corners)))
    for k, entry in enumerate(fence.get("circles") or []):
        where = f"geoFence circle {k}"
        circle = entry.get("circle") if isinstance(entry, dict) else None
        centre = circle.get("center") if isinstance(circle, dict) else None
        if not isinstance(circle, dict) or not isinstance(centre, list) or len(centre) < 2:
            raise PlanError(f"{where}: needs circle.center [lat, lon] and circle.radius")
        inclusion = entry.get("inclusion", True)
        if not isinstance(inclusion, bool):
            raise PlanError(f"{where}: inclusion {clip(inclusion)} is not true or false")
        lat, lon = lat_lon(centre[0], centre[1], where)
        radius = number(circle.get("radius"), "radius", where)
        if radius <= 0:
            raise PlanError(f"{where}: radius {radius:g} must be positive")
        circles.append(FenceCircle(inclusion, lat, lon, radius))
    return polygons, circles


def _rally(doc: dict[str, Any], notes: list[ItemNote]) -> list[RallyPoint]:
    rally = doc.get("rallyPoints") or {}
    points = rally.get("points") if isinstance(rally, dict) else None
    if points is None:
        return []
    if not isinstance(points, list):
        raise PlanError("rallyPoints.points must be a list of [lat, lon, alt]")
    out = []
    for k, point in enumerate(points):
        where = f"rally point {k}"
        if not isinstance(point, list) or len(point) != 3:
            raise PlanError(f"{where}: not [lat, lon, alt above home]")
        lat, lon = lat_lon(point[0], point[1], where)
        alt = number(point[2], "alt", where)
        problem = altitude_problem(alt)
        if problem:
            notes.append(ItemNote(where, "refused", problem))
        else:
            out.append(RallyPoint(lat, lon, alt))
    return out


def read_qgc_plan(doc: dict[str, Any]) -> PlanContents:
    """The contents of a decoded QGC plan (see the module docstring)."""
    mission, items = _items(doc)
    home = _home(mission)
    hover = mission.get("hoverSpeed")
    reader = _Reader(home, None if hover is None else number(hover, "hoverSpeed", "mission"))
    vehicle = mission.get("vehicleType")
    if vehicle is not None and vehicle not in MULTIROTOR_TYPES:
        reader.note("mission", "ignored", f"planned for vehicle type {clip(vehicle)}; the fleet "
                    "flies multicopters: positions and altitudes are taken, the rest is not")
    for index, item in enumerate(items):
        if not isinstance(item, dict):
            raise PlanError(f"mission item {index}: not an object")
        if item.get("type") == "ComplexItem":
            reader.surveys.add(index, item, reader.speed, reader.notes)
        else:
            reader.simple(index, item)
    polygons, circles = _fence(doc)
    rally = _rally(doc, reader.notes)
    volumes = SafetyVolumes(tuple(polygons), tuple(circles), tuple(rally))
    try:
        volumes.check()
    except ValueError as exc:
        raise PlanError(str(exc)) from None
    coverage = reader.surveys.plan()
    targets = reader.targets
    if coverage is not None and targets:
        reader.notes.extend(ItemNote(f"waypoint {t.id}", "ignored", "transit: the plan's "
                                     "survey passes are its work") for t in targets)
        targets = []
    contents = PlanContents(tuple(targets), volumes, home, tuple(reader.notes), coverage)
    if not contents.has_work and not contents.refused:
        raise PlanError("no NAV_WAYPOINT, Survey or Corridor Scan items in the plan")
    return contents
