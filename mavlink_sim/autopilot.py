"""One stub vehicle as a sans-IO connection: decoded MAVLink and clock readings in, MAVLink
messages (with the sending component) out. Like h11's Connection it owns no socket and no
timer; the endpoint feeds it and sends what it returns.
"""

from __future__ import annotations

import math
from typing import Any

import structlog

from mavlink_sim.camera import Camera
from mavlink_sim.commander import Commander
from mavlink_sim.commands import HOUSEKEEPING, Command, CommandHandler, Outgoing, Output
from mavlink_sim.dialect import AUTOPILOT_COMPID, CAMERA_COMPID, MAVLinkMessage, mavlink
from mavlink_sim.events import (
    CaptureRequested,
    MissionCurrentChanged,
    MissionCurrentRequested,
    MissionItemReached,
    MissionReplaced,
    StatusText,
)
from mavlink_sim.faults import FaultSchedule, FaultSpec
from mavlink_sim.mission_protocol import MissionProtocol
from mavlink_sim.navigator import Navigator
from mavlink_sim.params import ParamProtocol, ParamStore
from mavlink_sim.streams import PROFILES, StreamSchedule, wall_rate
from mavlink_sim.telemetry import Now, Telemetry
from mavlink_sim.vehicle import Home, Vehicle, VehicleConfig

M = mavlink
CONTROL_STEP_S = 0.1
REACHED_REPEATS = 10
PARAM_MESSAGES = {"PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"}


class Autopilot:
    """A PX4-like autopilot (compid 1) with its camera (compid 100) for instance `instance`."""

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
    ) -> None:
        self.instance = instance
        self.sysid = instance + 1
        self.speedup = speedup
        self.log = structlog.get_logger().bind(drone_id=f"stub-{instance}", sysid=self.sysid)
        self.params = ParamStore(params)
        self.params.set("MAV_SYS_ID", self.sysid)
        self.vehicle = Vehicle(home, config)
        self.navigator = Navigator(self.vehicle, self.params)
        self.runner = self.navigator.runner
        self.commander = Commander(self.vehicle, self.navigator, self.params)
        self.missions = MissionProtocol(self.sysid)
        self.param_protocol = ParamProtocol(self.params, self.sysid)
        self.camera = Camera()
        self.telemetry = Telemetry(
            sysid=self.sysid,
            vehicle=self.vehicle,
            navigator=self.navigator,
            commander=self.commander,
            missions=self.missions,
            runner=self.runner,
        )
        self.streams = StreamSchedule(PROFILES[profile], speedup)
        self.commands = CommandHandler(
            sysid=self.sysid,
            vehicle=self.vehicle,
            navigator=self.navigator,
            commander=self.commander,
            runner=self.runner,
            camera=self.camera,
            streams=self.streams,
            telemetry=self.telemetry,
        )
        self.faults = FaultSchedule([f for f in faults or [] if f.instance in (None, instance)])
        self.crashed = False
        self.link_down_until = -math.inf
        self.reject_remaining = 0
        self.gps_restore_at: float | None = None
        self.airborne_since: float | None = None
        self.bad_frames = 0
        self._own_components = {(self.sysid, AUTOPILOT_COMPID), (self.sysid, CAMERA_COMPID)}
        self._last_sim: float | None = None
        self._reached = -1
        self._reached_repeats = REACHED_REPEATS
        self._camera_hb_next = 0.0

    # --- inputs -------------------------------------------------------------------------

    def link_up(self, now: Now) -> bool:
        return not self.crashed and now.link >= self.link_down_until

    def receive(self, msg: MAVLinkMessage, sender: tuple[int, int], now: Now) -> list[Outgoing]:
        """Handle one decoded message from `sender` (sysid, compid)."""
        if not self.link_up(now) or sender in self._own_components:
            return []  # our own datagrams echoed back; a companion (same sysid) is welcome
        kind = msg.get_type()
        out: list[Output] = []
        if kind == "HEARTBEAT":
            out.extend(self.commander.heard_gcs(now.link))
        elif self.missions.handles(kind):
            out.extend(self._from_autopilot(self.missions.handle(msg, sender, now.link)))
        elif kind in PARAM_MESSAGES:
            out.extend((AUTOPILOT_COMPID, m) for m in self.param_protocol.handle(msg))
        elif kind in ("COMMAND_LONG", "COMMAND_INT"):
            out.extend(self._command(Command.from_message(msg, sender), now))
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
            and self.reject_remaining > 0
            and (self.commands.addressed_component(cmd) is not None)
        ):
            self.reject_remaining -= 1
            reject = True
        return self.commands.handle(cmd, now, reject=reject)

    # --- time ---------------------------------------------------------------------------

    def tick(self, now: Now) -> list[Outgoing]:
        """Advance to `now`: fly, run timers and faults, and send the streams that are due."""
        out: list[Output] = []
        if not self.crashed:
            for spec in self.faults.due(now.sim, self.airborne_since):
                out.extend(self._apply(spec, now))
        if self.crashed:
            return []
        if self.gps_restore_at is not None and now.sim >= self.gps_restore_at:
            self.gps_restore_at = None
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
        while remaining > 1e-9:
            dt = min(CONTROL_STEP_S, remaining)
            remaining -= dt
            setpoint, events = self.navigator.update(dt)
            out.extend(events)
            happened = self.vehicle.step(dt, setpoint)
            if "takeoff" in happened and self.airborne_since is None:
                self.airborne_since = now.sim - remaining
            out.extend(self.commander.on_vehicle_events(happened))
            out.extend(self.commander.update(dt, now.link))
        for _ in range(self.camera.due(now.sim)):
            out.append(CaptureRequested("interval"))
        return out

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
        if now.link >= self._camera_hb_next:
            self._camera_hb_next = now.link + 1.0 / wall_rate(1.0, self.speedup)
            out.append((CAMERA_COMPID, self.camera.heartbeat()))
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
                if item.mission_type == M.MAV_MISSION_TYPE_MISSION:
                    self.navigator.load_mission(self.missions.mission)
                    self._reached, self._reached_repeats = -1, REACHED_REPEATS
                    sent.append((AUTOPILOT_COMPID, self.telemetry.mission_current(now)))
            elif isinstance(item, MissionCurrentRequested):
                queue[:0] = self.runner.set_current(item.seq)
            elif isinstance(item, MissionCurrentChanged):
                self.missions.set_current(item.seq)
                sent.append((AUTOPILOT_COMPID, self.telemetry.mission_current(now)))
            elif isinstance(item, MissionItemReached):
                self._reached, self._reached_repeats = item.seq, 0
                sent.append((AUTOPILOT_COMPID, M.MAVLink_mission_item_reached_message(item.seq)))
            elif isinstance(item, CaptureRequested):
                q = self.telemetry.current_quaternion()
                sent.append((CAMERA_COMPID, self.camera.captured(self.vehicle, now.boot_ms, q)))
        return sent if self.link_up(now) else []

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
        kind, arg = spec.kind, spec.arg
        if kind == "crash":
            self.crashed = True
            return []
        if kind == "link-loss":
            self.link_down_until = now.link + float(arg or 0.0)
            return []
        if kind == "battery":
            self.vehicle.battery.set_remaining(float(arg or 0.0) / 100.0)
            return []
        if kind == "gps-loss":
            self.gps_restore_at = None if arg is None else now.sim + arg
            return list(self.commander.gps_lost())
        if kind == "reject":
            self.reject_remaining += int(arg or 0)
            return []
        if kind == "motor-failure":
            return list(self.commander.motor_failure())
        raise ValueError(f"unknown fault kind {kind!r}")

    def clear(self, kind: str, now: Now) -> list[Outgoing]:
        """End a lasting fault early: link-loss, gps-loss, reject, or all of them."""
        out: list[Output] = []
        if kind in ("link-loss", "all"):
            self.link_down_until = -math.inf
        if kind in ("gps-loss", "all"):
            self.gps_restore_at = None
            out.extend(self.commander.gps_restored())
        if kind in ("reject", "all"):
            self.reject_remaining = 0
        if kind not in ("link-loss", "gps-loss", "reject", "all"):
            raise ValueError(f"{kind!r} cannot be cleared (only link-loss, gps-loss, reject, all)")
        return self._emit(out, now)

    # --- inspection ---------------------------------------------------------------------

    def snapshot(self, now: Now) -> dict[str, Any]:
        """The vehicle's state as plain data (the control channel's `state` answer)."""
        v = self.vehicle
        lat, lon = v.lat_lon
        plan = self.missions.mission
        return {
            "instance": self.instance,
            "sysid": self.sysid,
            "sim_time_s": round(now.sim, 3),
            "armed": v.armed,
            "in_air": not v.on_ground,
            "landed_state": self.telemetry.landed_state(),
            "mode": self.navigator.mode.name,
            "lat": lat,
            "lon": lon,
            "alt_amsl_m": round(v.alt_amsl, 3),
            "alt_rel_m": round(v.alt_rel, 3),
            "heading_deg": round(math.degrees(v.heading), 1),
            "ground_speed_m_s": round(v.body.h_speed, 3),
            "climb_rate_m_s": round(v.body.vu, 3),
            "home": {"lat": v.home.lat, "lon": v.home.lon, "alt_amsl_m": v.home.alt},
            "battery_pct": round(v.battery.remaining * 100, 2),
            "battery_v": round(v.battery.voltage, 3),
            "gps_fix": v.gps_ok,
            "mission": {
                "count": plan.count,
                "current": self.runner.current,
                "finished": self.runner.finished,
                "last_reached": self._reached,
            },
            "images_captured": self.camera.image_count,
            "faults": {
                "crashed": self.crashed,
                "link_down": now.link < self.link_down_until,
                "reject_remaining": self.reject_remaining,
                "gps_lost": not v.gps_ok,
                "motor_failed": v.motor_failed,
                "pending": [f.describe() for f in self.faults.pending],
            },
            "bad_frames": self.bad_frames,
        }
