"""Executes a stored mission item by item, the way PX4's navigator does for a multicopter.

Navigation items fly to their position and wait out their hold time; DO items act at once.
Each finished item is reported (MISSION_ITEM_REACHED) and the next one made current
(MISSION_CURRENT). The first position item after activation is climbed to vertically when
it is higher than the vehicle ("Climb to N meters above home"), as PX4 does.
"""

from __future__ import annotations

import math

from mavlink_sim.dialect import mavlink
from mavlink_sim.events import (
    INFO,
    Event,
    MissionCommand,
    MissionCurrentChanged,
    MissionItemReached,
    StatusText,
)
from mavlink_sim.mission import Mission, MissionItem
from mavlink_sim.params import ParamStore
from mavlink_sim.tasks import Climb, GoTo, Land, ReturnToLaunch
from mavlink_sim.vehicle import Setpoint, Vehicle

M = mavlink
HOLDING_COMMANDS = {M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LOITER_TIME}
FLY_TO_COMMANDS = HOLDING_COMMANDS | {
    M.MAV_CMD_NAV_LOITER_UNLIM,
    M.MAV_CMD_NAV_LOITER_TO_ALT,
    M.MAV_CMD_NAV_VTOL_LAND,
}
MAX_ITEMS_PER_UPDATE = 64
# DO items the payload acts on (PX4's navigator publishes them as vehicle commands).
PAYLOAD_COMMANDS = {
    M.MAV_CMD_IMAGE_START_CAPTURE,
    M.MAV_CMD_IMAGE_STOP_CAPTURE,
    M.MAV_CMD_DO_DIGICAM_CONTROL,
    M.MAV_CMD_DO_SET_CAM_TRIGG_DIST,
    M.MAV_CMD_DO_SET_CAM_TRIGG_INTERVAL,
    M.MAV_CMD_DO_TRIGGER_CONTROL,
    M.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW,
}


class MissionRunner:
    """Progress through one mission; `update` is called every control step in MISSION mode."""

    def __init__(self) -> None:
        self.plan = Mission()
        self.current = 0
        self.finished = False
        self.speed: float | None = None
        self._phase = "start"
        self._task: GoTo | Climb | Land | ReturnToLaunch | None = None
        self._hold_left = 0.0
        self._jumps_done: dict[int, int] = {}
        self._climb_first = True
        self._hold_task: GoTo | None = None

    @property
    def task(self) -> GoTo | Climb | Land | ReturnToLaunch | None:
        return self._task

    @property
    def valid(self) -> bool:
        """PX4 refuses MISSION mode without a stored plan."""
        return self.plan.count > 0

    def load(self, plan: Mission) -> None:
        self.plan = plan
        self.current = min(plan.current, max(plan.count - 1, 0))
        self.finished = False
        self._jumps_done = {}
        self._restart_item()

    def set_current(self, seq: int) -> list[Event]:
        if not 0 <= seq < self.plan.count:
            return []
        self.current = seq
        self.finished = False
        self._restart_item()
        return [MissionCurrentChanged(seq)]

    def activate(self) -> list[Event]:
        """Mode entry: a finished mission starts over; PX4 then re-announces the item."""
        self._climb_first = True
        self._restart_item()
        if self.finished:
            self.finished = False
            self._jumps_done = {}
            self.current = 0
        events: list[Event] = [StatusText(INFO, "Executing Mission")]
        if self.plan.count:
            events.append(MissionCurrentChanged(self.current))
        return events

    def update(
        self, vehicle: Vehicle, params: ParamStore, dt: float
    ) -> tuple[Setpoint | None, list[Event]]:
        events: list[Event] = []
        for _ in range(MAX_ITEMS_PER_UPDATE):
            if self.finished or not self.plan.count:
                return self._hold(vehicle, params), events
            item = self.plan.items[self.current]
            setpoint, done = self._run_item(item, vehicle, params, dt, events)
            if not done:
                return setpoint, events
            self._advance(item, events)
        return self._hold(vehicle, params), events

    # --- one item -----------------------------------------------------------------------

    def _run_item(
        self,
        item: MissionItem,
        vehicle: Vehicle,
        params: ParamStore,
        dt: float,
        events: list[Event],
    ) -> tuple[Setpoint | None, bool]:
        cmd = item.command
        if cmd in FLY_TO_COMMANDS or cmd == M.MAV_CMD_NAV_TAKEOFF:
            return self._fly_item(item, vehicle, params, dt, events)
        if cmd == M.MAV_CMD_NAV_LAND:
            return self._land_item(item, vehicle, params, events)
        if cmd == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            if not isinstance(self._task, ReturnToLaunch):
                self._task = ReturnToLaunch(vehicle, params)
                events.append(StatusText(INFO, self._task.describe(vehicle)))
            if vehicle.on_ground and self._task.phase == "land":
                return None, True
            return self._task.setpoint(vehicle, params, dt), False
        self._do_item(item, events)
        return None, True

    def _fly_item(
        self,
        item: MissionItem,
        vehicle: Vehicle,
        params: ParamStore,
        dt: float,
        events: list[Event],
    ) -> tuple[Setpoint | None, bool]:
        if self._task is None:
            north, east, alt = self._target(item, vehicle, params)
            if item.command == M.MAV_CMD_NAV_TAKEOFF:
                self._task = Climb(
                    vehicle.body.north, vehicle.body.east, alt, params["MPC_TKO_SPEED"]
                )
            elif (self._climb_first or vehicle.on_ground) and alt > vehicle.alt_amsl + params[
                "NAV_MC_ALT_RAD"
            ]:
                self._phase = "climb"
                self._task = Climb(
                    vehicle.body.north, vehicle.body.east, alt, params["MPC_Z_V_AUTO_UP"]
                )
                events.append(
                    StatusText(INFO, f"Climb to {alt - vehicle.home.alt:.1f} meters above home")
                )
            else:
                self._task = GoTo(north, east, alt, self.speed, _yaw(item))
            self._climb_first = False
        task = self._task
        if isinstance(task, Climb):
            if not task.reached(vehicle, params):
                return task.setpoint(vehicle, params), False
            if item.command == M.MAV_CMD_NAV_TAKEOFF:
                return task.setpoint(vehicle, params), True
            north, east, alt = self._target(item, vehicle, params)
            self._task = task = GoTo(north, east, alt, self.speed, _yaw(item))
        assert isinstance(task, GoTo)
        if self._phase in ("start", "climb"):
            acc = (
                item.param2
                if item.param2 == item.param2 and item.param2 > 0
                else params["NAV_ACC_RAD"]
            )
            if not task.reached(vehicle, acc, params["NAV_MC_ALT_RAD"]):
                return task.setpoint(vehicle, params), False
            self._phase = "hold"
            self._hold_left = item.param1 if item.command in HOLDING_COMMANDS else 0.0
        if item.command == M.MAV_CMD_NAV_LOITER_UNLIM:
            return task.setpoint(vehicle, params), False
        self._hold_left -= dt
        return task.setpoint(vehicle, params), self._hold_left <= 0.0

    def _land_item(
        self,
        item: MissionItem,
        vehicle: Vehicle,
        params: ParamStore,
        events: list[Event],
    ) -> tuple[Setpoint | None, bool]:
        if vehicle.on_ground and self._phase == "land":
            return None, True
        if self._task is None:
            north, east, _ = self._target(item, vehicle, params)
            self._task = GoTo(north, east, vehicle.alt_amsl, self.speed)
        if isinstance(self._task, GoTo):
            if not self._task.reached(vehicle, params["NAV_ACC_RAD"], params["NAV_MC_ALT_RAD"]):
                return self._task.setpoint(vehicle, params), False
            self._task = Land(self._task.north, self._task.east)
            self._phase = "land"
            events.append(StatusText(INFO, "Landing at current position"))
        assert isinstance(self._task, Land)
        return self._task.setpoint(vehicle, params), False

    def _do_item(self, item: MissionItem, events: list[Event]) -> None:
        cmd = item.command
        if cmd == M.MAV_CMD_DO_CHANGE_SPEED and item.param2 > 0:
            self.speed = item.param2
        elif cmd == M.MAV_CMD_DO_CHANGE_SPEED and item.param2 == -2.0:
            self.speed = None
        elif cmd in PAYLOAD_COMMANDS:
            params = (item.param1, item.param2, item.param3, item.param4, item.x, item.y, item.z)
            events.append(MissionCommand(cmd, params))

    def _advance(self, item: MissionItem, events: list[Event]) -> None:
        events.append(MissionItemReached(item.seq))
        nxt = item.seq + 1
        if item.command == M.MAV_CMD_DO_JUMP:
            done = self._jumps_done.get(item.seq, 0)
            repeats = int(item.param2)
            if repeats < 0 or done < repeats:
                self._jumps_done[item.seq] = done + 1
                nxt = int(item.param1)
        if nxt >= self.plan.count or item.command in (
            M.MAV_CMD_NAV_LAND,
            M.MAV_CMD_NAV_RETURN_TO_LAUNCH,
        ):
            self.finished = True
            if item.command not in (M.MAV_CMD_NAV_LAND, M.MAV_CMD_NAV_RETURN_TO_LAUNCH):
                events.append(StatusText(INFO, "Mission finished, loitering"))
            self._restart_item()
            return
        self.current = nxt
        self._restart_item()
        events.append(MissionCurrentChanged(nxt))

    # --- helpers ------------------------------------------------------------------------

    def _restart_item(self) -> None:
        self._task = None
        self._phase = "start"
        self._hold_left = 0.0
        self._hold_task = None

    def _hold(self, vehicle: Vehicle, params: ParamStore) -> Setpoint | None:
        if vehicle.on_ground:
            return None
        if self._hold_task is None:
            b = vehicle.body
            self._hold_task = GoTo(b.north, b.east, b.alt)
        return self._hold_task.setpoint(vehicle, params)

    def _target(
        self, item: MissionItem, vehicle: Vehicle, params: ParamStore
    ) -> tuple[float, float, float]:
        if item.has_position:
            north, east = vehicle.local(item.x, item.y)
        else:
            north, east = vehicle.body.north, vehicle.body.east
        if math.isfinite(item.z):
            alt = item.z + (vehicle.home.alt if item.relative_alt else 0.0)
        elif item.command == M.MAV_CMD_NAV_TAKEOFF:
            alt = vehicle.home.alt + params["MIS_TAKEOFF_ALT"]
        else:
            alt = vehicle.alt_amsl
        return north, east, max(alt, vehicle.ground_alt)


def _yaw(item: MissionItem) -> float | None:
    if item.command == M.MAV_CMD_NAV_WAYPOINT and math.isfinite(item.param4):
        return math.radians(item.param4)
    return None
