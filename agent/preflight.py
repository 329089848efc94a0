"""Before a drone flies a mission: the mission's geofence and rally points go onto its
autopilot, and its failsafe parameters are read and judged (`agent.failsafe_rules`). A
refusal is PreflightRefused naming the parameter; the executor then never arms and hands
the drone's work to the fleet.

The volumes go up once per mission (a mission without a fence clears one this agent put up
for an earlier mission, and leaves alone one the crew uploaded themselves); the parameters
are read again before every take-off, since a crew may change them at any time. A fence
already on the vehicle counts as a fence for the GF_ACTION rule, whoever uploaded it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Collection, Mapping
from typing import Protocol

import pymap3d
import structlog

from agent.failsafe_rules import (
    FAILSAFE_PARAMS,
    Finding,
    MissionContext,
    assess,
    refusal_text,
)
from agent.kb.facts import MAX_ALTITUDE_M, MissionSpec
from agent.kb.safety import SafetyVolumes
from agent.vehicle import AutopilotError, Telemetry

log = structlog.get_logger(__name__)


class PreflightRefused(Exception):
    """The drone must not fly this mission; the message names the parameter or the problem."""


class SafetyLink(Protocol):
    """What the pre-flight needs of the autopilot (`agent.vehicle_safety.VehicleSafety`)."""

    async def read_parameters(self, types: Mapping[str, str]) -> dict[str, float | None]: ...

    async def upload_fence(self, volumes: SafetyVolumes) -> None: ...

    async def upload_rally(self, volumes: SafetyVolumes) -> None: ...

    async def fence_areas(self) -> int: ...


def mission_reach(spec: MissionSpec, home: tuple[float, float]) -> tuple[float, float]:
    """(farthest horizontal metres from `home`, highest altitude above home) of the work."""
    farthest = 0.0
    for w in spec.waypoints:
        e, n, _ = pymap3d.geodetic2enu(w.lat, w.lon, 0.0, home[0], home[1], 0.0)
        farthest = max(farthest, math.hypot(float(e), float(n)))
    highest = max([spec.altitude_m, *(w.alt_m for w in spec.waypoints if w.alt_m is not None)])
    return farthest, highest


class Preflight:
    """One drone's pre-flight (see the module docstring)."""

    def __init__(self, link: SafetyLink, telemetry: Callable[[], Telemetry], *,
                 accepted: Collection[str] = (), drone_id: str = "") -> None:
        self.link = link
        self.telemetry = telemetry
        self.accepted = tuple(accepted)
        self.findings: list[Finding] = []
        self._prepared: str | None = None
        self._refusal = ""
        self._ours_on_vehicle = False
        self._vehicle_fence = False
        self._log = log.bind(drone_id=drone_id)

    @property
    def refusal(self) -> str:
        """The refused parameters of the last check ('' when none was refused)."""
        return refusal_text(self.findings)

    async def check(self, spec: MissionSpec | None = None) -> list[Finding]:
        """Read the failsafe parameters and judge them for `spec` (None: no mission yet)."""
        try:
            values = await self.link.read_parameters(FAILSAFE_PARAMS)
        except AutopilotError as exc:
            raise PreflightRefused(f"pre-flight: cannot read the failsafe parameters ({exc})"
                                   ) from None
        fence = self._vehicle_fence or (spec is not None and spec.volumes.has_fence)
        farthest = highest = 0.0
        t = self.telemetry()
        if spec is not None and t.has_home:
            farthest, highest = mission_reach(spec, (t.home_lat, t.home_lon))
        self.findings = assess(values, MissionContext(
            fence=fence, farthest_m=farthest, highest_m=highest, ceiling_m=MAX_ALTITUDE_M,
            accepted=self.accepted))
        for finding in self.findings:
            if finding.verdict != "ok":
                (self._log.error if finding.verdict == "refuse" else self._log.warning)(
                    "failsafe_parameter", parameter=finding.name, value=finding.value,
                    verdict=finding.verdict, why=finding.why)
        return self.findings

    async def prepare(self, spec: MissionSpec, *, arming: bool) -> None:
        """The mission's volumes on the vehicle (once per mission) and, before arming or the
        first time for this mission, the parameters judged; PreflightRefused says why not."""
        first = self._prepared != spec.mission_id
        if first:
            await self._upload(spec)
            self._prepared = spec.mission_id
        if first or arming:
            self._refusal = refusal_text(await self.check(spec))
        if self._refusal:
            raise PreflightRefused(f"pre-flight: {self._refusal}")

    async def _upload(self, spec: MissionSpec) -> None:
        volumes = spec.volumes
        t = self.telemetry()
        if t.has_home:
            outside = volumes.outside(t.home_lat, t.home_lon)
            if outside:
                raise PreflightRefused(f"pre-flight: home is {outside}")
        try:
            if volumes.has_fence or volumes.rally or self._ours_on_vehicle:
                await self.link.upload_fence(volumes)
                await self.link.upload_rally(volumes)
                self._ours_on_vehicle = volumes.has_fence or bool(volumes.rally)
                self._log.info("safety_volumes_uploaded", mission_id=spec.mission_id,
                               fence_items=volumes.fence_items, rally_points=len(volumes.rally))
            self._vehicle_fence = await self.link.fence_areas() > 0
        except AutopilotError as exc:
            raise PreflightRefused(f"pre-flight: {exc}") from None
