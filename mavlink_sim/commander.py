"""Arming, auto-disarm and failsafes: PX4's commander for the stub vehicle (sans-IO).

Clocks: what the airframe does runs on simulated time (landing, battery); what waits for
the ground link (datalink loss, the preflight auto-disarm that waits for a takeoff command)
runs on link time, the wall clock MAVSDK also uses, so time acceleration cannot make the
vehicle give up on a ground station that is merely answering at human speed.
"""

from __future__ import annotations

from mavlink_sim.battery import ChargeState, Thresholds
from mavlink_sim.dialect import mavlink
from mavlink_sim.events import CRITICAL, EMERGENCY, INFO, WARNING, Event, StatusText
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

    def heard_gcs(self, link_now: float) -> list[Event]:
        self.last_gcs_heartbeat = link_now
        if self.datalink_lost:
            self.datalink_lost = False
            return [StatusText(INFO, "Data link regained")]
        return []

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
        if self.last_gcs_heartbeat is None or self.datalink_lost:
            return []
        if link_now - self.last_gcs_heartbeat < self.params["COM_DL_LOSS_T"]:
            return []
        self.datalink_lost = True
        events: list[Event] = [StatusText(CRITICAL, "Connection to ground station lost")]
        action = self.params.get_int("NAV_DLL_ACT")
        v = self.vehicle
        if v.armed and not v.on_ground:
            target = {1: FlightMode.HOLD, 2: FlightMode.RTL, 3: FlightMode.LAND}.get(action)
            if target is not None:
                events.append(
                    StatusText(CRITICAL, f"Failsafe activated: datalink lost, {target.name}")
                )
                events.extend(self.navigator.force(target))
        return events
