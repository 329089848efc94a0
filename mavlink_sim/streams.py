"""Telemetry stream rates and their schedule on the link clock.

Rates are PX4's own on its onboard/API link, as measured in the recorded PX4 v1.16 SITL
session (ATTITUDE 100 Hz, GLOBAL_POSITION_INT 50 Hz, ... HEARTBEAT 1 Hz). They are *wall*
rates: MAVSDK lives in wall time (it drops a vehicle after ~2 s without a heartbeat) and the
CPU budget is wall time too, so time acceleration must not multiply a 100 Hz stream.

With `--speedup X` the slow streams (<= 20 Hz) are sent X times more often, up to 20 Hz,
so that per *simulated* second the ground still sees mode changes, landed state, battery
and mission progress about as often as from a real PX4; the fast ones (PX4 sends them above
20 Hz: `FAST_STREAMS`, also where the light profile sends them at 10 Hz) keep their rate
(each message then spans X times more simulated motion). SET_MESSAGE_INTERVAL replaces a stream's
base rate (the same speedup rule then applies); -1 stops it, 0 restores PX4's default.
"""

from __future__ import annotations

import math

from mavlink_sim.dialect import mavlink

M = mavlink
SLOW_STREAM_CAP_HZ = 20.0

PX4_RATES_HZ: dict[int, float] = {
    M.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    M.MAVLINK_MSG_ID_SYS_STATUS: 5.0,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 50.0,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: 8.0,
    M.MAVLINK_MSG_ID_ATTITUDE: 100.0,
    M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 50.0,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 30.0,
    M.MAVLINK_MSG_ID_VFR_HUD: 10.0,
    M.MAVLINK_MSG_ID_ALTITUDE: 10.0,
    M.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: 0.5,
    M.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
    M.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
}

# A lighter profile for many vehicles on a small machine: the same streams, fast ones at 10 Hz
# (they stay fast: a speed-up does not send them more often).
LIGHT_RATES_HZ: dict[int, float] = {
    msg_id: min(rate, 10.0) for msg_id, rate in PX4_RATES_HZ.items()
}

PROFILES = {"px4": PX4_RATES_HZ, "light": LIGHT_RATES_HZ}

FAST_STREAMS = frozenset(m for m, rate in PX4_RATES_HZ.items() if rate > SLOW_STREAM_CAP_HZ)
"""Streams PX4 sends faster than the slow-stream cap: their rate never follows the speed-up,
whatever a profile or SET_MESSAGE_INTERVAL makes it."""


def wall_rate(base_hz: float, speedup: float, *, fast: bool = False) -> float:
    """The wall-clock rate a stream of base rate `base_hz` is sent at under `speedup` (a
    `fast` stream, one of FAST_STREAMS, keeps its base rate)."""
    if base_hz <= 0.0:
        return 0.0
    if fast:
        return base_hz
    return min(base_hz * max(speedup, 1.0), max(base_hz, SLOW_STREAM_CAP_HZ))


def profile_rates(profile: dict[int, float], speedup: float) -> list[float]:
    """The wall rates a profile's streams are sent at under `speedup`."""
    return [wall_rate(hz, speedup, fast=m in FAST_STREAMS) for m, hz in profile.items()]


class StreamSchedule:
    """Which streams are due at a link time; honours SET_MESSAGE_INTERVAL."""

    def __init__(self, profile: dict[int, float], speedup: float, start: float = 0.0) -> None:
        self.defaults = dict(profile)
        self.base = dict(profile)
        self.speedup = speedup
        self._next: dict[int, float] = {msg_id: start for msg_id in profile}

    def due(self, now: float) -> list[int]:
        out = []
        for msg_id, next_at in self._next.items():
            if now >= next_at:
                out.append(msg_id)
                period = 1.0 / wall_rate(self.base[msg_id], self.speedup,
                                         fast=msg_id in FAST_STREAMS)
                # Keep the phase, but never try to catch up on a backlog after a stall.
                self._next[msg_id] = max(next_at + period, now)
        return out

    def add(self, msg_id: int, base_hz: float, now: float = 0.0) -> None:
        """A stream this vehicle has besides its profile's (its gimbal manager's status)."""
        self.defaults[msg_id] = self.base[msg_id] = base_hz
        self._next[msg_id] = now

    def knows(self, msg_id: int) -> bool:
        return msg_id in self.defaults

    def set_interval(self, msg_id: int, interval_us: float, now: float) -> bool:
        """Apply SET_MESSAGE_INTERVAL; False when the stream is unknown or the value invalid."""
        if msg_id not in self.defaults or not math.isfinite(interval_us):
            return False
        if interval_us == -1:
            self.base[msg_id] = 0.0
            self._next.pop(msg_id, None)
            return True
        if interval_us < 0:
            return False
        self.base[msg_id] = self.defaults[msg_id] if interval_us == 0 else 1e6 / interval_us
        self._next[msg_id] = now
        return True

    def interval_us(self, msg_id: int) -> int:
        """MESSAGE_INTERVAL's value: the configured base interval, -1 when off, 0 unknown."""
        if msg_id not in self.base:
            return 0
        rate = self.base[msg_id]
        return -1 if rate <= 0 else round(1e6 / rate)


class Ticker:
    """One periodic message of a payload component (its heartbeat, a gimbal's attitude)."""

    def __init__(self, base_hz: float, speedup: float) -> None:
        self.period = 1.0 / wall_rate(base_hz, speedup)
        self._next = 0.0

    def due(self, now: float) -> bool:
        if now < self._next:
            return False
        self._next = max(self._next + self.period, now)
        return True
