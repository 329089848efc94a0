"""COMMAND_LONG / COMMAND_INT handling with the answers PX4 gives (sans-IO).

Each command is routed to the component it addresses: the autopilot (compid 1; broadcast
commands too), the camera (100; camera commands sent to all go there) or the gimbal
device (154); anything else is not ours. Every command gets a COMMAND_ACK from its
component, except those PX4 itself leaves unanswered (a camera-trigger command with the
trigger off). Order: a command no component handles is UNSUPPORTED; then the parameter
bounds of `bounds` are checked (DENIED, nothing changes); then the handler decides.
Results follow PX4's commander: a refused mode or arming is TEMPORARILY_REJECTED, a
malformed request DENIED, an unknown command UNSUPPORTED. A few choices PX4 leaves to its
navigator are made explicit here: a reposition off the globe is DENIED, as is a negative
speed; a reposition outside the geofence is accepted but not flown ("Reposition is outside
geofence"), as PX4's navigator does.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import structlog

from mavlink_sim import bounds
from mavlink_sim.bounds import Command, int_or_none
from mavlink_sim.camera import CAMERA_REQUESTS, LEGACY_CAMERA_REQUESTS
from mavlink_sim.commander import FORCE_MAGIC, Commander
from mavlink_sim.dialect import AUTOPILOT_COMPID, CAMERA_COMPID, MAVLinkMessage, mavlink
from mavlink_sim.events import CRITICAL, INFO, Event, StatusText
from mavlink_sim.geo import valid_lat_lon
from mavlink_sim.gimbal import GIMBAL_COMPID
from mavlink_sim.mission import RELATIVE_FRAMES
from mavlink_sim.mission_runner import MissionRunner
from mavlink_sim.modes import FlightMode, ModeRequest, decode_set_mode, pilot_mode_name
from mavlink_sim.navigator import Navigator
from mavlink_sim.payload import PayloadCommands
from mavlink_sim.streams import StreamSchedule
from mavlink_sim.telemetry import Now, Telemetry
from mavlink_sim.vehicle import Home, Vehicle

M = mavlink
log = structlog.get_logger()

Outgoing = tuple[int, MAVLinkMessage]
Output = Outgoing | Event

# Requests MAVSDK sends on its own while connecting; the reject fault leaves them alone.
HOUSEKEEPING = {
    M.MAV_CMD_REQUEST_MESSAGE,
    M.MAV_CMD_SET_MESSAGE_INTERVAL,
    M.MAV_CMD_GET_MESSAGE_INTERVAL,
    M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
    M.MAV_CMD_REQUEST_PROTOCOL_VERSION,
    *LEGACY_CAMERA_REQUESTS,
}
# Requests MAVSDK's camera plugin sends every component; the autopilot's no is routine.
CAMERA_PROBES = {
    *LEGACY_CAMERA_REQUESTS,
    M.MAV_CMD_REQUEST_VIDEO_STREAM_INFORMATION,
    M.MAV_CMD_REQUEST_VIDEO_STREAM_STATUS,
}
CAMERA_COMMANDS = {
    M.MAV_CMD_IMAGE_START_CAPTURE,
    M.MAV_CMD_IMAGE_STOP_CAPTURE,
    M.MAV_CMD_SET_CAMERA_MODE,
    *LEGACY_CAMERA_REQUESTS,
}
# Commands whose acceptance is an operator choosing the flight mode (ends a failsafe delay).
MODE_COMMANDS = {
    M.MAV_CMD_DO_SET_MODE,
    M.MAV_CMD_DO_REPOSITION,
    M.MAV_CMD_NAV_TAKEOFF,
    M.MAV_CMD_NAV_LAND,
    M.MAV_CMD_NAV_RETURN_TO_LAUNCH,
    M.MAV_CMD_MISSION_START,
}


Result = tuple[int | None, Sequence["Output | _After"]]
Handler = Callable[[Command, Now], Result]


class CommandHandler:
    """Dispatch of one vehicle's commands to its commander, navigator, camera and streams."""

    def __init__(
        self,
        *,
        sysid: int,
        vehicle: Vehicle,
        navigator: Navigator,
        commander: Commander,
        runner: MissionRunner,
        payload: PayloadCommands,
        streams: StreamSchedule,
        telemetry: Telemetry,
    ) -> None:
        self.sysid = sysid
        self.vehicle = vehicle
        self.navigator = navigator
        self.commander = commander
        self.runner = runner
        self.streams = streams
        self.telemetry = telemetry
        flight: dict[int, Handler] = {
            M.MAV_CMD_COMPONENT_ARM_DISARM: self._arm_disarm,
            M.MAV_CMD_NAV_TAKEOFF: self._takeoff,
            M.MAV_CMD_NAV_LAND: self._land,
            M.MAV_CMD_NAV_RETURN_TO_LAUNCH: self._rtl,
            M.MAV_CMD_DO_SET_MODE: self._set_mode,
            M.MAV_CMD_DO_REPOSITION: self._reposition,
            M.MAV_CMD_DO_CHANGE_SPEED: self._change_speed,
            M.MAV_CMD_MISSION_START: self._mission_start,
            M.MAV_CMD_DO_SET_MISSION_CURRENT: self._set_mission_current,
            M.MAV_CMD_DO_SET_HOME: self._set_home,
            M.MAV_CMD_DO_FLIGHTTERMINATION: self._terminate,
            M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN: self._reboot,
            M.MAV_CMD_REQUEST_MESSAGE: self._request_message,
            M.MAV_CMD_SET_MESSAGE_INTERVAL: self._set_message_interval,
            M.MAV_CMD_GET_MESSAGE_INTERVAL: self._get_message_interval,
            M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: self._capabilities,
        }
        autopilot: dict[int, Handler] = {**payload.autopilot_handlers()}
        autopilot.update(flight)
        camera: dict[int, Handler] = {**payload.camera_handlers()}
        self._components: dict[int, dict[int, Handler]] = {
            AUTOPILOT_COMPID: autopilot,
            CAMERA_COMPID: camera,
        }
        gimbal: dict[int, Handler] = {**payload.gimbal_device_handlers()}
        if gimbal:
            self._components[GIMBAL_COMPID] = gimbal

    def addressed_component(self, cmd: Command) -> int | None:
        """The component that answers: autopilot, camera, gimbal, or None (not for us)."""
        if cmd.target_system not in (self.sysid, 0):
            return None
        if cmd.target_component == 0:
            if cmd.command in CAMERA_COMMANDS or (
                cmd.command == M.MAV_CMD_REQUEST_MESSAGE
                and int_or_none(cmd.p(1)) in CAMERA_REQUESTS
            ):
                return CAMERA_COMPID
            return AUTOPILOT_COMPID
        return cmd.target_component if cmd.target_component in self._components else None

    def handle(self, cmd: Command, now: Now, *, reject: bool = False) -> list[Output]:
        """Answer one command; `reject` (fault injection) denies it without acting."""
        compid = self.addressed_component(cmd)
        if compid is None:
            return []
        if reject:
            log.info("command_rejected_by_fault", command=cmd.command)
            return [self._ack(compid, cmd, M.MAV_RESULT_DENIED)]
        handler = self._components[compid].get(cmd.command)
        if handler is None:
            # PX4's autopilot is no camera; MAVSDK probes every component and expects a no.
            if compid == AUTOPILOT_COMPID and cmd.command not in CAMERA_PROBES:
                log.warning("command_unsupported", command=cmd.command, sender=cmd.sender)
            return [self._ack(compid, cmd, M.MAV_RESULT_UNSUPPORTED)]
        refusal = bounds.refusal(cmd.command, cmd.params)
        if refusal is not None:
            log.warning("command_refused", command=cmd.command, reason=refusal, sender=cmd.sender)
            return [self._ack(compid, cmd, M.MAV_RESULT_DENIED)]
        result, extra = handler(cmd, now)
        if result is None:
            return []
        if result != M.MAV_RESULT_ACCEPTED:
            # MAVSDK asks every component for what it may have; those noes are routine.
            routine = cmd.command in HOUSEKEEPING and result == M.MAV_RESULT_UNSUPPORTED
            (log.debug if routine else log.info)(
                "command_refused", command=cmd.command, result=result, params=cmd.params
            )
        elif cmd.command in MODE_COMMANDS:
            self.commander.operator_mode_change()
        ack = self._ack(compid, cmd, result)
        # Messages a request asked for go out before its ACK, as PX4 orders them.
        before: list[Output] = [o for o in extra if isinstance(o, tuple)]
        after: list[Output] = [
            o.outgoing if isinstance(o, _After) else o for o in extra if not isinstance(o, tuple)
        ]
        return [*before, ack, *after]

    def _ack(self, compid: int, cmd: Command, result: int) -> Outgoing:
        return compid, M.MAVLink_command_ack_message(
            cmd.command, result, 0, 0, cmd.sender[0], cmd.sender[1]
        )

    # --- flight -------------------------------------------------------------------------

    def _arm_disarm(self, cmd: Command, now: Now) -> Result:
        action, magic = int_or_none(cmd.p(1)), int_or_none(cmd.p(2))
        forced = magic == FORCE_MAGIC
        if action == 1:
            return self.commander.arm(now.link, forced=forced)
        if action == 0:
            return self.commander.disarm(forced=forced)
        return M.MAV_RESULT_UNSUPPORTED, [
            StatusText(CRITICAL, f"Unsupported ARM_DISARM param: {cmd.p(1):.3f}")
        ]

    def _takeoff(self, cmd: Command, now: Now) -> Result:
        alt = cmd.p(7)
        ok, events = self.navigator.takeoff(alt if math.isfinite(alt) else None)
        return _accepted(ok, events)

    def _land(self, cmd: Command, now: Now) -> Result:
        ok, events = self.navigator.set_mode(FlightMode.LAND)
        if ok:
            events.append(StatusText(INFO, "Landing at current position"))
        return _accepted(ok, events)

    def _rtl(self, cmd: Command, now: Now) -> Result:
        ok, events = self.navigator.set_mode(FlightMode.RTL)
        if ok:
            events.insert(0, StatusText(INFO, "Returning to launch"))
        return _accepted(ok, events)

    def _set_mode(self, cmd: Command, now: Now) -> Result:
        kind, mode = decode_set_mode(cmd.p(1), cmd.p(2), cmd.p(3))
        if kind is ModeRequest.NEEDS_PILOT:
            name = pilot_mode_name(cmd.p(2))
            return M.MAV_RESULT_TEMPORARILY_REJECTED, [
                StatusText(
                    CRITICAL,
                    f"Switching to {name} is currently not possible: no manual control input",
                )
            ]
        if kind is ModeRequest.UNKNOWN or mode is None:
            if all(math.isfinite(cmd.p(i)) and 0 <= cmd.p(i) <= 255 for i in (1, 2, 3)):
                if int(cmd.p(2)) == 4:
                    return M.MAV_RESULT_TEMPORARILY_REJECTED, [
                        StatusText(CRITICAL, "Unsupported auto mode")
                    ]
                # PX4 leaves its mode unchanged and still ACKs an unknown main mode as accepted.
                log.warning("set_mode_unknown", params=cmd.params[:3])
                return M.MAV_RESULT_ACCEPTED, []
            return M.MAV_RESULT_DENIED, []
        ok, events = self.navigator.set_mode(mode)
        if not ok:
            return M.MAV_RESULT_TEMPORARILY_REJECTED, events
        # PX4 acknowledges a mode change twice (commander and navigator both answer).
        duplicate = (
            AUTOPILOT_COMPID,
            M.MAVLink_command_ack_message(
                cmd.command, M.MAV_RESULT_ACCEPTED, 0, 0, cmd.sender[0], cmd.sender[1]
            ),
        )
        return M.MAV_RESULT_ACCEPTED, [*events, _After(duplicate)]

    def _reposition(self, cmd: Command, now: Now) -> Result:
        flags = int_or_none(cmd.p(2))
        if flags is None or flags & 1 == 0 or flags & ~1:
            return M.MAV_RESULT_UNSUPPORTED, []
        v = self.vehicle
        lat, lon = cmd.p(5), cmd.p(6)
        target = self.navigator.target()
        keep_alt = target[2] if target else v.alt_amsl
        if math.isnan(lat) and math.isnan(lon):
            lat, lon = v.position_at(*target[:2]) if target else v.lat_lon
        if not valid_lat_lon(lat, lon):
            return M.MAV_RESULT_DENIED, []
        alt = cmd.p(7)
        if not math.isfinite(alt):
            alt = keep_alt
        elif cmd.frame in RELATIVE_FRAMES:
            alt += v.home.alt
        requested = cmd.p(1)
        if requested < 0 and requested != -1:
            return M.MAV_RESULT_DENIED, []
        if not self.commander.fence_allows(lat, lon, alt - v.home.alt):
            # PX4's commander takes the command (and the mode); its navigator flies nothing.
            events: list[Output | _After] = [StatusText(CRITICAL, "Reposition is outside geofence")]
            if self.navigator.mode is not FlightMode.HOLD:
                events.extend(self.navigator.set_mode(FlightMode.HOLD)[1])
            return M.MAV_RESULT_ACCEPTED, events
        # NaN or -1: the cruise speed of HOLD (see Navigator.reposition).
        speed = requested if math.isfinite(requested) and requested > 0 else None
        # PX4 (and MAVSDK, which sends it) take this yaw in radians, unlike the MAVLink text.
        yaw = cmd.p(4) if math.isfinite(cmd.p(4)) else None
        north, east = v.local(lat, lon)
        ok = self.navigator.reposition(north, east, max(alt, v.ground_alt), speed, yaw)
        return _accepted(ok, [])

    def _change_speed(self, cmd: Command, now: Now) -> Result:
        speed = cmd.p(2)
        if speed in (-1.0, -2.0):
            self.navigator.set_speed(self.navigator.params["MPC_XY_CRUISE"])
            return M.MAV_RESULT_ACCEPTED, []
        if not math.isfinite(speed) or speed <= 0:
            return M.MAV_RESULT_DENIED, []
        self.navigator.set_speed(min(speed, self.navigator.params["MPC_XY_VEL_MAX"]))
        return M.MAV_RESULT_ACCEPTED, []

    def _mission_start(self, cmd: Command, now: Now) -> Result:
        if not self.runner.valid:
            return M.MAV_RESULT_DENIED, [
                StatusText(CRITICAL, "Mission start denied! No valid mission")
            ]
        first = cmd.p(1)
        if not (math.isfinite(first) and -1 <= first < self.runner.plan.count):
            return M.MAV_RESULT_DENIED, []
        events: list[Output] = []
        if first >= 0:
            events.extend(self.runner.set_current(int(first)))
        ok, mode_events = self.navigator.set_mode(FlightMode.MISSION)
        events.extend(mode_events)
        if not ok:
            return M.MAV_RESULT_TEMPORARILY_REJECTED, events
        result, arm_events = self.commander.arm(now.link)
        events.extend(arm_events)
        return (
            M.MAV_RESULT_ACCEPTED
            if result == M.MAV_RESULT_ACCEPTED
            else M.MAV_RESULT_TEMPORARILY_REJECTED
        ), events

    def _set_mission_current(self, cmd: Command, now: Now) -> Result:
        seq = cmd.p(1)
        if seq == -1:
            return M.MAV_RESULT_ACCEPTED, []
        if not (math.isfinite(seq) and 0 <= seq < self.runner.plan.count):
            return M.MAV_RESULT_DENIED, []
        return M.MAV_RESULT_ACCEPTED, list(self.runner.set_current(int(seq)))

    def _set_home(self, cmd: Command, now: Now) -> Result:
        v = self.vehicle
        if cmd.p(1) > 0.5:
            lat, lon = v.lat_lon
            v.set_home(Home(lat, lon, v.alt_amsl))
            return M.MAV_RESULT_ACCEPTED, []
        lat, lon, alt = cmd.p(5), cmd.p(6), cmd.p(7)
        if not (valid_lat_lon(lat, lon) and math.isfinite(alt)):
            return M.MAV_RESULT_DENIED, []
        v.set_home(Home(lat, lon, alt))
        return M.MAV_RESULT_ACCEPTED, []

    def _terminate(self, cmd: Command, now: Now) -> Result:
        if not (cmd.p(1) > 0.5) or not self.vehicle.armed:
            return M.MAV_RESULT_DENIED, []
        return self.commander.disarm(forced=True, reason="flight termination")

    def _reboot(self, cmd: Command, now: Now) -> Result:
        return (M.MAV_RESULT_ACCEPTED if cmd.p(1) == 0 else M.MAV_RESULT_DENIED), []

    # --- messages and streams -----------------------------------------------------------

    def _request_message(self, cmd: Command, now: Now) -> Result:
        msg_id = int_or_none(cmd.p(1))
        if msg_id is None or msg_id < 0:
            return M.MAV_RESULT_DENIED, []
        msg = self.telemetry.build(msg_id, now)
        if msg is None:
            return M.MAV_RESULT_UNSUPPORTED, []
        return M.MAV_RESULT_ACCEPTED, [(AUTOPILOT_COMPID, msg)]

    def _set_message_interval(self, cmd: Command, now: Now) -> Result:
        msg_id = int_or_none(cmd.p(1))
        if msg_id is None:
            return M.MAV_RESULT_DENIED, []
        if not self.streams.knows(msg_id):
            return M.MAV_RESULT_UNSUPPORTED, []
        ok = self.streams.set_interval(msg_id, cmd.p(2), now.link)
        return (M.MAV_RESULT_ACCEPTED if ok else M.MAV_RESULT_DENIED), []

    def _get_message_interval(self, cmd: Command, now: Now) -> Result:
        msg_id = int_or_none(cmd.p(1))
        if msg_id is None:
            return M.MAV_RESULT_DENIED, []
        reply = M.MAVLink_message_interval_message(msg_id, self.streams.interval_us(msg_id))
        return M.MAV_RESULT_ACCEPTED, [(AUTOPILOT_COMPID, reply)]

    def _capabilities(self, cmd: Command, now: Now) -> Result:
        return M.MAV_RESULT_ACCEPTED, [(AUTOPILOT_COMPID, self.telemetry.autopilot_version(now))]


@dataclass(frozen=True)
class _After:
    """A message that must follow the ACK (PX4's second ACK of a mode change)."""

    outgoing: Outgoing


def _accepted(ok: bool, events: list[Event]) -> Result:
    outputs: list[Output | _After] = list(events)
    return (M.MAV_RESULT_ACCEPTED if ok else M.MAV_RESULT_TEMPORARILY_REJECTED), outputs

