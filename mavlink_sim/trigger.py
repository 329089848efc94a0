"""PX4's camera_trigger driver: the autopilot triggers the camera by distance flown or by
time, and announces every trigger with CAMERA_TRIGGER (and, as PX4's camera_feedback, with
its own CAMERA_IMAGE_CAPTURED; the autopilot sends both) (sans-IO, pure).

TRIG_MODE (PX4's values): 0 off (the driver is not running, so its commands get no answer at
all), 1 time-based on command, 2 time-based always on, 3 distance-based always on, 4
distance-based on command ("survey mode"). MAV_CMD_DO_SET_CAM_TRIGG_DIST: distance > 0 sets
TRIG_DISTANCE and starts, 0 pauses, -1 stops; param3 > 0 also shoots once now. The first
shot comes at the first position after (re)starting, then one each time the vehicle is
TRIG_DISTANCE from the last shot. PX4 polls the position every few milliseconds; here the
crossing point is found along each control step, so shots are spaced by TRIG_DISTANCE
exactly whatever the step. DO_TRIGGER_CONTROL enables, pauses and resets the sequence;
DO_SET_CAM_TRIGG_INTERVAL sets TRIG_INTERVAL (ms). PX4 reads TRIG_MODE at boot; the stub
reads it when a command arrives (no reboot to wait for).
"""

from __future__ import annotations

import math

from mavlink_sim.dialect import mavlink
from mavlink_sim.params import ParamStore

M = mavlink
MODE_OFF = 0
MODE_TIME_ON_COMMAND = 1
MODE_TIME_ALWAYS = 2
MODE_DISTANCE_ALWAYS = 3
MODE_DISTANCE_ON_COMMAND = 4
DISTANCE_MODES = (MODE_DISTANCE_ALWAYS, MODE_DISTANCE_ON_COMMAND)
TIME_MODES = (MODE_TIME_ON_COMMAND, MODE_TIME_ALWAYS)
MAX_TRIGGERS_PER_STEP = 64
MIN_DISTANCE_M = 0.1
ROUNDING = 1e-9  # a shot due exactly at the end of a step is taken in it
COMMANDS = (
    M.MAV_CMD_DO_SET_CAM_TRIGG_DIST,
    M.MAV_CMD_DO_TRIGGER_CONTROL,
    M.MAV_CMD_DO_SET_CAM_TRIGG_INTERVAL,
    M.MAV_CMD_DO_DIGICAM_CONTROL,
)

Point = tuple[float, float]


def _param_int(value: float) -> int:
    return round(value) if math.isfinite(value) else 0


class CameraTrigger:
    """Trigger state: enabled, paused, sequence number, and where the last shot was taken."""

    def __init__(self, params: ParamStore) -> None:
        self.params = params
        mode = self.mode
        self.enabled = mode in (MODE_TIME_ALWAYS, MODE_DISTANCE_ALWAYS)
        self.paused = False
        self.seq = 0
        self.dropped = 0
        self._one_shot = False
        self._last: Point | None = None
        self._next_time: float | None = None

    @property
    def mode(self) -> int:
        return self.params.get_int("TRIG_MODE")

    @property
    def active(self) -> bool:
        return self.enabled and not self.paused and self.mode != MODE_OFF

    def command(self, command: int, p1: float, p2: float, p3: float, p5: float) -> bool:
        """Apply one trigger command; False when the driver is off (PX4 then answers nothing)."""
        if self.mode == MODE_OFF:
            return False
        if command == M.MAV_CMD_DO_SET_CAM_TRIGG_DIST:
            if p1 > 0:
                self.params.set("TRIG_DISTANCE", max(p1, MIN_DISTANCE_M))
                self._enable(True)
                self._pause(False)
            elif _param_int(p1) == 0:
                self._pause(True)
            elif _param_int(p1) == -1:
                self._enable(False)
            self._one_shot = self._one_shot or p3 > 0
        elif command == M.MAV_CMD_DO_TRIGGER_CONTROL:
            if _param_int(p3) in (0, 1):
                self._pause(_param_int(p3) == 1)
            if _param_int(p2) == 1:
                self.seq = 0
            if _param_int(p1) in (0, 1):
                self._enable(_param_int(p1) == 1)
        elif command == M.MAV_CMD_DO_SET_CAM_TRIGG_INTERVAL:
            if p1 > 0:
                self.params.set("TRIG_INTERVAL", p1)
        elif command == M.MAV_CMD_DO_DIGICAM_CONTROL:
            self._one_shot = self._one_shot or _param_int(p5) == 1
        return True

    def update(self, start: Point, end: Point, t0: float, t1: float) -> list[float]:
        """Shots during one control step from `start` to `end` (north/east metres, simulated
        seconds t0..t1): each as the fraction of the step at which it is taken."""
        shots: list[float] = []
        if self._one_shot:
            self._one_shot = False
            shots.append(0.0)
        if self.active and self.mode in DISTANCE_MODES:
            shots += self._by_distance(start, end)
        elif self.active and self.mode in TIME_MODES:
            shots += self._by_time(t0, t1)
        if len(shots) > MAX_TRIGGERS_PER_STEP:
            self.dropped += len(shots) - MAX_TRIGGERS_PER_STEP
            shots = shots[:MAX_TRIGGERS_PER_STEP]
        return shots

    def next_seq(self) -> int:
        seq = self.seq
        self.seq += 1
        return seq

    # --- helpers ------------------------------------------------------------------------

    def _enable(self, on: bool) -> None:
        if not on:
            self._last = None
            self._next_time = None
        self.enabled = on

    def _pause(self, paused: bool) -> None:
        if paused:
            self._last = None  # PX4 re-initialises the distance counter on resume
            self._next_time = None
        self.paused = paused

    def _by_distance(self, start: Point, end: Point) -> list[float]:
        distance = max(self.params["TRIG_DISTANCE"], MIN_DISTANCE_M)
        shots: list[float] = []
        if self._last is None:
            self._last = start
            shots.append(0.0)
        bn, be = end[0] - start[0], end[1] - start[1]
        step_sq = bn * bn + be * be
        s = 0.0
        while len(shots) <= MAX_TRIGGERS_PER_STEP and step_sq > 0.0:
            an, ae = start[0] + s * bn - self._last[0], start[1] + s * be - self._last[1]
            # Smallest s' >= s with |start + s'*b - last| = distance (b: the step).
            half_b = an * bn + ae * be
            c = an * an + ae * ae - distance * distance
            disc = half_b * half_b - step_sq * c
            if disc < 0.0:
                break
            root = s + (-half_b + math.sqrt(disc)) / step_sq
            if root > 1.0 + ROUNDING:
                break
            s = min(max(root, s), 1.0)
            self._last = (start[0] + s * bn, start[1] + s * be)
            shots.append(s)
        return shots

    def _by_time(self, t0: float, t1: float) -> list[float]:
        interval = max(self.params["TRIG_INTERVAL"], 1.0) / 1000.0
        if self._next_time is None:
            self._next_time = t0
        shots: list[float] = []
        span = t1 - t0
        while self._next_time <= t1 and len(shots) <= MAX_TRIGGERS_PER_STEP:
            shots.append(0.0 if span <= 0 else max(0.0, (self._next_time - t0) / span))
            self._next_time += interval
        if self._next_time <= t1:  # far behind (a stall): skip, do not catch up
            self._next_time = t1 + interval
        return shots
