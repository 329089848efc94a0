"""Arming, auto-disarm and failsafes: PX4's commander for the stub vehicle (sans-IO).

Clocks: what the airframe does runs on simulated time (landing, battery, the failsafe
delay); what waits for the ground link (datalink loss, the preflight auto-disarm that waits
for a takeoff command) runs on link time, the wall clock MAVSDK also uses, so time
acceleration cannot make the vehicle give up on a ground station that is merely answering
at human speed.

Data link: as PX4, only HEARTBEATs of type GCS count (MAVSDK sends that type with the
ground-station component ids, 190 included). After COM_DL_LOSS_T seconds without one, once
one was heard: "Connection to ground station lost" and, armed in the air and not landing,
NAV_DLL_ACT's action. Heartbeats of onboard controllers are tracked for their own message.
Manual control (RC) and offboard are not modelled: there is none to lose, so NAV_RCL_ACT and
COM_OBL_RC_ACT never fire, as on PX4 armed without manual control and not in offboard.
Geofence: in the air and with GF_ACTION set, the position (the braking point with GF_PREDICT)
leaving the fence triggers GF_ACTION once; it can trigger again after coming back inside.
Arming is refused outside the fence.
"""

from __future__ import annotations

import math

from mavlink_sim.battery import ChargeState, Thresholds
from mavlink_sim.dialect import mavlink
from mavlink_sim.events import CRITICAL, EMERGENCY, INFO, WARNING, Event, StatusText
from mavlink_sim.failsafe import DATALINK_ACTIONS, GEOFENCE_ACTIONS, Action, Failsafe
from mavlink_sim.geofence import Geofence
from mavlink_sim.mission import Mission
from mavlink_sim.modes import FlightMode
from mavlink_sim.navigator import Navigator
from mavlink_sim.params import ParamStore
from mavlink_sim.tasks import Land
from mavlink_sim.vehicle import Vehicle

M = mavlink
FORCE_MAGIC = 21196
MOTOR_FAILURE_DESCENT_M_S = 3.0


class Commander:
    """Owns arming state and reacts to vehicle events, battery, GPS and link health."""

    def __init__(self, vehicle: Vehicle, navigator: Navigator, params: ParamStore) -> None:
        self.vehicle = vehicle
        self.navigator = navigator
        self.params = params
        self.last_gcs_heartbeat: float | None = None
        self.datalink_lost = False
        self.last_onboard_heartbeat: float | None = None
        self.onboard_lost = False
        self.geofence = Geofence()
        self.fence_breach: str | None = None
        self.failsafe = Failsafe(navigator)
        self._armed_at_link: float | None = None
        self._landed_for = 0.0
        self._charge_state = ChargeState.OK

    # --- arming -------------------------------------------------------------------------

    def preflight_failures(self) -> list[str]:
        """Reasons PX4's arming checks would fail now (empty: armable)."""
        v = self.vehicle
        reasons = []
        if v.motor_failed or not v.motors_ok:
            reasons.append("Preflight Fail: motor failure")
        if not v.gps_ok:
            reasons.append("Preflight Fail: GPS fix too low")
        if v.battery.remaining <= self.thresholds().low:
            reasons.append("Preflight Fail: low battery")
        if self.params.get_int("GF_ACTION") != 0 and self._outside_fence(predict=False):
            reasons.append("Preflight Fail: vehicle outside geofence")
        return reasons

    def arm(self, link_now: float, *, forced: bool = False) -> tuple[int, list[Event]]:
        v = self.vehicle
        if v.armed:
            return M.MAV_RESULT_ACCEPTED, []
        failures = [] if forced and not v.motor_failed else self.preflight_failures()
        if failures:
            return M.MAV_RESULT_TEMPORARILY_REJECTED, [StatusText(CRITICAL, r) for r in failures]
        v.arm()
        self._armed_at_link = link_now
        self._landed_for = 0.0
        return M.MAV_RESULT_ACCEPTED, [StatusText(INFO, "Armed by external command")]

    def disarm(
        self, *, forced: bool = False, reason: str = "external command"
    ) -> tuple[int, list[Event]]:
        v = self.vehicle
        if not v.armed:
            return M.MAV_RESULT_ACCEPTED, []
        if not v.on_ground and not forced:
            return M.MAV_RESULT_TEMPORARILY_REJECTED, [
                StatusText(CRITICAL, "Disarming denied: not landed")
            ]
        v.disarm()
        self._armed_at_link = None
        self.navigator.on_disarm()
        return M.MAV_RESULT_ACCEPTED, [StatusText(INFO, f"Disarmed by {reason}")]

    # --- inputs -------------------------------------------------------------------------

    def heard_heartbeat(self, mav_type: int, link_now: float) -> list[Event]:
        """A HEARTBEAT from another system or component: ground stations keep the link."""
        if mav_type == M.MAV_TYPE_ONBOARD_CONTROLLER:
            self.last_onboard_heartbeat = link_now
            if self.onboard_lost:
                self.onboard_lost = False
                return [StatusText(INFO, "Connection to mission computer regained")]
            return []
        if mav_type != M.MAV_TYPE_GCS:
            return []
        self.last_gcs_heartbeat = link_now
        if self.datalink_lost:
            self.datalink_lost = False
            return [StatusText(INFO, "Data link regained")]
        return []

    def operator_mode_change(self) -> None:
        """A mode the ground asked for was taken: a delayed failsafe action is dropped."""
        self.failsafe.cancel()

    def mission_outside_fence(self, plan: Mission) -> str | None:
        """PX4's feasibility check: the first waypoint beyond the fence, as its message."""
        v = self.vehicle
        for item in plan.items:
            if not item.has_position:
                continue
            alt_rel = item.z if item.relative_alt else item.z - v.home.alt
            if not self.fence_allows(item.x, item.y, alt_rel if math.isfinite(alt_rel) else 0.0):
                return f"Geofence violation for waypoint {item.seq + 1}"
        return None

    def fence_allows(self, lat: float, lon: float, alt_rel: float) -> bool:
        """False when GF_ACTION is set and (lat, lon, alt_rel) is outside the fence."""
        if self.params.get_int("GF_ACTION") == 0:
            return True
        return self._breach_at(lat, lon, alt_rel) is None

    def on_vehicle_events(self, names: list[str]) -> list[Event]:
        events: list[Event] = []
        for name in names:
            if name == "takeoff":
                events.append(StatusText(INFO, "Takeoff detected"))
            elif name == "landed":
                self._landed_for = 0.0
                events.append(StatusText(INFO, "Landing detected"))
        return events

    # --- faults -------------------------------------------------------------------------

    def motor_failure(self) -> list[Event]:
        """One motor out: the others hold the airframe level while it sinks to the ground."""
        v = self.vehicle
        v.motor_failed = True
        events: list[Event] = [StatusText(EMERGENCY, "Motor failure detected: landing")]
        if v.on_ground:
            if v.armed:
                events.extend(self.disarm(forced=True, reason="failure detector")[1])
            self.navigator.locked_reason = "motor failure"
            return events
        b = v.body
        events.extend(
            self.navigator.land_with(
                Land(b.north, b.east, descent_m_s=MOTOR_FAILURE_DESCENT_M_S), lock="motor failure"
            )
        )
        return events

    def gps_lost(self) -> list[Event]:
        v = self.vehicle
        if not v.gps_ok:
            return []
        v.gps_ok = False
        events: list[Event] = [StatusText(CRITICAL, "GPS lost: no global position")]
        if not v.on_ground and self.navigator.mode is not FlightMode.LAND:
            events.append(StatusText(CRITICAL, "Failsafe activated: no global position, Land"))
            events.extend(self.navigator.force(FlightMode.LAND))
        return events

    def gps_restored(self) -> list[Event]:
        if self.vehicle.gps_ok:
            return []
        self.vehicle.gps_ok = True
        return [StatusText(INFO, "GPS fix regained")]

    def battery_swapped(self) -> None:
        """A full battery: the charge-state warnings start over."""
        self._charge_state = ChargeState.OK

    def battery_depleted(self) -> list[Event]:
        v = self.vehicle
        v.motors_ok = False
        return [StatusText(EMERGENCY, "Battery depleted: motors stopped")]

    # --- every step ---------------------------------------------------------------------

    def update(self, dt: float, link_now: float) -> list[Event]:
        events: list[Event] = []
        v = self.vehicle
        events.extend(self._battery_checks())
        if v.armed and v.on_ground:
            events.extend(self._auto_disarm(dt, link_now))
        events.extend(self._datalink_check(link_now))
        events.extend(self._geofence_check())
        events.extend(self.failsafe.update(dt))
        return events

    def thresholds(self) -> Thresholds:
        p = self.params
        return Thresholds(p["BAT_LOW_THR"], p["BAT_CRIT_THR"], p["BAT_EMERGEN_THR"])

    def _auto_disarm(self, dt: float, link_now: float) -> list[Event]:
        v = self.vehicle
        if v.took_off:
            delay = self.params["COM_DISARM_LAND"]
            self._landed_for += dt
            if delay >= 0 and self._landed_for >= delay:
                return self.disarm(reason="landing")[1]
            return []
        preflight = self.params["COM_DISARM_PRFLT"]
        if not v.motors_ok:
            return self.disarm(forced=True, reason="failure detector")[1]
        if (
            preflight > 0
            and self._armed_at_link is not None
            and link_now - self._armed_at_link >= preflight
        ):
            return self.disarm(reason="auto preflight disarming")[1]
        return []

    def _battery_checks(self) -> list[Event]:
        v = self.vehicle
        if v.battery.remaining <= 0.0 and v.motors_ok and not v.on_ground:
            return self.battery_depleted()
        state = v.battery.charge_state(self.thresholds())
        if state <= self._charge_state:
            self._charge_state = state
            return []
        self._charge_state = state
        action = self.params.get_int("COM_LOW_BAT_ACT")
        if state is ChargeState.LOW:
            return [StatusText(WARNING, "Low battery level! Return advised")]
        if state is ChargeState.CRITICAL:
            events: list[Event] = [StatusText(CRITICAL, "Critical battery level!")]
            if v.armed and not v.on_ground:
                if action == 2:
                    events.extend(self.navigator.force(FlightMode.LAND))
                elif action == 3:
                    events.extend(self.navigator.force(FlightMode.RTL))
            return events
        events = [StatusText(EMERGENCY, "Emergency battery level! Landing")]
        if v.armed and not v.on_ground and action in (2, 3):
            events.extend(self.navigator.force(FlightMode.LAND))
        return events

    def _datalink_check(self, link_now: float) -> list[Event]:
        events: list[Event] = []
        timeout = self.params["COM_DL_LOSS_T"]
        onboard = self.last_onboard_heartbeat
        if onboard is not None and not self.onboard_lost and link_now - onboard >= timeout:
            self.onboard_lost = True
            events.append(StatusText(CRITICAL, "Connection to mission computer lost"))
        if self.last_gcs_heartbeat is None or self.datalink_lost:
            return events
        if link_now - self.last_gcs_heartbeat < timeout:
            return events
        self.datalink_lost = True
        events.append(StatusText(CRITICAL, "Connection to ground station lost"))
        v = self.vehicle
        if v.armed and not v.on_ground and self.navigator.mode is not FlightMode.LAND:
            action = DATALINK_ACTIONS.get(self.params.get_int("NAV_DLL_ACT"), Action.NONE)
            events.extend(self._react(action, "data link lost"))
        return events

    def _geofence_check(self) -> list[Event]:
        v = self.vehicle
        if v.on_ground or not v.armed or self.params.get_int("GF_ACTION") == 0:
            self.fence_breach = None
            return []
        reason = self._outside_fence(predict=self.params.get_int("GF_PREDICT") == 1)
        if reason is None or self.fence_breach is not None:
            self.fence_breach = reason
            return []
        self.fence_breach = reason
        action = GEOFENCE_ACTIONS.get(self.params.get_int("GF_ACTION"), Action.NONE)
        return [StatusText(CRITICAL, f"Geofence breached: {reason}"), *self._react(action, reason)]

    def _react(self, action: Action, cause: str) -> list[Event]:
        events, stop_motors = self.failsafe.react(action, cause, self.params["COM_FAIL_ACT_T"])
        if stop_motors:
            events.extend(self.disarm(forced=True, reason=f"failsafe ({cause})")[1])
        return events

    def _outside_fence(self, *, predict: bool) -> str | None:
        v = self.vehicle
        north, east = v.body.north, v.body.east
        if predict:
            a = v.config.accel_h
            north += v.body.vn * abs(v.body.vn) / (2 * a)
            east += v.body.ve * abs(v.body.ve) / (2 * a)
        lat, lon = v.position_at(north, east)
        return self._breach_at(lat, lon, v.alt_rel)

    def _breach_at(self, lat: float, lon: float, alt_rel: float) -> str | None:
        p = self.params
        if self.geofence.empty and p["GF_MAX_HOR_DIST"] <= 0 and p["GF_MAX_VER_DIST"] <= 0:
            return None
        home = self.vehicle.home
        if not (math.isfinite(lat) and math.isfinite(lon)):
            return "no position"
        return self.geofence.breach(
            lat,
            lon,
            alt_rel,
            home=(home.lat, home.lon),
            max_hor_m=p["GF_MAX_HOR_DIST"],
            max_ver_m=p["GF_MAX_VER_DIST"],
        )
