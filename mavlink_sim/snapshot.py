"""The vehicle's state as plain data: the control channel's `state` answer, for tests and
the fleet launcher (what an operator would read off a ground station)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from mavlink_sim.dialect import mavlink
from mavlink_sim.gimbal import Gimbal
from mavlink_sim.telemetry import Now

if TYPE_CHECKING:
    from mavlink_sim.autopilot import Autopilot

M = mavlink


def vehicle_state(ap: Autopilot, now: Now) -> dict[str, Any]:
    v = ap.vehicle
    lat, lon = v.lat_lon
    plan = ap.missions.mission
    return {
        "instance": ap.instance,
        "sysid": ap.sysid,
        "sim_time_s": round(now.sim, 3),
        "armed": v.armed,
        "in_air": not v.on_ground,
        "landed_state": ap.telemetry.landed_state(),
        "mode": ap.navigator.mode.name,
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
        "battery_swaps": ap.swaps,
        "gps_fix": v.gps_ok,
        "mission": {
            "count": plan.count,
            "current": ap.runner.current,
            "finished": ap.runner.finished,
            "last_reached": ap.last_reached,
        },
        "fence_items": ap.missions.plans[M.MAV_MISSION_TYPE_FENCE].count,
        "rally_points": len(ap.navigator.rally_points),
        "fence_breach": ap.commander.fence_breach,
        "images_captured": ap.camera.image_count,
        "camera": ap.camera.model.name,
        "camera_triggers": ap.trigger.seq,
        "gimbal": None if ap.gimbal is None else _gimbal(ap.gimbal),
        "datalink_lost": ap.commander.datalink_lost,
        "faults": {
            "crashed": ap.active.crashed,
            "link_down": now.link < ap.active.link_down_until,
            "reject_remaining": ap.active.reject_remaining,
            "gps_lost": not v.gps_ok,
            "motor_failed": v.motor_failed,
            "pending": [f.describe() for f in ap.faults.pending],
        },
        "bad_frames": ap.bad_frames,
    }

def _gimbal(gimbal: Gimbal) -> dict[str, Any]:
    return {
        "pitch_deg": round(math.degrees(gimbal.pitch.angle), 2),
        "yaw_deg": round(math.degrees(gimbal.yaw.angle), 2),
        "roll_deg": round(math.degrees(gimbal.roll.angle), 2),
        "primary_control": list(gimbal.primary),
    }
