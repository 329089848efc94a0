"""The mission executor: flies this drone's route, captures and scores at each point and along
each pass, reports every outcome to the fleet as facts, and returns and lands when it has
nothing left to do.

The route is read from the knowledge base at every step (`MissionState.route_of`), so a new
assignment takes effect at once, even mid-leg: any change of the knowledge base wakes the
leg in progress, which re-targets if the first waypoint of the route changed. Before
capturing, the executor checks again that the waypoint is still its own and not inspected
already, so a hand-over never flies twice. Outcomes leave as facts only (an inspection, a
rejection, this drone retiring); the coordinator reads them from the knowledge base like
every other fact, so nothing here calls it.

A pass (`agent.pass_flight`) is flown for the stretch still to do, entered by the end the
auction's rule gives from where the drone is: to a run-up point at cruise speed, then along
the line at the pass's speed and constant heading, a capture each time the distance flown
along it reaches a planned capture, each frame scored off the loop while the drone flies on.
Its coverage is published every few frames and at its end; a flight that ends with cells
still uncovered is a rejection of the pass (an attempt), with the frames' reasons. A route
change mid-pass re-targets at once; what the flight covered so far stays covered.

With battery swaps (`[flight] swap_time_s` > 0) the route is flown in sorties
(`agent.sorties`): before each item the drone checks that the item and the way home fit the
battery with the reserve (the model's battery, or the autopilot's reading when lower); when
not, it returns, lands and waits on the ground for a fresh battery (>= 95 % landed and
disarmed, or the crew saying so: `battery_swapped`), keeping its route, then flies on. A
battery that falls short mid-item (it drains faster than the model) sends it home at once;
back from that swap it asks the fleet to re-auction (`on_swapped(early=True)`).

It flies any `agent.vehicle.Vehicle` and keeps time on an `agent.clock.Clock`, so its tests
run on `agent.testing` in milliseconds. Durations in the config are the vehicle's seconds;
with a vehicle clock `time_scale` times faster (simulation) they are divided by it.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Callable

import structlog
from msgspec import UnsetType

from agent.capture.pipeline import CapturePipeline
from agent.capture.sources import Shot
from agent.clock import SYSTEM_CLOCK, Clock, first_of, wait_event
from agent.config import AgentConfig
from agent.heading import flown_heading, row_headings
from agent.kb.facts import DroneFact, Facts
from agent.kb.store import KnowledgeBase
from agent.pass_pilot import PassPilot
from agent.preflight import Preflight, PreflightRefused
from agent.sorties import (
    AWAITING_SWAP,
    FRESH_BATTERY_PCT,
    DroneStart,
    SortieSettings,
    fits,
    forecast,
    sortie_takes,
)
from agent.sync import MissionSync
from agent.vehicle import AutopilotError, Vehicle
from agent.work import BATTERY_LANDING_MARGIN_S, route_seconds

log = structlog.get_logger(__name__)

FAILSAFE_MODES = {"RETURN_TO_LAUNCH", "LAND"}
DEFAULT_ALTITUDE_M = 20.0  # take-off altitude before any mission is known
# Take-off is done at this share of the target altitude, within TAKEOFF_S (vehicle) +
# TAKEOFF_MARGIN_S (wall: command latency that does not scale with the vehicle's clock).
TAKEOFF_DONE_FRACTION = 0.8
TAKEOFF_S = 60.0
TAKEOFF_MARGIN_S = 10.0
# A leg may take LEG_TIME_FACTOR times its straight-line time plus LEG_SLACK_S (vehicle: the
# turn, acceleration, wind) plus LEG_MARGIN_S (wall) before the drone gives up on it.
LEG_TIME_FACTOR = 2.0
LEG_SLACK_S = 30.0
LEG_MARGIN_S = 5.0
ARRIVAL_ALTITUDE_TOLERANCE_M = 2.0
# Returning home may take RETURN_S (vehicle) + RETURN_MARGIN_S (wall) before it is an error.
RETURN_S = 600.0
RETURN_MARGIN_S = 30.0
VEHICLE_POLL_S = 0.5  # longest wait on the vehicle before the route is read again (wall)
FAILSAFE_CLEAR_S = 3.0  # wait for the vehicle to leave our own RTL when new work comes (wall)
IDLE_RECHECK_S = 5.0  # with nothing to fly, look again at least this often (vehicle)
AFTER_FAILURE_S = 5.0  # after a failed command, wait this long before trying again (vehicle)
LINK_LOSS_HAND_OFF_S = 5.0  # autopilot link down this long: hand the route off (wall)
EARLY_RETURN_MARGIN_PCT = 5.0  # the reading this far below the model: the plan no longer holds


class MissionExecutor:
    """One drone's flying: see the module docstring."""

    def __init__(
        self, *, config: AgentConfig, vehicle: Vehicle, kb: KnowledgeBase,
        sync: MissionSync, capture: CapturePipeline, incarnation: int,
        on_state: Callable[[str], None], clock: Clock = SYSTEM_CLOCK,
        preflight: Preflight | None = None,
        on_swapped: Callable[[bool], None] | None = None,
    ) -> None:
        self.config = config
        self.drone_id = config.drone_id
        self.vehicle = vehicle
        self.kb = kb
        self.sync = sync
        self.capture = capture
        self.incarnation = incarnation
        self.on_state = on_state
        self.clock = clock
        self.preflight = preflight
        self.state = "idle"
        self.inspected = 0
        self.rejected = 0
        self.frames_shot = 0
        self._consecutive_rejections = 0
        self._speed: float | None = None  # the ground speed last set (None: the autopilot's)
        self._failed_here: dict[str, object] = {}
        self._aborted: set[str] = set()
        self.changed = asyncio.Event()
        """Set by every change of the knowledge base (a leg in progress re-reads its route)."""
        self._commanded_return = False
        self._rows: tuple[str, dict[str, float]] = ("", {})
        self._log = log.bind(drone_id=self.drone_id)
        self.on_swapped = on_swapped
        self.sorties = config.flight.swap_time_s > 0
        self.sorties_flown = 0
        self.landing_pct: list[float] = []
        """The battery reading at each landing for a swap (the sorties' reserve check)."""
        self._swap_due = False
        self._swap_early = False
        self._swapped_by_crew = False
        self._reading_trusted = True
        """False after the crew said a pack is fresh that does not read so: until the next
        landing the model alone counts."""
        self._takeoff_at: float | None = None
        self._takeoff_pct = 100.0
        self._sortie_items: list[str] = []
        self._sortie_on_plan = True
        """The sortie has flown its items in order from the site: the plan's cuts hold."""
        self.pilot = PassPilot(self)
        kb.on_change(lambda _new: self.changed.set())

    # -- helpers ----------------------------------------------------------------------------

    def wall(self, vehicle_s: float) -> float:
        return vehicle_s / self.config.time_scale

    def _set_state(self, state: str) -> None:
        if state != self.state:
            self.state = state
            self._log.info("executor_state", state=state)
            self.on_state(state)

    def abort(self, mission_id: str) -> None:
        """The operator aborted the mission: return and land."""
        self._aborted.add(mission_id)
        self.changed.set()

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
        self.changed.clear()
        await wait_event(self.clock, self.changed, timeout_s)

    async def _vehicle_or_change(self, condition: Callable[[], bool]) -> None:
        """Wait (at most VEHICLE_POLL_S) until the vehicle meets `condition` or the knowledge
        base changes, whichever comes first."""
        self.changed.clear()
        await first_of(self.vehicle.wait_for(lambda _t: condition(), VEHICLE_POLL_S),
                       self.changed.wait())

    # -- the loop ---------------------------------------------------------------------------

    async def run(self) -> None:
        """Run until cancelled (the vehicle watch runs beside it and ends with it)."""
        await first_of(self._fly_forever(), self._watch_vehicle())

    async def _fly_forever(self) -> None:
        while True:
            try:
                await self._step()
            except AutopilotError as exc:
                self._log.error("autopilot_command_failed", error=str(exc))
                await self.retire(f"autopilot: {exc}")
                await self._wait_change(self.wall(AFTER_FAILURE_S))

    async def _step(self) -> None:
        route = self.route()
        telemetry = self.vehicle.telemetry
        if self._swap_due:
            if telemetry.in_air:
                await self._return_and_land()
            else:
                await self._await_swap()
            return
        if not await self._cleared(arming=bool(route) and not telemetry.in_air):
            await self._wait_change(self.wall(IDLE_RECHECK_S))
            return
        if not route:
            if telemetry.in_air:
                await self._return_and_land()
            else:
                self._set_state(self.resting_state())
            await self._wait_change(self.wall(IDLE_RECHECK_S))
            return
        target = route[0]
        if not telemetry.in_air:
            if self.sorties and not self._fits_now(target):
                if telemetry.battery_pct >= FRESH_BATTERY_PCT:
                    await self.retire(f"{target} does not fit a full battery")
                    return
                self._swap(early=False, why=f"{target} does not fit the battery left")
                return
            await self._take_off()
            return
        if self.sorties and not self._sortie_goes_on(target):
            return
        if target in self.kb.state.passes:
            self._set_state(self._progress_text())
            await self.pilot.fly(target)
            if self.camera_looks_bad():
                await self._retire_bad_camera()
        elif await self._fly_to(target):
            await self._inspect(target)

    async def _cleared(self, *, arming: bool) -> bool:
        """The mission's geofence and rally points are on the vehicle and its failsafes do not
        fight the agent (`agent.preflight`); else this drone hands its work off (False)."""
        state = self.kb.state
        if self.preflight is None or state.spec is None or state.retired(self.drone_id):
            return True
        try:
            await self.preflight.prepare(state.spec, arming=arming)
        except PreflightRefused as exc:
            self._log.error("preflight_refused", reason=str(exc))
            await self.retire(str(exc))
            self._set_state(self.resting_state())
            return False
        return True

    def resting_state(self) -> str:
        """What the drone does while it flies nothing (a pre-flight refusal included)."""
        state = self.kb.state
        if state.spec is None:
            refusal = self.preflight.refusal if self.preflight is not None else ""
            return f"idle; refusing to fly: {refusal}" if refusal else "idle"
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
        altitude = self.kb.state.spec.altitude_m if self.kb.state.spec else DEFAULT_ALTITUDE_M
        done_at = TAKEOFF_DONE_FRACTION * altitude
        self._commanded_return = False
        self._speed = None
        self._takeoff_at = self.clock.monotonic()
        self._takeoff_pct = (self.vehicle.telemetry.battery_pct if self._reading_trusted
                             else 100.0)
        self._sortie_items = []
        self._sortie_on_plan = True
        self.sorties_flown += 1
        await self.vehicle.arm()
        await self.vehicle.takeoff(altitude)
        ok = await self.vehicle.wait_for(
            lambda t: t.in_air and t.rel_alt_m > done_at,
            self.wall(TAKEOFF_S) + TAKEOFF_MARGIN_S,
        )
        if not ok:
            raise AutopilotError(f"takeoff: did not reach {done_at:.0f} m")

    async def _fly_to(self, target: str) -> bool:
        """Fly to point `target`; False when the route changed on the way (the caller
        re-plans)."""
        state = self.kb.state
        assert state.spec is not None
        waypoint = state.waypoints[target]
        altitude = waypoint.alt_m if waypoint.alt_m is not None else state.spec.altitude_m
        self._set_state(self._progress_text())
        planned = waypoint.speed_m_s  # the plan's, else back to cruise if it was changed
        speed = (planned if not isinstance(planned, UnsetType)
                 else self.config.flight.cruise_speed_m_s if self._speed is not None else None)
        return await self.go(target, waypoint.lat, waypoint.lon, altitude,
                             heading=self.row_heading(waypoint.row), speed=speed)

    def row_heading(self, row: str) -> float | None:
        """The heading a point of panel row `row` is flown at (`agent.heading`), None
        without a row direction."""
        state = self.kb.state
        if self._rows[0] != state.mission_id:
            self._rows = (state.mission_id, row_headings(state.waypoints.values()))
        heading = self._rows[1].get(row)
        return None if heading is None else flown_heading(
            heading, self.config.flight.heading_offset_deg)

    async def go(self, target: str, lat: float, lon: float, altitude: float, *,
                  heading: float | None = None, speed: float | None = None) -> bool:
        """Fly to a point (holding `heading`, at `speed`) for work item `target`; False when
        the route no longer starts with `target` on the way."""
        await self.vehicle.goto(lat, lon, altitude, heading)
        if speed is not None:
            await self.set_speed(speed)
        if self._commanded_return:  # leaving our own return: RTL from now on is a failsafe
            await self.vehicle.wait_for(lambda t: t.flight_mode not in FAILSAFE_MODES,
                                        FAILSAFE_CLEAR_S)
            self._commanded_return = False
        telemetry = self.vehicle.telemetry
        distance = telemetry.distance_to(lat, lon)
        deadline = (self.clock.monotonic() + self.wall(
            LEG_TIME_FACTOR * distance / (speed or self.config.flight.cruise_speed_m_s)
            + LEG_SLACK_S) + LEG_MARGIN_S)
        radius = self.config.flight.acceptance_radius_m

        def arrived() -> bool:
            return (telemetry.distance_to(lat, lon) <= radius
                    and abs(telemetry.rel_alt_m - altitude) < ARRIVAL_ALTITUDE_TOLERANCE_M)

        while not arrived():
            if self.clock.monotonic() > deadline:
                raise AutopilotError(f"did not reach waypoint {target}")
            await self._vehicle_or_change(arrived)
            if not self.still_first(target):
                return False
        return True

    async def set_speed(self, speed: float) -> None:
        await self.vehicle.set_speed(speed)
        self._speed = speed

    def still_first(self, target: str) -> bool:
        if self._swap_due:
            return False
        route = self.route()
        if route and route[0] == target:
            return True
        self._log.info("route_changed_mid_leg", was=target, now=route[:1])
        self._sortie_on_plan = False
        return False

    async def _inspect(self, target: str) -> None:
        await self.clock.sleep(self.wall(self.config.flight.capture_hover_s))
        state = self.kb.state
        route = self.route()
        if not route or route[0] != target:
            return  # handed over, or inspected by someone else, while we got here
        shot = Shot.of(target, self.vehicle.telemetry, self.clock.time(),
                       gimbal_pitch_deg=self.config.camera.gimbal_pitch_deg)
        outcome = await self.capture.capture(state.mission_id, shot)
        self.note_frame(outcome.ok)
        if outcome.ok:
            self.inspected += 1
            await self.sync.publish(Facts(state.mission_id, inspections=(outcome.fact,)))  # type: ignore[arg-type]
        else:
            self.wait_for_reassignment(target)
            await self.sync.publish(Facts(state.mission_id, rejections=(outcome.fact,)))  # type: ignore[arg-type]
            if self.camera_looks_bad():
                await self._retire_bad_camera()
        self._set_state(self._progress_text())

    def note_frame(self, ok: bool) -> None:
        """Count a scored frame: rejections in a row make the camera look bad."""
        if ok:
            self._consecutive_rejections = 0
        else:
            self.rejected += 1
            self._consecutive_rejections += 1

    def camera_looks_bad(self) -> bool:
        return self._consecutive_rejections >= self.config.mission.bad_camera_after

    async def _retire_bad_camera(self) -> None:
        await self.retire(f"bad camera: {self._consecutive_rejections} captures in a row "
                          "rejected")

    def wait_for_reassignment(self, target: str) -> None:
        """`target` failed here: skip it until an auction gives it out again."""
        assignment = self.kb.state.assignment(target)
        if assignment is not None:
            self._failed_here[target] = assignment.version()

    def frames_left(self) -> int:
        """Captures still to shoot on this drone's passes (its progress on a coverage plan)."""
        state = self.kb.state
        left = 0
        for item in self.route():
            stretch = state.remaining_stretch(item)
            if stretch is not None:
                left += stretch[1] - stretch[0] + 1
        return left

    def _progress_text(self) -> str:
        done = self.inspected
        text = f"inspecting {done}/{done + len(self.route())}"
        if self.sorties:
            text += f", sortie {self.sorties_flown}/{self.sorties_planned()}"
        return text

    async def _return_and_land(self) -> None:
        """Return home, but take any work the fleet gives meanwhile (e.g. after a merge)."""
        self._set_state("returning")
        self._sortie_on_plan = self._sortie_on_plan and self._swap_due
        self._commanded_return = True
        await self.vehicle.return_to_launch()
        deadline = self.clock.monotonic() + self.wall(RETURN_S) + RETURN_MARGIN_S
        telemetry = self.vehicle.telemetry
        while telemetry.in_air:
            route = self.route()
            if route and not self._swap_due:
                self._log.info("new_work_on_the_way_home", route=route)
                return
            if self.clock.monotonic() > deadline:
                raise AutopilotError("return to launch: still in the air")
            await self._vehicle_or_change(lambda: not telemetry.in_air)
        self._set_state(self.resting_state())

    # -- watching the vehicle ---------------------------------------------------------------

    async def _watch_vehicle(self) -> None:
        """Hand off when the vehicle cannot finish: low battery, lost link, autopilot failsafe."""
        interval = self.wall(self.config.flight.battery_check_interval_s)
        link_lost_at: float | None = None
        while True:
            await self.clock.sleep(interval)
            t = self.vehicle.telemetry
            if not self.route():
                continue
            if not t.connected:
                now = self.clock.monotonic()
                link_lost_at = link_lost_at or now
                if now - link_lost_at > LINK_LOSS_HAND_OFF_S:
                    await self.retire("autopilot link lost")
                continue
            link_lost_at = None
            if t.in_air and t.flight_mode in FAILSAFE_MODES and not self._commanded_return:
                await self.retire(f"autopilot failsafe: {t.flight_mode}")
            elif t.in_air and self.sorties and not self._swap_due:
                self._check_mid_item()
            elif t.in_air and not self.sorties and self._battery_short():
                await self.retire(f"low battery: {t.battery_pct:.0f} %")

    def _battery_short(self) -> bool:
        """Is the battery below what the rest of the route and the way home need, plus reserve?
        Legs are flown at cruise speed, passes at their own (`agent.work.route_seconds`)."""
        t = self.vehicle.telemetry
        if not math.isfinite(t.battery_pct) or not t.has_home:
            return False
        flight = self.config.flight
        seconds = route_seconds(self.kb.state, (t.lat, t.lon), self.route(),
                                (t.home_lat, t.home_lon), cruise_m_s=flight.cruise_speed_m_s,
                                hover_s=flight.capture_hover_s) + BATTERY_LANDING_MARGIN_S
        needed_pct = 100.0 * seconds / flight.endurance_s
        return t.battery_pct - needed_pct < flight.battery_reserve_pct

    # -- sorties ----------------------------------------------------------------------------

    def sortie_settings(self) -> SortieSettings:
        altitude = self.kb.state.spec.altitude_m if self.kb.state.spec else DEFAULT_ALTITUDE_M
        return SortieSettings.of(self.config.flight, altitude)

    def _has_site(self) -> bool:
        t = self.vehicle.telemetry
        return t.has_home and t.has_position

    def _model_pct(self) -> float:
        """The model's battery: the reading at take-off less 100 % per `endurance_s` flown."""
        t = self.vehicle.telemetry
        if not t.in_air or self._takeoff_at is None or not math.isfinite(self._takeoff_pct):
            return t.battery_pct if self._reading_trusted else 100.0
        flown_s = (self.clock.monotonic() - self._takeoff_at) * self.config.time_scale
        return self._takeoff_pct - 100.0 * flown_s / self.config.flight.endurance_s

    def battery_pct(self) -> float:
        """The battery the sorties are cut by: the model's, or the autopilot's reading when
        lower."""
        if not self._reading_trusted:
            return self._model_pct()
        return min(self._model_pct(), self.vehicle.telemetry.battery_pct)

    def _reading_below_model(self) -> bool:
        """The battery drains faster than the model: the plan no longer holds."""
        return self.vehicle.telemetry.battery_pct < self._model_pct() - EARLY_RETURN_MARGIN_PCT

    def _fits_now(self, target: str) -> bool:
        """Does `target` fit the battery now (on the ground: after the take-off)?"""
        t = self.vehicle.telemetry
        if not self._has_site() or not math.isfinite(t.battery_pct):
            return True
        settings = self.sortie_settings()
        battery = self.battery_pct()
        if not t.in_air:
            battery -= 100.0 * settings.model.takeoff_s(settings.altitude_m) / settings.endurance_s
        return fits(self.kb.state, (t.lat, t.lon), target, site=(t.home_lat, t.home_lon),
                    battery_pct=battery, settings=settings)

    def _sortie_goes_on(self, target: str) -> bool:
        """Take `target` into this sortie if the sortie's plan does (`agent.sorties`) and the
        battery reading agrees; else end the sortie (a reading that disagrees: early)."""
        t = self.vehicle.telemetry
        resumed = bool(self._sortie_items) and target == self._sortie_items[-1]
        if (resumed and self._sortie_on_plan) or not self._has_site():
            return True
        site, here = (t.home_lat, t.home_lon), (t.lat, t.lon)
        settings = self.sortie_settings()
        model_ok = fits(self.kb.state, here, target, site=site, battery_pct=self._model_pct(),
                        settings=settings)
        if self._sortie_on_plan:  # the plan decides; where it has drifted, the model too
            planned = model_ok and sortie_takes(self.kb.state, self._sortie_items, target,
                                                site=site, takeoff_pct=self._takeoff_pct,
                                                settings=settings)
        else:  # turned back or re-targeted: the plan's positions no longer hold, the model's do
            planned = model_ok
        if not planned:
            self._swap(early=False, why=f"the sortie's plan ends before {target}")
            return False
        if self._reading_trusted and not fits(self.kb.state, here, target, site=site,
                                              battery_pct=t.battery_pct, settings=settings):
            self._swap(early=self._reading_below_model(),
                       why=f"battery {t.battery_pct:.0f} % too low for {target}")
            return False
        if not resumed:
            self._sortie_items.append(target)
        return True

    def _check_mid_item(self) -> None:
        """Mid-item, end the sortie when what is left of the item and the return no longer
        fit: by the reading when it runs below the model, by the model too once the sortie is
        off its plan (on plan, the plan's cut already holds the item)."""
        early = self._reading_trusted and self._reading_below_model()
        route = self.route()
        if not (early or not self._sortie_on_plan) or not route or not self._has_site():
            return
        t = self.vehicle.telemetry
        if not fits(self.kb.state, (t.lat, t.lon), route[0], site=(t.home_lat, t.home_lon),
                    battery_pct=self.battery_pct(), settings=self.sortie_settings()):
            self._swap(early=early, why=f"battery {t.battery_pct:.0f} % "
                                        f"(model {self._model_pct():.0f} %) short mid-item")

    def _swap(self, *, early: bool, why: str) -> None:
        """End this sortie: return, land, and wait for a fresh battery (the route is kept)."""
        self._log.info("sortie_ends", sortie=self.sorties_flown, why=why, early=early,
                       battery_pct=round(self.vehicle.telemetry.battery_pct, 1),
                       model_pct=round(self._model_pct(), 1))
        self._swap_due = True
        self._swap_early = self._swap_early or early
        self._swapped_by_crew = False
        self.changed.set()

    def battery_swapped(self) -> None:
        """The crew says the battery is fresh (`pvswarm mission swapped`)."""
        if self._swap_due:
            self._swapped_by_crew = True
            self.changed.set()

    async def _await_swap(self) -> None:
        t = self.vehicle.telemetry
        if self._takeoff_at is not None:
            self.landing_pct.append(t.battery_pct)
            self._log.info("landed_for_swap", sortie=self.sorties_flown,
                           battery_pct=round(t.battery_pct, 1))
            self._takeoff_at = None
            self._reading_trusted = True
        if not self.route():  # nothing left to fly: no swap needed
            self._swap_due = self._swap_early = False
            self._set_state(self.resting_state())
            return
        self._set_state(f"{AWAITING_SWAP} (sortie {self.sorties_flown} done, "
                        f"battery {t.battery_pct:.0f} %)")
        fresh = not t.in_air and not t.armed and t.battery_pct >= FRESH_BATTERY_PCT
        if fresh or self._swapped_by_crew:
            early, self._swap_early = self._swap_early, False
            self._reading_trusted = fresh
            self._swap_due = self._swapped_by_crew = False
            self._log.info("battery_swapped", battery_pct=round(t.battery_pct, 1),
                           by_crew=not fresh, early=early)
            if self.on_swapped is not None:
                self.on_swapped(early)
            return
        await self._vehicle_or_change(
            lambda: not t.armed and t.battery_pct >= FRESH_BATTERY_PCT)

    def sortie_outlook(self) -> tuple[int, int, float | None]:
        """(this sortie, sorties in all, vehicle seconds until the next landing for a swap)
        from the rest of the route (`agent.sorties`); zeros without battery swaps."""
        t = self.vehicle.telemetry
        if not self.sorties or not self._has_site() or self.kb.state.spec is None:
            return 0, 0, None
        site = (t.home_lat, t.home_lon)
        flying = t.in_air and not self._swap_due
        start = DroneStart(self.drone_id, (t.lat, t.lon) if flying else site, site,
                           self.battery_pct(), flying)
        got = forecast(self.kb.state, {self.drone_id: self.route()}, [start],
                       self.sortie_settings())
        ahead = got.sorties.get(self.drone_id, ())
        total = self.sorties_flown + len(ahead) - (1 if flying and ahead else 0)
        swap = got.next_swap(self.drone_id)
        return self.sorties_flown, total, None if swap is None else swap.landed_at

    def sorties_planned(self) -> int:
        return self.sortie_outlook()[1]
