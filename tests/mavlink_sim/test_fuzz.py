"""Fuzzing the sans-IO core with generated MAVLink: random and mutated commands (NaN, inf,
huge and tiny parameters), mission, fence, rally and parameter protocol messages, gimbal
setpoints and raw garbage bytes, through the endpoint's own parser and packer.

Every input must be handled without an exception, every answer and every stream after it
must pack without fitting (the bounds keep the state packable), and the vehicle's state must
stay finite. The generator is seeded, so a failure names the input that caused it."""

from __future__ import annotations

import math
import random
import struct
from collections.abc import Callable
from typing import Any

import pytest

from mavlink_sim import wire
from mavlink_sim.autopilot import Autopilot
from mavlink_sim.bounds import RULES
from mavlink_sim.dialect import mavlink as M
from mavlink_sim.endpoint import _parser
from mavlink_sim.params import names
from mavlink_sim.runner import DEFAULT_HOME
from mavlink_sim.telemetry import Now

INPUTS = 5000
FRESH_VEHICLE_EVERY = 500
TICK_EVERY = 3
LINK_STEP_S = 0.03
SPEEDUP = 20.0
SENDERS = [(245, 190), (255, 190), (1, 195), (7, 1), (245, 191)]
FLOATS = [
    math.nan,
    math.inf,
    -math.inf,
    0.0,
    -0.0,
    1.0,
    -1.0,
    -2.0,
    -3.0,
    0.5,
    1e-20,
    1e-6,
    1e10,
    -1e10,
    3.4e38,
    -3.4e38,
    65535.0,
    70000.0,
    2.0**31,
    2.0**32,
    35.3833,
    -120.0667,
    600.0,
    620.0,
    154.0,
    100.0,
]
COMMANDS = sorted(
    {
        *RULES,
        M.MAV_CMD_COMPONENT_ARM_DISARM,
        M.MAV_CMD_DO_SET_MODE,
        M.MAV_CMD_NAV_RETURN_TO_LAUNCH,
        M.MAV_CMD_DO_FLIGHTTERMINATION,
        M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN,
        M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
        M.MAV_CMD_IMAGE_STOP_CAPTURE,
        M.MAV_CMD_SET_CAMERA_MODE,
        M.MAV_CMD_DO_DIGICAM_CONTROL,
        M.MAV_CMD_REQUEST_CAMERA_INFORMATION,
        M.MAV_CMD_USER_1,
    }
)
MISSION_COMMANDS = [
    M.MAV_CMD_NAV_WAYPOINT,
    M.MAV_CMD_NAV_TAKEOFF,
    M.MAV_CMD_NAV_LAND,
    M.MAV_CMD_NAV_LOITER_TIME,
    M.MAV_CMD_NAV_RETURN_TO_LAUNCH,
    M.MAV_CMD_DO_JUMP,
    M.MAV_CMD_DO_CHANGE_SPEED,
    M.MAV_CMD_DO_SET_CAM_TRIGG_DIST,
    M.MAV_CMD_IMAGE_START_CAPTURE,
    M.MAV_CMD_DO_DIGICAM_CONTROL,
    M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
    M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
    M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
    M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
    M.MAV_CMD_NAV_RALLY_POINT,
    M.MAV_CMD_USER_2,
]
INT32_EXTREMES = [0, 1, -1, 2**31 - 1, -(2**31), 353833000, -1200667000, 0x7FFFFFFF]


class Inputs:
    """Seeded generator of one MAVLink input (a message or raw bytes) at a time."""

    def __init__(self, seed: int) -> None:
        self.rng = random.Random(seed)
        self._kinds: list[Callable[[], Any]] = [
            self.command_long,
            self.command_long,
            self.command_long,
            self.command_int,
            self.mission,
            self.mission,
            self.param,
            self.gimbal_attitude,
            self.other,
            self.garbage,
        ]
        self._valid_frames: list[bytes] = []

    def value(self) -> float:
        r = self.rng.random()
        if r < 0.6:
            return self.rng.choice(FLOATS)
        if r < 0.8:
            return self.rng.uniform(-1e3, 1e3)
        return float(self.rng.randint(-5, 70_000))

    def params(self, count: int) -> list[float]:
        return [self.value() for _ in range(count)]

    def target(self) -> tuple[int, int]:
        return self.rng.choice([(1, 1), (1, 1), (1, 100), (1, 154), (0, 0), (1, 0), (2, 1)])

    def command_long(self) -> Any:
        return M.MAVLink_command_long_message(
            *self.target(), self.rng.choice(COMMANDS), self.rng.randint(0, 3), *self.params(7)
        )

    def command_int(self) -> Any:
        frame = self.rng.choice([0, 3, 5, 6, 1, 2, self.rng.randint(0, 255)])
        return M.MAVLink_command_int_message(
            *self.target(),
            frame,
            self.rng.choice(COMMANDS),
            0,
            0,
            *self.params(4),
            self.rng.choice(INT32_EXTREMES),
            self.rng.choice(INT32_EXTREMES),
            self.value(),
        )

    def mission(self) -> Any:
        rng = self.rng
        kind = rng.randint(0, 7)
        mission_type = rng.choice([0, 0, 1, 2, 255, rng.randint(0, 255)])
        seq = rng.choice([0, 1, 2, 3, rng.randint(0, 65535)])
        if kind == 0:
            return M.MAVLink_mission_count_message(
                1, 1, rng.choice([0, 1, 3, 4, 60, 65535]), mission_type
            )
        if kind in (1, 2, 3):
            frame = rng.choice([0, 2, 3, 5, 6, 1, rng.randint(0, 255)])
            return M.MAVLink_mission_item_int_message(
                1, 1, seq, frame, rng.choice(MISSION_COMMANDS), rng.randint(0, 2), 1,
                *self.params(4), rng.choice(INT32_EXTREMES), rng.choice(INT32_EXTREMES),
                self.value(), mission_type,
            )
        if kind == 4:
            return M.MAVLink_mission_request_list_message(1, 1, mission_type)
        if kind == 5:
            return M.MAVLink_mission_request_int_message(1, 1, seq, mission_type)
        if kind == 6:
            return M.MAVLink_mission_ack_message(1, 1, rng.randint(0, 255), mission_type)
        return rng.choice(
            [
                M.MAVLink_mission_clear_all_message(1, 1, mission_type),
                M.MAVLink_mission_set_current_message(1, 1, seq),
                M.MAVLink_mission_item_message(
                    1, 1, seq, 3, rng.choice(MISSION_COMMANDS), 0, 1, *self.params(7),
                    mission_type,
                ),
            ]
        )

    def param(self) -> Any:
        rng = self.rng
        name = rng.choice([*names(), "NOT_A_PARAM", "", "X" * 16]).encode()
        if rng.random() < 0.7:
            ptype = rng.choice([M.MAV_PARAM_TYPE_REAL32, M.MAV_PARAM_TYPE_INT32, 200])
            return M.MAVLink_param_set_message(1, 1, name, self.value(), ptype)
        if rng.random() < 0.5:
            return M.MAVLink_param_request_read_message(1, 1, name, rng.randint(-1, 40000))
        return M.MAVLink_param_request_list_message(1, 1)

    def gimbal_attitude(self) -> Any:
        return M.MAVLink_gimbal_manager_set_attitude_message(
            1, self.rng.choice([1, 0, 154]), self.rng.randint(0, 2**12), 154,
            self.params(4), *self.params(3),
        )

    def other(self) -> Any:
        rng = self.rng
        return rng.choice(
            [
                M.MAVLink_heartbeat_message(rng.randint(0, 40), 8, 0, 0, 0, 3),
                M.MAVLink_timesync_message(0, rng.randint(-(2**63), 2**63 - 1)),
                M.MAVLink_ping_message(rng.randint(0, 2**64 - 1), rng.randint(0, 2**32 - 1), 0, 0),
                M.MAVLink_set_mode_message(1, rng.randint(0, 255), rng.randint(0, 2**32 - 1)),
            ]
        )

    def garbage(self) -> bytes:
        rng = self.rng
        if not self._valid_frames or rng.random() < 0.3:
            return bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 300)))
        frame = bytearray(rng.choice(self._valid_frames))
        for _ in range(rng.randint(1, 4)):
            frame[rng.randrange(len(frame))] ^= 1 << rng.randrange(8)
        if rng.random() < 0.3:
            frame = frame[: rng.randint(1, len(frame))]
        return bytes(frame)

    def next(self, sender: tuple[int, int]) -> bytes:
        item = self.rng.choice(self._kinds)()
        if isinstance(item, bytes):
            return item
        frame = bytes(wire.fit(item).pack(M.MAVLink(None, *sender)))  # as the wire holds it
        if len(self._valid_frames) < 200:
            self._valid_frames.append(frame)
        return frame


def _vehicle() -> Autopilot:
    return Autopilot(0, DEFAULT_HOME, speedup=SPEEDUP)


def _check_state(ap: Autopilot, where: str) -> None:
    v = ap.vehicle
    b = v.body
    numbers = [b.north, b.east, b.alt, b.vn, b.ve, b.vu, v.heading, v.battery.remaining]
    assert all(math.isfinite(x) for x in numbers), where
    assert -1_000.0 < b.alt < 25_000.0 and -1_000.0 < v.home.alt < 25_000.0, where


@pytest.mark.timeout(180)
def test_generated_mavlink_never_crashes_hangs_or_leaves_an_unpackable_state() -> None:
    inputs = Inputs(seed=16)
    stats = wire.PackStats()
    tx = M.MAVLink(None, 1, 1)
    ap = _vehicle()
    parser = _parser()
    link = 0.0
    handled = 0
    for n in range(INPUTS):
        if n % FRESH_VEHICLE_EVERY == 0:
            ap, parser = _vehicle(), _parser()
        sender = inputs.rng.choice(SENDERS)
        data = inputs.next(sender)
        where = f"input {n}: {data.hex()}"
        try:
            messages = parser.parse_buffer(data) or []
        except (M.MAVError, struct.error, IndexError, ValueError):
            messages = []  # the endpoint counts these as bad frames
        if parser.buf_index < len(parser.buf):
            parser = _parser()
        now = Now(link * SPEEDUP, link, 1.8e9 + link)
        out = []
        for msg in messages:
            if msg.get_type() != "BAD_DATA":
                out += ap.receive(msg, (msg.get_srcSystem(), msg.get_srcComponent()), now)
                handled += 1
        if n % TICK_EVERY == 0:
            link += LINK_STEP_S
            out += ap.tick(Now(link * SPEEDUP, link, 1.8e9 + link))
        for _, msg in out:
            assert wire.pack(msg, tx, stats) is not None, where
        assert not stats.fitted, f"{where}: fitted {stats.fitted}"
        _check_state(ap, where)
    assert handled > INPUTS // 2  # most inputs reached the core, not just the parser


def test_the_fuzz_inputs_cover_the_boundaries_they_claim() -> None:
    inputs = Inputs(seed=16)
    kinds: dict[str, int] = {}
    parser = _parser()
    for _ in range(2000):
        for msg in parser.parse_buffer(inputs.next((245, 190))) or []:
            kinds[msg.get_type()] = kinds.get(msg.get_type(), 0) + 1
        parser = _parser()
    for kind in (
        "COMMAND_LONG",
        "COMMAND_INT",
        "MISSION_ITEM_INT",
        "MISSION_COUNT",
        "PARAM_SET",
        "GIMBAL_MANAGER_SET_ATTITUDE",
        "BAD_DATA",
    ):
        assert kinds.get(kind, 0) > 20, kind
