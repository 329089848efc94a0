"""Flying a pass on the vehicle: the I/O side of `agent.pass_flight`, run by the executor for
each pass of its route.

To the run-up point at cruise speed and the pass's heading, then one goto to beyond the exit
capture with the pass's speed set after it (a goto may reset the speed), shooting as the
distance flown along the pass reaches each planned capture (the pose at the trigger is the
shot's), each frame scored in the capture pipeline while the drone flies on. What the
accepted frames cover is published every few frames; a route change re-targets at once.
At the end the frames still being scored are waited for, the flight's coverage published,
and a flight that left cells it flew over uncovered is published as a rejection of the pass
(one attempt), with the frames' reasons.
"""

from __future__ import annotations

import asyncio
import math
import secrets
from collections.abc import Callable
from typing import TYPE_CHECKING

import structlog

from agent.capture.pipeline import CaptureOutcome
from agent.capture.sources import Shot
from agent.clock import first_of
from agent.coverage import plan_geometry
from agent.heading import flown_heading
from agent.kb.facts import Facts, RejectionFact
from agent.pass_flight import PassFlight
from agent.vehicle import AutopilotError, Telemetry
from agent.work import enters_by_end

if TYPE_CHECKING:
    from agent.executor import MissionExecutor

log = structlog.get_logger(__name__)

CAPTURE_WAIT_S = 30.0  # at a pass's end, frames still being scored get this long (wall)
# A pass may take LEG_TIME_FACTOR times its time at its speed plus LEG_SLACK_S (vehicle)
# plus LEG_MARGIN_S (wall), as a leg does.
LEG_TIME_FACTOR = 2.0
LEG_SLACK_S = 30.0
LEG_MARGIN_S = 5.0
VEHICLE_POLL_S = 0.5  # longest wait on the vehicle before the route is read again (wall)


class PassPilot:
    """Flies the passes of one executor's route (see the module docstring)."""

    def __init__(self, executor: MissionExecutor) -> None:
        self.executor = executor
        self.flights = 0
        self.flying_along = ""
        """The pass being flown along (from run-up to run-out), empty elsewhere."""
        self._scored = asyncio.Event()
        self._log = log.bind(drone_id=executor.drone_id)

    async def fly(self, target: str) -> None:
        """Fly the stretch of pass `target` still to do."""
        ex = self.executor
        state = ex.kb.state
        stretch = state.remaining_stretch(target)
        if stretch is None or state.spec is None:
            return
        t = ex.vehicle.telemetry
        self.flights += 1
        flight = PassFlight(plan_geometry(state.spec), target, ex.drone_id,
                            f"{ex.incarnation}-{self.flights}-{secrets.token_hex(3)}",
                            stretch[0], stretch[1], enters_by_end(state, (t.lat, t.lon), target))
        self._log.info("pass_started", waypoint=target, captures=f"{stretch[0]}..{stretch[1]}",
                       reverse=flight.reverse, flight=flight.flight_id)
        lat, lon = flight.geometry.lat_lon(flight.run_up)
        heading = flown_heading(flight.heading_deg, ex.config.flight.heading_offset_deg)
        if not await ex.go(target, lat, lon, flight.altitude_m, heading=heading,
                           speed=ex.config.flight.cruise_speed_m_s):
            return
        await self._along(flight, target, heading)

    async def _along(self, flight: PassFlight, target: str, heading: float) -> None:
        """The pass itself: shoot at each planned capture, publish what the frames cover."""
        ex = self.executor
        geometry = flight.geometry
        lat, lon = geometry.lat_lon(flight.leg_end)
        await ex.vehicle.goto(lat, lon, flight.altitude_m, heading)
        await ex.set_speed(flight.speed_m_s)
        telemetry = ex.vehicle.telemetry
        deadline = (ex.clock.monotonic() + ex.wall(
            LEG_TIME_FACTOR * flight.leg_m / flight.speed_m_s + LEG_SLACK_S) + LEG_MARGIN_S)
        shots: dict[asyncio.Task[CaptureOutcome], int] = {}
        shot: set[int] = set()

        def along() -> float:
            return flight.along(geometry.enu(telemetry.lat, telemetry.lon))

        finished = bad_camera = False
        self.flying_along = target
        try:
            while True:
                bad_camera = await self._take_outcomes(flight, shots)
                if bad_camera:
                    break
                if len(shot) == len(flight.order):
                    finished = True
                    break
                if not ex.still_first(target):
                    break
                if ex.clock.monotonic() > deadline:
                    raise AutopilotError(f"did not fly pass {target} to its end")
                for k in flight.due(along(), shot):
                    shot.add(k)
                    shots[self._shoot(target, telemetry, k)] = k
                await self._wait(flight, shot, shots, along)
            await self._end_flight(flight, target, shots, shot, finished=finished,
                                   failed=bad_camera)
        finally:
            self.flying_along = ""
            for task in shots:
                task.cancel()

    def _shoot(self, target: str, telemetry: Telemetry, k: int) -> asyncio.Task[CaptureOutcome]:
        """Trigger capture `k` now: the pose is the telemetry's at this moment."""
        ex = self.executor
        ex.frames_shot += 1
        capture = Shot.of(target, telemetry, ex.clock.time(), shot=k,
                          gimbal_pitch_deg=ex.config.camera.gimbal_pitch_deg)
        task = asyncio.ensure_future(ex.capture.capture(ex.kb.state.mission_id, capture))
        task.add_done_callback(lambda _t: self._scored.set())
        return task

    async def _wait(self, flight: PassFlight, shot: set[int],
                    shots: dict[asyncio.Task[CaptureOutcome], int],
                    along: Callable[[], float]) -> None:
        """Until the next capture is reached, a frame is scored or the knowledge changes."""
        ex = self.executor
        next_at = min((flight.along_of[k] for k in flight.order if k not in shot),
                      default=-math.inf)

        def reached(_t: Telemetry) -> bool:
            return along() >= next_at

        ex.changed.clear()
        self._scored.clear()
        if any(task.done() for task in shots):
            return
        await first_of(ex.vehicle.wait_for(reached, VEHICLE_POLL_S), ex.changed.wait(),
                       self._scored.wait())

    async def _take_outcomes(self, flight: PassFlight,
                             shots: dict[asyncio.Task[CaptureOutcome], int]) -> bool:
        """Record the frames scored since last time, publish the coverage when it is due;
        True when the camera looks bad (captures rejected in a row)."""
        ex = self.executor
        grown = False
        for task in [task for task in shots if task.done()]:
            capture = shots.pop(task)
            outcome = task.result()
            ground = outcome.ground
            grown = flight.record(capture, outcome.ok, outcome.reasons,
                                  ground.footprint if ground else None) or grown
            ex.note_frame(outcome.ok)
        if grown and flight.publish_due():
            await self._publish_coverage(flight)
        return ex.camera_looks_bad()

    async def _publish_coverage(self, flight: PassFlight) -> None:
        ex = self.executor
        await ex.sync.publish(Facts(ex.kb.state.mission_id,
                                    coverage=(flight.fact(ex.clock.time()),)))

    async def _end_flight(self, flight: PassFlight, target: str,
                          shots: dict[asyncio.Task[CaptureOutcome], int], shot: set[int], *,
                          finished: bool, failed: bool) -> None:
        """The frames still being scored, then the flight's coverage. A flight that reached
        its end (`finished`) or was given up for a bad camera (`failed`) with cells it flew
        over left uncovered is a failed attempt at the pass."""
        ex = self.executor
        if shots:
            await first_of(asyncio.wait(list(shots)), ex.clock.sleep(CAPTURE_WAIT_S))
            await self._take_outcomes(flight, shots)
        if flight.scored:
            await self._publish_coverage(flight)
        state = ex.kb.state
        gaps = flight.gaps(state.covered_cells(target), shot)
        self._log.info("pass_flown", waypoint=target, flight=flight.flight_id,
                       covered=len(flight.covered), shots=len(shot), gaps=len(gaps),
                       complete=finished and not gaps)
        if finished and not gaps:
            ex.inspected += 1
        if not gaps or not (finished or failed):
            return
        ex.wait_for_reassignment(target)
        await ex.sync.publish(Facts(state.mission_id, rejections=(RejectionFact(
            target, ex.drone_id, f"{ex.drone_id}-{flight.flight_id}", ex.clock.time(),
            flight.gap_reasons(gaps)),)))
