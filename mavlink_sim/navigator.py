"""The flight-mode logic: what the vehicle does in HOLD, TAKEOFF, MISSION, RTL and LAND.

Like PX4's navigator it turns the active mode into a setpoint every control step; the
commander decides which mode is active. Mode requests return whether PX4 would accept them.

Reposition (MAVSDK's goto) follows PX4: the yaw it gives (radians) is turned to and held
while flying and after; NaN lets the vehicle face its direction of travel. A reposition
without a speed flies at the cruise speed of HOLD: MPC_XY_CRUISE when HOLD was just entered,
else the last DO_CHANGE_SPEED (which also changes the leg being flown). Without a position
it keeps the target being flown to. RTL goes to the nearest of home and the rally points
(PX4's default RTL_TYPE 0).
"""

from __future__ import annotations

import math
from collections.abc import Callable

from mavlink_sim.events import CRITICAL, INFO, Event, StatusText
from mavlink_sim.mission import Mission
from mavlink_sim.mission_runner import MissionRunner
from mavlink_sim.modes import FlightMode
from mavlink_sim.params import ParamStore
from mavlink_sim.tasks import Climb, GoTo, Land, ReturnToLaunch
from mavlink_sim.vehicle import Setpoint, Vehicle

Task = GoTo | Climb | Land | ReturnToLaunch


class Navigator:
    """Active flight mode and the task flying it."""

    def __init__(self, vehicle: Vehicle, params: ParamStore) -> None:
        self.vehicle = vehicle
        self.params = params
        self.mode = FlightMode.HOLD
        self.runner = MissionRunner()
        self.locked_reason: str | None = None
        self.rally_points: tuple[tuple[float, float], ...] = ()  # (lat, lon)
        self.hold_speed: float | None = None  # DO_CHANGE_SPEED's, for repositions in HOLD
        # PX4's mission feasibility check (the geofence's, set by the autopilot).
        self.feasibility: Callable[[Mission], str | None] = lambda plan: None
        self._task: Task | None = None
        self._then_goto: GoTo | None = None

    @property
    def landing(self) -> bool:
        """True while the active task is the final descent (EXTENDED_SYS_STATE: LANDING)."""
        if self.mode is FlightMode.LAND:
            return True
        task = self.runner.task if self.mode is FlightMode.MISSION else self._task
        if isinstance(task, ReturnToLaunch):
            return task.phase == "land"
        return isinstance(task, Land)

    # --- requests -----------------------------------------------------------------------

    def set_mode(self, mode: FlightMode) -> tuple[bool, list[Event]]:
        """Switch mode if PX4 would; (accepted, events)."""
        if self.locked_reason is not None:
            return False, []
        if not self.vehicle.gps_ok and mode is not FlightMode.LAND:
            return False, [
                StatusText(
                    INFO, "Switching to this mode is currently not possible: no global position"
                )
            ]
        if mode is FlightMode.MISSION and not self.runner.valid:
            return False, [StatusText(INFO, "Mission start denied! No valid mission")]
        if mode is FlightMode.MISSION and self.mode is not FlightMode.MISSION:
            problem = self.feasibility(self.runner.plan)
            if problem is not None:
                return False, [StatusText(CRITICAL, problem)]
        if mode is self.mode:
            return True, []
        return True, self._enter(mode)

    def takeoff(self, alt_amsl: float | None) -> tuple[bool, list[Event]]:
        if self.locked_reason is not None or not self.vehicle.gps_ok:
            return False, []
        v = self.vehicle
        events: list[Event] = []
        if alt_amsl is None or not math.isfinite(alt_amsl):
            rel = self.params["MIS_TAKEOFF_ALT"]
            alt_amsl = v.home.alt + rel
            events.append(StatusText(INFO, f"Using default takeoff altitude: {rel:.1f} m"))
        self.mode = FlightMode.TAKEOFF
        self._task = Climb(
            v.body.north, v.body.east, max(alt_amsl, v.alt_amsl), self.params["MPC_TKO_SPEED"]
        )
        return True, events

    def reposition(
        self, north: float, east: float, alt: float, speed: float | None, yaw: float | None
    ) -> bool:
        """MAVSDK's goto: fly to a point in HOLD (taking off first when on the ground)."""
        if self.locked_reason is not None or not self.vehicle.gps_ok:
            return False
        if self.mode is not FlightMode.HOLD:
            self.hold_speed = None
        self.mode = FlightMode.HOLD
        goto = GoTo(north, east, alt, speed if speed is not None else self.hold_speed, yaw)
        v = self.vehicle
        if v.on_ground:
            climb_alt = max(alt, v.home.alt + self.params["MIS_TAKEOFF_ALT"])
            self._task = Climb(v.body.north, v.body.east, climb_alt, self.params["MPC_TKO_SPEED"])
            self._then_goto = goto
        else:
            self._task = goto
            self._then_goto = None
        return True

    def set_speed(self, speed: float) -> None:
        self.runner.speed = speed
        self.hold_speed = speed
        if isinstance(self._task, GoTo):
            self._task.speed_h = speed
        elif isinstance(self._then_goto, GoTo):
            self._then_goto.speed_h = speed

    def target(self) -> tuple[float, float, float] | None:
        """Where the vehicle is being flown to in HOLD (north, east, alt), if anywhere."""
        goto = self._then_goto or self._task
        if self.mode is FlightMode.HOLD and isinstance(goto, GoTo):
            return goto.north, goto.east, goto.alt
        return None

    def load_mission(self, plan: Mission) -> None:
        self.runner.load(plan)
        if self.mode is FlightMode.MISSION and not self.runner.valid:
            self._enter(FlightMode.HOLD)

    def force(self, mode: FlightMode, lock: str | None = None) -> list[Event]:
        """A failsafe's mode change: always taken; `lock` refuses later requests."""
        if lock is not None:
            self.locked_reason = lock
        return self._enter(mode) if mode is not self.mode else []

    def on_disarm(self) -> None:
        """PX4 falls back to HOLD when disarmed, whatever auto mode flew the landing."""
        if self.mode is not FlightMode.HOLD:
            self._enter(FlightMode.HOLD)
        if not self.vehicle.motor_failed:
            self.locked_reason = None

    # --- every step ---------------------------------------------------------------------

    def update(self, dt: float) -> tuple[Setpoint | None, list[Event]]:
        v, p = self.vehicle, self.params
        if not v.armed:
            return None, []
        if self.mode is FlightMode.MISSION:
            return self.runner.update(v, p, dt)
        task = self._task
        if task is None:
            return None, []
        if isinstance(task, ReturnToLaunch):
            return task.setpoint(v, p, dt), []
        if isinstance(task, Climb) and self._then_goto is not None and task.reached(v, p):
            self._task, self._then_goto = self._then_goto, None
            return self._task.setpoint(v, p), []
        if v.on_ground and isinstance(task, GoTo):
            return None, []
        return task.setpoint(v, p), []

    # --- helpers ------------------------------------------------------------------------

    def _enter(self, mode: FlightMode) -> list[Event]:
        v, p = self.vehicle, self.params
        self.mode = mode
        self._then_goto = None
        events: list[Event] = []
        if mode is FlightMode.HOLD:
            self.hold_speed = None
            self._task = None if v.on_ground else self._braking_point()
        elif mode is FlightMode.TAKEOFF:
            alt = max(v.home.alt + p["MIS_TAKEOFF_ALT"], v.alt_amsl)
            self._task = Climb(v.body.north, v.body.east, alt, p["MPC_TKO_SPEED"])
        elif mode is FlightMode.LAND:
            self._task = Land(v.body.north, v.body.east)
        elif mode is FlightMode.RTL:
            rtl = ReturnToLaunch(v, p, self._return_destination())
            self._task = rtl
            if not v.on_ground:
                events.append(StatusText(INFO, rtl.describe(v)))
        elif mode is FlightMode.MISSION:
            self._task = None
            events.extend(self.runner.activate())
        return events

    def _return_destination(self) -> tuple[float, float]:
        """North/east of the nearest of home and the rally points."""
        v = self.vehicle
        here = (v.body.north, v.body.east)
        places = [v.home_local(), *(v.local(lat, lon) for lat, lon in self.rally_points)]
        return min(places, key=lambda p: math.hypot(p[0] - here[0], p[1] - here[1]))

    def _braking_point(self) -> GoTo:
        b = self.vehicle.body
        a = self.vehicle.config.accel_h
        return GoTo(
            b.north + b.vn * abs(b.vn) / (2 * a), b.east + b.ve * abs(b.ve) / (2 * a), b.alt
        )

    def land_with(self, task: Land, lock: str) -> list[Event]:
        """Descend with a given task under a lock (motor failure)."""
        events = self.force(FlightMode.LAND, lock)
        self._task = task
        return events
