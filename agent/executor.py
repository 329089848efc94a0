"""The mission executor: flies this drone's route, captures and scores at each waypoint, reports
every outcome to the fleet, and returns and lands when it has nothing left to do.

The route is read from the knowledge base at every step, so a new assignment takes effect
at once, even mid-leg: any change wakes the leg in progress, which re-targets if the first
waypoint of the route changed. Before capturing, the executor checks again that the
waypoint is still its own and not inspected already, so a hand-over never flies twice.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import time
from collections.abc import Callable

import structlog

from agent.autopilot import Autopilot, AutopilotError
from agent.capture.pipeline import CapturePipeline
from agent.capture.sources import Shot
from agent.config import AgentConfig
from agent.coordinator import Coordinator
from agent.kb.facts import DroneFact, Facts
from agent.kb.store import KnowledgeBase
from agent.sync import MissionSync
from auction.geo import LocalFrame, path_length

log = structlog.get_logger(__name__)

LINK_LOSS_HAND_OFF_S = 5.0
FAILSAFE_MODES = {"RETURN_TO_LAUNCH", "LAND"}


class MissionExecutor:
    """One drone's flying: see the module docstring."""

    def __init__(
        self, *, config: AgentConfig, autopilot: Autopilot, kb: KnowledgeBase,
        sync: MissionSync, capture: CapturePipeline, coordinator: Coordinator,
        incarnation: int, on_state: Callable[[str], None],
    ) -> None:
        self.config = config
        self.drone_id = config.drone_id
        self.autopilot = autopilot
        self.kb = kb
        self.sync = sync
        self.capture = capture
        self.coordinator = coordinator
        self.incarnation = incarnation
        self.on_state = on_state
        self.state = "idle"
        self.inspected = 0
        self.rejected = 0
        self._consecutive_rejections = 0
        self._failed_here: dict[str, object] = {}
        self._aborted: set[str] = set()
        self._changed = asyncio.Event()
        self._commanded_return = False
        self._log = log.bind(drone_id=self.drone_id)
        kb.on_change(lambda _new: self._changed.set())

    # -- helpers ----------------------------------------------------------------------------

    def _wall(self, sim_s: float) -> float:
        return sim_s / self.config.time_scale

    def _set_state(self, state: str) -> None:
        if state != self.state:
            self.state = state
            self._log.info("executor_state", state=state)
            self.on_state(state)

    def abort(self, mission_id: str) -> None:
        """The operator aborted the mission: return and land."""
        self._aborted.add(mission_id)
        self._changed.set()

    def route(self) -> list[str]:
        state = self.kb.state
        if state.spec is None or state.mission_id in self._aborted:
            return []
        if state.retired(self.drone_id):
            return []
        return [w for w in state.route_of(self.drone_id, self.config.mission.max_attempts)
                if not self._awaiting_reassignment(w)]

    def _awaiting_reassignment(self, waypoint_id: str) -> bool:
        """A waypoint whose capture failed here stays skipped until an auction gives it out
        again (to another drone, or back to this one if it is the only one left)."""
        if waypoint_id not in self._failed_here:
            return False
        assignment = self.kb.state.assignment(waypoint_id)
        return assignment is not None and assignment.version() == self._failed_here[waypoint_id]

    async def retire(self, reason: str) -> None:
        """Leave the mission: hand this drone's remaining work to the fleet."""
        if self.kb.state.spec is None or self.kb.state.retired(self.drone_id):
            return
        self._log.warning("handing_off", reason=reason, route=self.route())
        await self.sync.publish(Facts(
            self.kb.state.mission_id,
            drones=(DroneFact(self.drone_id, self.incarnation, reason),),
        ))

    async def _wait_change(self, timeout_s: float) -> None:
        self._changed.clear()
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(self._changed.wait(), timeout_s)

    async def _vehicle_or_change(self, condition: Callable[[], bool]) -> None:
        """Wait (at most 0.5 s) until the vehicle meets `condition` or the knowledge base
        changes, whichever comes first."""
        self._changed.clear()
        vehicle = asyncio.ensure_future(self.autopilot.wait_for(lambda _t: condition(), 0.5))
        change = asyncio.ensure_future(self._changed.wait())
        await asyncio.wait({vehicle, change}, return_when=asyncio.FIRST_COMPLETED)
        for pending in (vehicle, change):
            pending.cancel()

    # -- the loop ---------------------------------------------------------------------------

    async def run(self) -> None:
        """Run until cancelled."""
        watchdog = asyncio.create_task(self._watch_vehicle(), name="vehicle-watch")
        try:
            while True:
                try:
                    await self._step()
                except AutopilotError as exc:
                    self._log.error("autopilot_command_failed", error=str(exc))
                    await self.retire(f"autopilot: {exc}")
                    await self._wait_change(self._wall(5.0))
        finally:
            watchdog.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await watchdog

    async def _step(self) -> None:
        route = self.route()
        telemetry = self.autopilot.telemetry
        if not route:
            if telemetry.in_air:
                await self._return_and_land()
            else:
                self._set_state(self._resting_state())
            await self._wait_change(self._wall(5.0))
            return
        target = route[0]
        if not telemetry.in_air:
            await self._take_off()
            return
        if await self._fly_to(target):
            await self._inspect(target)

    def _resting_state(self) -> str:
        state = self.kb.state
        if state.spec is None:
            return "idle"
        reason = state.retired(self.drone_id)
        if reason:
            return f"retired: {reason}"
        if state.mission_id in self._aborted:
            return "aborted"
        if not state.remaining(self.config.mission.max_attempts):
            return "done"
        return "waiting"

    async def _take_off(self) -> None:
        self._set_state("taking off")
        altitude = self.kb.state.spec.altitude_m if self.kb.state.spec else 20.0
        self._commanded_return = False
        await self.autopilot.arm()
        await self.autopilot.takeoff(altitude)
        ok = await self.autopilot.wait_for(
            lambda t: t.in_air and t.rel_alt_m > 0.8 * altitude, self._wall(60.0) + 10.0
        )
        if not ok:
            raise AutopilotError(f"takeoff: did not reach {0.8 * altitude:.0f} m")

    async def _fly_to(self, target: str) -> bool:
        """Fly to `target`; False when the route changed on the way (the caller re-plans)."""
        state = self.kb.state
        assert state.spec is not None
        waypoint = state.waypoints[target]
        altitude = waypoint.alt_m if waypoint.alt_m is not None else state.spec.altitude_m
        self._set_state(self._progress_text())
        await self.autopilot.goto(waypoint.lat, waypoint.lon, altitude)
        if self._commanded_return:  # leaving our own return: RTL from now on is a failsafe
            await self.autopilot.wait_for(lambda t: t.flight_mode not in FAILSAFE_MODES, 3.0)
            self._commanded_return = False
        telemetry = self.autopilot.telemetry
        distance = telemetry.distance_to(waypoint.lat, waypoint.lon)
        speed = self.config.flight.cruise_speed_m_s
        deadline = time.monotonic() + self._wall(2.0 * distance / speed + 30.0) + 5.0
        radius = self.config.flight.acceptance_radius_m

        def arrived() -> bool:
            return (telemetry.distance_to(waypoint.lat, waypoint.lon) <= radius
                    and abs(telemetry.rel_alt_m - altitude) < 2.0)

        while not arrived():
            if time.monotonic() > deadline:
                raise AutopilotError(f"did not reach waypoint {target}")
            await self._vehicle_or_change(arrived)
            route = self.route()
            if not route or route[0] != target:
                self._log.info("route_changed_mid_leg", was=target, now=route[:1])
                return False
        return True

    async def _inspect(self, target: str) -> None:
        await asyncio.sleep(self._wall(self.config.flight.capture_hover_s))
        state = self.kb.state
        route = self.route()
        if not route or route[0] != target:
            return  # handed over, or inspected by someone else, while we got here
        t = self.autopilot.telemetry
        shot = Shot(target, t.lat, t.lon, t.rel_alt_m, time.time())
        outcome = await self.capture.capture(state.mission_id, shot)
        if outcome.ok:
            self.inspected += 1
            self._consecutive_rejections = 0
            await self.sync.publish(Facts(state.mission_id, inspections=(outcome.fact,)))  # type: ignore[arg-type]
        else:
            self.rejected += 1
            self._consecutive_rejections += 1
            assignment = state.assignment(target)
            if assignment is not None:
                self._failed_here[target] = assignment.version()
            await self.sync.publish(Facts(state.mission_id, rejections=(outcome.fact,)))  # type: ignore[arg-type]
            if self._consecutive_rejections >= self.config.mission.bad_camera_after:
                await self.retire(
                    f"bad camera: {self._consecutive_rejections} captures in a row rejected"
                )
            else:
                self.coordinator.trigger(f"capture of {target} rejected", rejected=target)
        self._set_state(self._progress_text())

    def _progress_text(self) -> str:
        done = self.inspected
        return f"inspecting {done}/{done + len(self.route())}"

    async def _return_and_land(self) -> None:
        """Return home, but take any work the fleet gives meanwhile (e.g. after a merge)."""
        self._set_state("returning")
        self._commanded_return = True
        await self.autopilot.return_to_launch()
        deadline = time.monotonic() + self._wall(600.0) + 30.0
        telemetry = self.autopilot.telemetry
        while telemetry.in_air:
            route = self.route()
            if route:
                self._log.info("new_work_on_the_way_home", route=route)
                return
            if time.monotonic() > deadline:
                raise AutopilotError("return to launch: still in the air")
            await self._vehicle_or_change(lambda: not telemetry.in_air)
        self._set_state(self._resting_state())

    # -- watching the vehicle ---------------------------------------------------------------

    async def _watch_vehicle(self) -> None:
        """Hand off when the vehicle cannot finish: low battery, lost link, autopilot failsafe."""
        interval = self._wall(self.config.flight.battery_check_interval_s)
        link_lost_at: float | None = None
        while True:
            await asyncio.sleep(interval)
            t = self.autopilot.telemetry
            if not self.route():
                continue
            if not t.connected:
                link_lost_at = link_lost_at or time.monotonic()
                if time.monotonic() - link_lost_at > LINK_LOSS_HAND_OFF_S:
                    await self.retire("autopilot link lost")
                continue
            link_lost_at = None
            if t.in_air and t.flight_mode in FAILSAFE_MODES and not self._commanded_return:
                await self.retire(f"autopilot failsafe: {t.flight_mode}")
            elif t.in_air and self._battery_short():
                await self.retire(f"low battery: {t.battery_pct:.0f} %")

    def _battery_short(self) -> bool:
        """Is the battery below what the rest of the route and the way home need, plus reserve?"""
        t = self.autopilot.telemetry
        state = self.kb.state
        if not math.isfinite(t.battery_pct) or not t.has_home:
            return False
        stops = [state.waypoints[w] for w in self.route()]
        lats = [t.lat, *(w.lat for w in stops), t.home_lat]
        lons = [t.lon, *(w.lon for w in stops), t.home_lon]
        metres = path_length(LocalFrame(t.lat, t.lon).to_enu(lats, lons, [0.0] * len(lats)))
        flight = self.config.flight
        seconds = metres / flight.cruise_speed_m_s + len(stops) * flight.capture_hover_s + 60.0
        needed_pct = 100.0 * seconds / flight.endurance_s
        return t.battery_pct - needed_pct < flight.battery_reserve_pct

