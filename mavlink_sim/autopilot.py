"""One stub vehicle as a sans-IO connection: decoded MAVLink and clock readings in, MAVLink
messages (with the sending component) out. Like h11's Connection it owns no socket and no
timer; the endpoint feeds it and sends what it returns.

Components of one vehicle (system id instance+1): the autopilot (1) with its camera trigger
and gimbal manager, the camera (100) and the gimbal device (154, unless built without one).
A mission's payload items (image capture, camera trigger, gimbal pitch/yaw) run as commands
the autopilot sends itself; for a mission, the autopilot holds gimbal control, as PX4 does.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import structlog

from mavlink_sim.bounds import Command
from mavlink_sim.camera import Camera, Pose, image_captured
from mavlink_sim.commander import Commander
from mavlink_sim.commands import HOUSEKEEPING, CommandHandler, Outgoing, Output
from mavlink_sim.dialect import AUTOPILOT_COMPID, CAMERA_COMPID, MAVLinkMessage, mavlink
from mavlink_sim.events import (
    CaptureRequested,
    MissionCommand,
    MissionCurrentChanged,
    MissionCurrentRequested,
    MissionItemReached,
    MissionReplaced,
    StatusText,
)
from mavlink_sim.faults import ActiveFaults, FaultSchedule, FaultSpec
from mavlink_sim.geofence import Geofence, areas_from_items
from mavlink_sim.gimbal import GIMBAL_COMPID, Gimbal
from mavlink_sim.mission_protocol import MissionProtocol
from mavlink_sim.modes import FlightMode
from mavlink_sim.navigator import Navigator
from mavlink_sim.params import ParamProtocol, ParamStore
from mavlink_sim.payload import PayloadCommands
from mavlink_sim.rotation import from_euler, multiply
from mavlink_sim.snapshot import vehicle_state
from mavlink_sim.streams import PROFILES, StreamSchedule, Ticker, profile_rates, wall_rate
from mavlink_sim.telemetry import Now, Telemetry
from mavlink_sim.trigger import CameraTrigger
from mavlink_sim.vehicle import Home, Vehicle, VehicleConfig
from survey.camera import CameraModel

M = mavlink
CONTROL_STEP_S = 0.1
REACHED_REPEATS = 10
PARAM_MESSAGES = {"PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"}
HEARTBEAT_HZ = 1.0
GIMBAL_ATTITUDE_HZ = 10.0
GIMBAL_STATUS_HZ = 1.0


def send_rate_hz(profile: str, speedup: float, *, gimbal: bool = True) -> float:
    """Datagrams per second one vehicle sends while hovering: the autopilot's streams, the
    camera's heartbeat and, with a gimbal, its status, heartbeat and attitude."""
    rates = [HEARTBEAT_HZ]
    if gimbal:
        rates += [GIMBAL_STATUS_HZ, HEARTBEAT_HZ, GIMBAL_ATTITUDE_HZ]
    return (sum(profile_rates(PROFILES[profile], speedup))
            + sum(wall_rate(hz, speedup) for hz in rates))


class Autopilot:
    """A PX4-like autopilot (compid 1) with its camera and gimbal for instance `instance`."""

    def __init__(
        self,
        instance: int,
        home: Home,
        *,
        speedup: float = 1.0,
        profile: str = "px4",
        params: dict[str, float] | None = None,
        config: VehicleConfig | None = None,
        faults: list[FaultSpec] | None = None,
        camera: CameraModel | None = None,
        gimbal: bool = True,
    ) -> None:
        self.instance = instance
        self.sysid = instance + 1
        self.speedup = speedup
        self.log = structlog.get_logger().bind(drone_id=f"stub-{instance}", sysid=self.sysid)
        config = config or VehicleConfig()
        if params and "BAT1_CAPACITY" in params:  # the pack is what the parameter says
            pack = replace(config.battery, capacity_mah=params["BAT1_CAPACITY"])
            config = replace(config, battery=pack)
        self.vehicle = Vehicle(home, config)
        self.params = ParamStore(
            {"BAT1_CAPACITY": config.battery.capacity_mah, **(params or {})}
        )
        self.params.set("MAV_SYS_ID", self.sysid)
        self.navigator = Navigator(self.vehicle, self.params)
        self.runner = self.navigator.runner
        self.commander = Commander(self.vehicle, self.navigator, self.params)
        self.navigator.feasibility = self.commander.mission_outside_fence
        self.missions = MissionProtocol(self.sysid)
        self.param_protocol = ParamProtocol(self.params, self.sysid)
        self.camera = Camera(camera)
        self.trigger = CameraTrigger(self.params)
        self.gimbal = Gimbal(self.sysid) if gimbal else None
        self.payload = PayloadCommands(
            camera=self.camera, trigger=self.trigger, gimbal=self.gimbal, vehicle=self.vehicle
        )
        self.telemetry = Telemetry(
            sysid=self.sysid,
            vehicle=self.vehicle,
            navigator=self.navigator,
            commander=self.commander,
            missions=self.missions,
            runner=self.runner,
        )
        self.streams = StreamSchedule(PROFILES[profile], speedup)
        self._tickers: list[tuple[Ticker, int, Any]] = [
            (Ticker(HEARTBEAT_HZ, speedup), CAMERA_COMPID, lambda now: self.camera.heartbeat())
        ]
        if self.gimbal is not None:
            self._add_gimbal(self.gimbal)
        self.commands = CommandHandler(
            sysid=self.sysid,
            vehicle=self.vehicle,
            navigator=self.navigator,
            commander=self.commander,
            runner=self.runner,
            payload=self.payload,
            streams=self.streams,
            telemetry=self.telemetry,
        )
        self.faults = FaultSchedule([f for f in faults or [] if f.instance in (None, instance)])
        self.active = ActiveFaults()
        self.airborne_since: float | None = None
        self.bad_frames = 0
        self.swaps = 0
        self._own_components = {
            (self.sysid, c) for c in (AUTOPILOT_COMPID, CAMERA_COMPID, GIMBAL_COMPID)
        }
        self._last_sim: float | None = None
        self._last_mode = self.navigator.mode
        self._reached = -1
        self._reached_repeats = REACHED_REPEATS

    def _add_gimbal(self, gimbal: Gimbal) -> None:
        v = self.vehicle
        self.telemetry.builders[M.MAVLINK_MSG_ID_GIMBAL_MANAGER_INFORMATION] = (
            lambda now: gimbal.manager_information(now.boot_ms)
        )
        self.telemetry.builders[M.MAVLINK_MSG_ID_GIMBAL_MANAGER_STATUS] = (
            lambda now: gimbal.manager_status(now.boot_ms)
        )
        self.streams.add(M.MAVLINK_MSG_ID_GIMBAL_MANAGER_STATUS, GIMBAL_STATUS_HZ)
        self._tickers += [
            (Ticker(HEARTBEAT_HZ, self.speedup), GIMBAL_COMPID, lambda now: gimbal.heartbeat()),
            (
                Ticker(GIMBAL_ATTITUDE_HZ, self.speedup),
                GIMBAL_COMPID,
                lambda now: gimbal.attitude_status(now.boot_ms, v.heading, v.yaw_rate),
            ),
        ]

    # --- inputs -------------------------------------------------------------------------

    def link_up(self, now: Now) -> bool:
        return self.active.link_up(now.link)

    def receive(self, msg: MAVLinkMessage, sender: tuple[int, int], now: Now) -> list[Outgoing]:
        """Handle one decoded message from `sender` (sysid, compid)."""
        if not self.link_up(now) or sender in self._own_components:
            return []  # our own datagrams echoed back; a companion (same sysid) is welcome
        kind = msg.get_type()
        out: list[Output] = []
        if kind == "HEARTBEAT":
            out.extend(self.commander.heard_heartbeat(msg.type, now.link))
        elif self.missions.handles(kind):
            out.extend(self._from_autopilot(self.missions.handle(msg, sender, now.link)))
        elif kind in PARAM_MESSAGES:
            out.extend((AUTOPILOT_COMPID, m) for m in self.param_protocol.handle(msg))
        elif kind in ("COMMAND_LONG", "COMMAND_INT"):
            out.extend(self._command(Command.from_message(msg, sender), now))
        elif kind == "GIMBAL_MANAGER_SET_ATTITUDE" and msg.target_system in (self.sysid, 0):
            self.payload.set_attitude(msg, sender)
        elif kind == "TIMESYNC" and msg.tc1 == 0:
            out.append((AUTOPILOT_COMPID, M.MAVLink_timesync_message(int(now.sim * 1e9), msg.ts1)))
        elif kind == "PING" and msg.target_system == 0:
            out.append((AUTOPILOT_COMPID, M.MAVLink_ping_message(msg.time_usec, msg.seq, *sender)))
        elif kind == "BAD_DATA":
            self.note_bad_frame(getattr(msg, "reason", "undecodable"))
        return self._emit(out, now)

    def note_bad_frame(self, reason: str) -> None:
        self.bad_frames += 1
        if self.bad_frames <= 5 or self.bad_frames % 100 == 0:
            self.log.warning("mavlink_frame_rejected", reason=reason, total=self.bad_frames)

    def _command(self, cmd: Command, now: Now) -> list[Output]:
        reject = False
        if (
            cmd.command not in HOUSEKEEPING
            and self.active.reject_remaining > 0
            and (self.commands.addressed_component(cmd) is not None)
        ):
            self.active.reject_remaining -= 1
            reject = True
        return self.commands.handle(cmd, now, reject=reject)

    # --- time ---------------------------------------------------------------------------

    def tick(self, now: Now) -> list[Outgoing]:
        """Advance to `now`: fly, run timers and faults, and send the streams that are due."""
        out: list[Output] = []
        if not self.active.crashed:
            for spec in self.faults.due(now.sim, self.airborne_since):
                out.extend(self._apply(spec, now))
        if self.active.crashed:
            return []
        if self.active.gps_restore_at is not None and now.sim >= self.active.gps_restore_at:
            self.active.gps_restore_at = None
            out.extend(self.commander.gps_restored())
        out.extend(self._fly(now))
        out.extend(self._from_autopilot(self.missions.tick(now.link)))
        # Events first: they update what the streams report (the last reached item above all).
        sent = self._emit(out, now)
        return sent + self._emit(self._streams(now), now)

    def _fly(self, now: Now) -> list[Output]:
        last = now.sim if self._last_sim is None else self._last_sim
        self._last_sim = now.sim
        remaining = max(0.0, now.sim - last)
        out: list[Output] = []
        t = last
        while remaining > 1e-9:
            dt = min(CONTROL_STEP_S, remaining)
            remaining -= dt
            setpoint, events = self.navigator.update(dt)
            out.extend(events)
            start = (self.vehicle.body.north, self.vehicle.body.east, self.vehicle.body.alt)
            happened = self.vehicle.step(dt, setpoint)
            if self.gimbal is not None:
                self.gimbal.step(dt, self.vehicle.heading)
            if "takeoff" in happened and self.airborne_since is None:
                self.airborne_since = t + dt
            out.extend(self._triggered(start, t, t + dt, now))
            out.extend(self.commander.on_vehicle_events(happened))
            out.extend(self.commander.update(dt, now.link))
            t += dt
        for _ in range(self.camera.due(now.sim)):
            out.append(CaptureRequested("interval"))
        return out

    def _triggered(
        self, start: tuple[float, float, float], t0: float, t1: float, now: Now
    ) -> list[Output]:
        """Each trigger shot of this control step, as PX4 reports it: CAMERA_TRIGGER and
        CAMERA_IMAGE_CAPTURED from the autopilot (index = trigger sequence, no file), then
        the camera's own exposure and CAMERA_IMAGE_CAPTURED from compid 100."""
        b = self.vehicle.body
        out: list[Output] = []
        for s in self.trigger.update((start[0], start[1]), (b.north, b.east), t0, t1):
            north, east = start[0] + s * (b.north - start[0]), start[1] + s * (b.east - start[1])
            alt = start[2] + s * (b.alt - start[2])
            t = t0 + s * (t1 - t0)
            pose = self.pose(now, north=north, east=east, alt=alt, sim_time=t)
            seq = self.trigger.next_seq()
            out.append((AUTOPILOT_COMPID, M.MAVLink_camera_trigger_message(int(t * 1e6), seq)))
            out.append((AUTOPILOT_COMPID, image_captured(pose, seq)))  # PX4's camera_feedback
            out.append(CaptureRequested("trigger", pose))
        return out

    def pose(
        self,
        now: Now,
        *,
        north: float | None = None,
        east: float | None = None,
        alt: float | None = None,
        sim_time: float | None = None,
    ) -> Pose:
        """The camera's pose: where the vehicle is (or was earlier in this step), and the
        vehicle's attitude, or with a gimbal its heading and the gimbal's attitude."""
        v = self.vehicle
        b = v.body
        lat, lon = v.position_at(
            b.north if north is None else north, b.east if east is None else east
        )
        alt_amsl = b.alt if alt is None else alt
        if self.gimbal is not None:
            q = multiply(from_euler(0.0, 0.0, v.heading), self.gimbal.quaternion())
        else:
            q = self.telemetry.current_quaternion()
        t = now.sim if sim_time is None else sim_time
        boot_ms = int(t * 1000) & 0xFFFFFFFF
        unix = now.unix - (now.sim - t) / max(self.speedup, 1e-9)
        return Pose(lat, lon, alt_amsl, alt_amsl - v.home.alt, q, boot_ms, unix)

    def _streams(self, now: Now) -> list[Output]:
        out: list[Output] = []
        for msg_id in self.streams.due(now.link):
            msg = self.telemetry.build(msg_id, now)
            if msg is not None:
                out.append((AUTOPILOT_COMPID, msg))
            if (
                msg_id == M.MAVLINK_MSG_ID_MISSION_CURRENT
                and self._reached >= 0
                and (self._reached_repeats < REACHED_REPEATS and self.missions.mission.count)
            ):
                # PX4 repeats the last MISSION_ITEM_REACHED with its 1 Hz MISSION_CURRENT.
                self._reached_repeats += 1
                out.append(
                    (AUTOPILOT_COMPID, M.MAVLink_mission_item_reached_message(self._reached))
                )
        for ticker, compid, build in self._tickers:
            if ticker.due(now.link):
                out.append((compid, build(now)))
        return out

    # --- events to messages -------------------------------------------------------------

    def _from_autopilot(self, outputs: list[Any]) -> list[Output]:
        return [(AUTOPILOT_COMPID, o) if isinstance(o, M.MAVLink_message) else o for o in outputs]

    def _emit(self, outputs: list[Output], now: Now) -> list[Outgoing]:
        sent: list[Outgoing] = []
        queue = list(outputs)
        while queue:
            item = queue.pop(0)
            if isinstance(item, tuple):
                sent.append(item)
            elif isinstance(item, StatusText):
                text = (item.text + "\t").encode()[:50]
                sent.append((AUTOPILOT_COMPID, M.MAVLink_statustext_message(item.severity, text)))
                self.log.info("statustext", text=item.text, severity=item.severity)
            elif isinstance(item, MissionReplaced):
                self._mission_replaced(item, now, sent)
            elif isinstance(item, MissionCurrentRequested):
                queue[:0] = self.runner.set_current(item.seq)
            elif isinstance(item, MissionCurrentChanged):
                self.missions.set_current(item.seq)
                sent.append((AUTOPILOT_COMPID, self.telemetry.mission_current(now)))
            elif isinstance(item, MissionItemReached):
                self._reached, self._reached_repeats = item.seq, 0
                sent.append((AUTOPILOT_COMPID, M.MAVLink_mission_item_reached_message(item.seq)))
            elif isinstance(item, CaptureRequested):
                pose = item.pose or self.pose(now)
                sent.append((CAMERA_COMPID, self.camera.capture(pose)))
            elif isinstance(item, MissionCommand):
                own = (self.sysid, AUTOPILOT_COMPID)
                cmd = Command(item.command, item.params, None, self.sysid, AUTOPILOT_COMPID, own)
                answer = self.commands.handle(cmd, now)
                queue[:0] = [o for o in answer if not _is_ack(o)]
        sent.extend(self._gimbal_for_missions(now))
        return sent if self.link_up(now) else []

    def _gimbal_for_missions(self, now: Now) -> list[Outgoing]:
        """PX4's navigator takes gimbal control when a mission starts (its gimbal items are
        then obeyed) and gives it back when the mission mode is left."""
        mode, before = self.navigator.mode, self._last_mode
        self._last_mode = mode
        gimbal = self.gimbal
        if gimbal is None or mode is before:
            return []
        own = (self.sysid, AUTOPILOT_COMPID)
        if mode is FlightMode.MISSION:
            gimbal.primary = own
        elif before is FlightMode.MISSION and gimbal.primary == own:
            gimbal.primary = (0, 0)
        else:
            return []
        return [(AUTOPILOT_COMPID, gimbal.manager_status(now.boot_ms))]

    def _mission_replaced(self, item: MissionReplaced, now: Now, sent: list[Outgoing]) -> None:
        plan = self.missions.plans[item.mission_type]
        if item.mission_type == M.MAV_MISSION_TYPE_MISSION:
            self.navigator.load_mission(plan)
            self._reached, self._reached_repeats = -1, REACHED_REPEATS
            sent.append((AUTOPILOT_COMPID, self.telemetry.mission_current(now)))
        elif item.mission_type == M.MAV_MISSION_TYPE_FENCE:
            self.commander.geofence = Geofence(areas_from_items(plan.items))
        elif item.mission_type == M.MAV_MISSION_TYPE_RALLY:
            self.navigator.rally_points = tuple((it.x, it.y) for it in plan.items)

    # --- the ground crew ----------------------------------------------------------------

    def swap_refusal(self) -> str | None:
        """Why the battery cannot be swapped now (only landed and disarmed), or None."""
        v = self.vehicle
        if self.active.crashed:
            return "the vehicle has crashed"
        if not v.on_ground:
            return "the vehicle is in the air"
        if v.armed:
            return "the vehicle is armed"
        return None

    def swap_battery(self, now: Now) -> str | None:
        """Put in a full battery (a hot swap: the autopilot keeps running, its link too);
        the reason when it cannot be done."""
        refusal = self.swap_refusal()
        if refusal is not None:
            return refusal
        v = self.vehicle
        v.battery.replace()
        v.motors_ok = True
        self.commander.battery_swapped()
        self.swaps += 1
        self.log.info("battery_swapped", swaps=self.swaps, sim_time=round(now.sim, 2))
        return None

    # --- faults -------------------------------------------------------------------------

    def inject(self, spec: FaultSpec, now: Now) -> list[Outgoing]:
        """Apply a fault now, or schedule it when it has a trigger."""
        if spec.trigger is not None:
            self.faults.add(spec)
            self.log.info("fault_scheduled", fault=spec.describe())
            return []
        return self._emit(self._apply(spec, now), now)

    def _apply(self, spec: FaultSpec, now: Now) -> list[Output]:
        self.log.warning("fault_injected", fault=spec.describe(), sim_time=round(now.sim, 2))
        return list(self.active.apply(spec, now.sim, now.link, self.vehicle, self.commander))

    def clear(self, kind: str, now: Now) -> list[Outgoing]:
        """End a lasting fault early: link-loss, gps-loss, reject, or all of them."""
        return self._emit(list(self.active.clear(kind, self.commander)), now)

    # --- inspection ---------------------------------------------------------------------

    @property
    def last_reached(self) -> int:
        """The last mission item reached (-1: none since the plan was loaded)."""
        return self._reached

    def snapshot(self, now: Now) -> dict[str, Any]:
        """The vehicle's state as plain data (the control channel's `state` answer)."""
        return vehicle_state(self, now)


def _is_ack(output: Output) -> bool:
    return isinstance(output, tuple) and output[1].get_type() == "COMMAND_ACK"
