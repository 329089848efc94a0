"""The autopilot's safety side over MAVSDK 4: parameters read by name (param plugin), the
geofence uploaded, read back and cleared (geofence plugin) and rally points uploaded
(mission_raw; cleared with MISSION_CLEAR_ALL through mavlink_direct, since MAVSDK uploads
no empty list). `agent.autopilot.Autopilot` owns one and answers `agent.preflight.SafetyLink`
through it.

A parameter whose MAVLink type is not the one expected is read again as the other type (PX4
releases have changed a few); one the autopilot does not have reads as None. Upload failures
raise AutopilotError with MAVSDK's result.
"""

from __future__ import annotations

import asyncio
import json
from collections.abc import Mapping
from typing import Any

from mavsdk.asyncio.plugins.geofence import GeofenceAsync
from mavsdk.asyncio.plugins.mavlink_direct import MavlinkDirectAsync
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
from mavsdk.asyncio.plugins.param import ParamAsync
from mavsdk.plugins.geofence import Circle, FenceType, GeofenceData, GeofenceError, Point, Polygon
from mavsdk.plugins.mavlink_direct import MavlinkDirectError, MavlinkMessage
from mavsdk.plugins.mission_raw import MissionItem, MissionRawError
from mavsdk.plugins.param import ParamError, ParamResult

from agent.failsafe_rules import INT32
from agent.kb.safety import SafetyVolumes
from agent.vehicle import AutopilotError

MAV_FRAME_GLOBAL_RELATIVE_ALT_INT = 6
MAV_CMD_NAV_RALLY_POINT = 5100
MAV_MISSION_TYPE_RALLY = 2
AUTOPILOT_COMPID = 1
DEGREES_E7 = 1e7
CLEAR_ATTEMPTS = 3
CLEAR_RETRY_S = 0.5


def _fence(volumes: SafetyVolumes) -> GeofenceData:
    def kind(inclusion: bool) -> FenceType:
        return FenceType.INCLUSION if inclusion else FenceType.EXCLUSION

    polygons = [Polygon([Point(lat, lon) for lat, lon in p.vertices], kind(p.inclusion))
                for p in volumes.polygons]
    circles = [Circle(Point(c.lat, c.lon), c.radius_m, kind(c.inclusion))
               for c in volumes.circles]
    return GeofenceData(polygons, circles)


def _rally_items(volumes: SafetyVolumes) -> list[MissionItem]:
    return [MissionItem(seq, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, MAV_CMD_NAV_RALLY_POINT, 0, 1,
                        0.0, 0.0, 0.0, 0.0, round(r.lat * DEGREES_E7), round(r.lon * DEGREES_E7),
                        r.alt_m, MAV_MISSION_TYPE_RALLY)
            for seq, r in enumerate(volumes.rally)]


class VehicleSafety:
    """Parameters, geofence and rally points of one connected system."""

    def __init__(self, system: Any, *, sysid: int, compid: int) -> None:
        self._system = system
        self._sender = (sysid, compid)
        self._param = ParamAsync(system)
        self._geofence = GeofenceAsync(system)
        self._mission_raw = MissionRawAsync(system)
        self._direct = MavlinkDirectAsync(system)

    def plugins(self) -> list[Any]:
        """The plugins, for the owner to destroy before the MAVSDK instance."""
        return [self._param, self._geofence, self._mission_raw, self._direct]

    async def read_parameters(self, types: Mapping[str, str]) -> dict[str, float | None]:
        """Each named parameter's value (None: the autopilot has no such parameter)."""
        return {name: await self._read(name, kind == INT32) for name, kind in types.items()}

    async def _read(self, name: str, as_int: bool) -> float | None:
        for integer in (as_int, not as_int):
            try:
                if integer:
                    return float(await self._param.get_param_int(name))
                return float(await self._param.get_param_float(name))
            except ParamError as exc:
                if exc.result == ParamResult.WRONG_TYPE:
                    continue
                if exc.result == ParamResult.DOES_NOT_EXIST:
                    return None
                raise AutopilotError(f"reading {name}: {exc.result.name}") from None
        return None

    async def upload_fence(self, volumes: SafetyVolumes) -> None:
        """Replace the vehicle's geofence with the volumes' (cleared when they have none)."""
        try:
            if volumes.has_fence:
                await self._geofence.upload_geofence(_fence(volumes))
            else:
                await self._geofence.clear_geofence()
        except GeofenceError as exc:
            raise AutopilotError(f"geofence upload: {exc.result.name}") from None

    async def upload_rally(self, volumes: SafetyVolumes) -> None:
        """Replace the vehicle's rally points with the volumes' (cleared when none)."""
        try:
            if volumes.rally:
                await self._mission_raw.upload_rally_points(_rally_items(volumes))
                return
            target = await self._system.get_system_id()
            fields = {"target_system": target, "target_component": AUTOPILOT_COMPID,
                      "mission_type": MAV_MISSION_TYPE_RALLY}
            for _attempt in range(CLEAR_ATTEMPTS):  # MISSION_CLEAR_ALL is not acknowledged
                await self._direct.send_message(MavlinkMessage(
                    "MISSION_CLEAR_ALL", *self._sender, target, AUTOPILOT_COMPID,
                    json.dumps(fields)))
                left = await self._mission_raw.download_rallypoints()
                if not left:
                    return
                await asyncio.sleep(CLEAR_RETRY_S)
        except MissionRawError as exc:
            raise AutopilotError(f"rally points: {exc.result.name}") from None
        except MavlinkDirectError as exc:
            raise AutopilotError(f"clearing the rally points: {exc.result.name}") from None
        raise AutopilotError(f"clearing the rally points: {len(left)} still on the vehicle")

    async def fence_areas(self) -> int:
        """How many fence polygons and circles the vehicle holds now."""
        try:
            fence = await self._geofence.download_geofence()
        except GeofenceError as exc:
            raise AutopilotError(f"geofence download: {exc.result.name}") from None
        return len(fence.polygons) + len(fence.circles)
