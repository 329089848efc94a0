"""Builds the telemetry messages PX4 sends, from the vehicle's present state.

Field conventions follow PX4 (units, NaN/INT_MAX for unknown, the sensor bits of
SYS_STATUS as recorded from PX4 SITL) so MAVSDK derives the same health, armed, in-air,
flight-mode and battery values it derives from a real PX4.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import structlog

from mavlink_sim.battery import ChargeState
from mavlink_sim.commander import Commander
from mavlink_sim.dialect import MAVLinkMessage, mavlink
from mavlink_sim.mission_protocol import MissionProtocol
from mavlink_sim.mission_runner import MissionRunner
from mavlink_sim.modes import BASE_MODE_AUTO
from mavlink_sim.navigator import Navigator
from mavlink_sim.rotation import Quaternion, from_euler, wrap_pi
from mavlink_sim.vehicle import Vehicle

M = mavlink
log = structlog.get_logger()

# SYS_STATUS bits of PX4 SITL (sih quadrotor), from the recorded session.
SENSORS_PRESENT = 50348079
SENSORS_ENABLED = 50413615
SENSORS_HEALTHY = 320915519

PX4_FLIGHT_SW_VERSION = (1 << 24) | (16 << 16) | (0 << 8) | 255  # v1.16.0, release
PX4_CAPABILITIES = 59647
UINT16_MAX = 65535


@dataclass(frozen=True)
class Now:
    """The three clocks a message may carry: simulated, link (monotonic wall), Unix epoch."""

    sim: float
    link: float
    unix: float

    @property
    def boot_ms(self) -> int:
        return int(self.sim * 1000) & 0xFFFFFFFF

    @property
    def boot_us(self) -> int:
        return int(self.sim * 1e6)


class Telemetry:
    """One vehicle's message builders, keyed by MAVLink message id."""

    def __init__(
        self,
        *,
        sysid: int,
        vehicle: Vehicle,
        navigator: Navigator,
        commander: Commander,
        missions: MissionProtocol,
        runner: MissionRunner,
    ) -> None:
        self.sysid = sysid
        self.vehicle = vehicle
        self.navigator = navigator
        self.commander = commander
        self.missions = missions
        self.runner = runner
        self.build_failures = 0
        self.builders: dict[int, Callable[[Now], MAVLinkMessage]] = {
            M.MAVLINK_MSG_ID_HEARTBEAT: self.heartbeat,
            M.MAVLINK_MSG_ID_SYS_STATUS: self.sys_status,
            M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: self.extended_sys_state,
            M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self.global_position_int,
            M.MAVLINK_MSG_ID_GPS_RAW_INT: self.gps_raw_int,
            M.MAVLINK_MSG_ID_ATTITUDE: self.attitude,
            M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: self.attitude_quaternion,
            M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self.local_position_ned,
            M.MAVLINK_MSG_ID_VFR_HUD: self.vfr_hud,
            M.MAVLINK_MSG_ID_ALTITUDE: self.altitude,
            M.MAVLINK_MSG_ID_HOME_POSITION: self.home_position,
            M.MAVLINK_MSG_ID_BATTERY_STATUS: self.battery_status,
            M.MAVLINK_MSG_ID_MISSION_CURRENT: self.mission_current,
            M.MAVLINK_MSG_ID_SYSTEM_TIME: self.system_time,
            M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: self.autopilot_version,
        }

    def build(self, msg_id: int, now: Now) -> MAVLinkMessage | None:
        """The message `msg_id` now; None if there is no such message (or it cannot be built:
        counted and logged, so one bad value never stops the other streams)."""
        builder = self.builders.get(msg_id)
        if builder is None:
            return None
        try:
            return builder(now)
        except (ValueError, OverflowError, ZeroDivisionError) as exc:
            self.build_failures += 1
            if self.build_failures <= 5 or self.build_failures % 1000 == 0:
                log.warning("telemetry_build_failed", msg_id=msg_id, error=str(exc))
            return None

    # --- status -------------------------------------------------------------------------

    def heartbeat(self, now: Now) -> MAVLinkMessage:
        v = self.vehicle
        base = BASE_MODE_AUTO | (M.MAV_MODE_FLAG_SAFETY_ARMED if v.armed else 0)
        if v.motor_failed or not v.motors_ok:
            status = M.MAV_STATE_CRITICAL
        else:
            status = M.MAV_STATE_ACTIVE if v.armed else M.MAV_STATE_STANDBY
        return M.MAVLink_heartbeat_message(
            M.MAV_TYPE_QUADROTOR,
            M.MAV_AUTOPILOT_PX4,
            base,
            self.navigator.mode.custom_mode,
            status,
            3,
        )

    def health_bits(self) -> int:
        v = self.vehicle
        health = SENSORS_HEALTHY
        if not v.gps_ok:
            health &= ~(M.MAV_SYS_STATUS_SENSOR_GPS | M.MAV_SYS_STATUS_PREARM_CHECK)
        if v.motor_failed or not v.motors_ok:
            health &= ~(M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | M.MAV_SYS_STATUS_PREARM_CHECK)
        state = v.battery.charge_state(self.commander.thresholds())
        if state >= ChargeState.LOW:
            health &= ~M.MAV_SYS_STATUS_PREARM_CHECK
        if state >= ChargeState.CRITICAL:
            health &= ~M.MAV_SYS_STATUS_SENSOR_BATTERY
        return health

    def sys_status(self, now: Now) -> MAVLinkMessage:
        b = self.vehicle.battery
        return M.MAVLink_sys_status_message(
            SENSORS_PRESENT,
            SENSORS_ENABLED,
            self.health_bits(),
            100,
            round(b.voltage * 1000),
            round(b.current_a * 100),
            round(b.remaining * 100),
            0,
            0,
            0,
            0,
            0,
            0,
            0,
            0,
            1,
        )

    def landed_state(self) -> int:
        v = self.vehicle
        if v.on_ground:
            state = M.MAV_LANDED_STATE_ON_GROUND
        elif self.navigator.mode.name == "TAKEOFF":
            state = M.MAV_LANDED_STATE_TAKEOFF
        elif self.navigator.landing:
            state = M.MAV_LANDED_STATE_LANDING
        else:
            state = M.MAV_LANDED_STATE_IN_AIR
        return int(state)

    def extended_sys_state(self, now: Now) -> MAVLinkMessage:
        return M.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_UNDEFINED, self.landed_state())

    def battery_status(self, now: Now) -> MAVLinkMessage:
        b = self.vehicle.battery
        voltages = [round(b.voltage * 1000)] + [UINT16_MAX] * 9
        return M.MAVLink_battery_status_message(
            0,
            M.MAV_BATTERY_FUNCTION_ALL,
            M.MAV_BATTERY_TYPE_LIPO,
            32767,
            voltages,
            round(b.current_a * 100),
            round(b.consumed_mah),
            -1,
            round(b.remaining * 100),
            round(b.time_remaining_s()),
            int(b.charge_state(self.commander.thresholds())),
        )

    def mission_current(self, now: Now) -> MAVLinkMessage:
        count = self.missions.mission.count
        return M.MAVLink_mission_current_message(
            self.runner.current if count else 0, count or UINT16_MAX, 0, 0
        )

    def system_time(self, now: Now) -> MAVLinkMessage:
        return M.MAVLink_system_time_message(int(now.unix * 1e6), now.boot_ms)

    def autopilot_version(self, now: Now) -> MAVLinkMessage:
        custom = [0, 0, 0, 0x70, 0x76, 0x73, 0x77, 0x6D]
        uid = 0x5056_5357_0000_0000 | self.sysid  # unique per vehicle: MAVSDK keys on it
        return M.MAVLink_autopilot_version_message(
            PX4_CAPABILITIES,
            PX4_FLIGHT_SW_VERSION,
            PX4_FLIGHT_SW_VERSION,
            0x0612_00FF,
            1,
            custom,
            custom,
            [0] * 8,
            0,
            0,
            uid,
        )

    # --- position -----------------------------------------------------------------------

    def global_position_int(self, now: Now) -> MAVLinkMessage:
        v = self.vehicle
        lat, lon = v.lat_lon
        b = v.body
        hdg = round(math.degrees(v.heading) * 100) % 36000
        return M.MAVLink_global_position_int_message(
            now.boot_ms,
            round(lat * 1e7),
            round(lon * 1e7),
            round(v.alt_amsl * 1000),
            round(v.alt_rel * 1000),
            round(b.vn * 100),
            round(b.ve * 100),
            round(-b.vu * 100),
            hdg,
        )

    def gps_raw_int(self, now: Now) -> MAVLinkMessage:
        v = self.vehicle
        if not v.gps_ok:
            return M.MAVLink_gps_raw_int_message(
                now.boot_us,
                M.GPS_FIX_TYPE_NO_FIX,
                0,
                0,
                0,
                UINT16_MAX,
                UINT16_MAX,
                UINT16_MAX,
                UINT16_MAX,
                0,
                0,
                0,
                0,
                0,
                0,
                0,
            )
        lat, lon = v.lat_lon
        b = v.body
        cog = (
            round(math.degrees(math.atan2(b.ve, b.vn)) * 100) % 36000
            if b.h_speed > 0.2
            else UINT16_MAX
        )
        return M.MAVLink_gps_raw_int_message(
            now.boot_us,
            M.GPS_FIX_TYPE_3D_FIX,
            round(lat * 1e7),
            round(lon * 1e7),
            round(v.alt_amsl * 1000),
            70,
            110,
            round(b.h_speed * 100),
            cog,
            v.config.satellites,
            round(v.alt_amsl * 1000),
            900,
            1780,
            400,
            0,
            0,
        )

    def local_position_ned(self, now: Now) -> MAVLinkMessage:
        v = self.vehicle
        b = v.body
        return M.MAVLink_local_position_ned_message(
            now.boot_ms, b.north, b.east, -(b.alt - v.origin.alt), b.vn, b.ve, -b.vu
        )

    def attitude(self, now: Now) -> MAVLinkMessage:
        v = self.vehicle
        roll, pitch = v.attitude()
        return M.MAVLink_attitude_message(
            now.boot_ms, roll, pitch, wrap_pi(v.heading), 0.0, 0.0, v.yaw_rate
        )

    def attitude_quaternion(self, now: Now) -> MAVLinkMessage:
        v = self.vehicle
        roll, pitch = v.attitude()
        q = from_euler(roll, pitch, v.heading)
        return M.MAVLink_attitude_quaternion_message(
            now.boot_ms, *q, 0.0, 0.0, v.yaw_rate, [0.0] * 4
        )

    def current_quaternion(self) -> Quaternion:
        roll, pitch = self.vehicle.attitude()
        return from_euler(roll, pitch, self.vehicle.heading)

    def vfr_hud(self, now: Now) -> MAVLinkMessage:
        v = self.vehicle
        b = v.body
        throttle = 0 if not v.armed or v.on_ground else 50
        hdg = round(math.degrees(v.heading)) % 360
        return M.MAVLink_vfr_hud_message(b.h_speed, b.h_speed, hdg, throttle, v.alt_amsl, b.vu)

    def altitude(self, now: Now) -> MAVLinkMessage:
        v = self.vehicle
        return M.MAVLink_altitude_message(
            now.boot_us,
            v.alt_amsl,
            v.alt_amsl,
            v.alt_amsl - v.origin.alt,
            v.alt_rel,
            v.height,
            v.height,
        )

    def home_position(self, now: Now) -> MAVLinkMessage:
        v = self.vehicle
        h = v.home
        north, east = v.home_local()
        return M.MAVLink_home_position_message(
            round(h.lat * 1e7),
            round(h.lon * 1e7),
            round(h.alt * 1000),
            north,
            east,
            -(h.alt - v.origin.alt),
            [1.0, 0.0, 0.0, 0.0],
            0.0,
            0.0,
            0.0,
            now.boot_us,
        )
