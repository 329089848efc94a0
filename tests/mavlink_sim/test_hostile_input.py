"""Hostile MAVLink: each frame that once hung or broke the stub, refused the way PX4 answers
it, with the vehicle unchanged; then the same frames over real UDP while MAVSDK flies it."""

from __future__ import annotations

import asyncio
import math
import socket
from typing import Any

import pytest

from mavlink_sim import wire
from mavlink_sim.bounds import RULES, refusal
from mavlink_sim.camera import MIN_INTERVAL_S
from mavlink_sim.dialect import mavlink as M
from tests.mavlink_sim.support import Sim, first, healthy

NAN = math.nan
GCS_MAV = M.MAVLink(None, 245, 190)


def command_long(command: int, *params: float, target: tuple[int, int] = (1, 1)) -> Any:
    p = list(params) + [NAN] * (7 - len(params))
    return M.MAVLink_command_long_message(*target, command, 0, *p)


# The frames of issue 16 and those found like them, each with PX4's answer.
REPRODUCERS = [
    pytest.param(
        command_long(M.MAV_CMD_IMAGE_START_CAPTURE, 0, 1e-20, 0, target=(1, 100)),
        M.MAV_RESULT_DENIED,
        id="image-interval-1e-20-count-0",
    ),
    pytest.param(
        command_long(M.MAV_CMD_IMAGE_START_CAPTURE, 0, 1e-6, 0, target=(1, 100)),
        M.MAV_RESULT_DENIED,
        id="image-interval-1e-6",
    ),
    pytest.param(
        command_long(M.MAV_CMD_DO_SET_HOME, 0, NAN, NAN, NAN, 35.38, -120.06, 1e10),
        M.MAV_RESULT_DENIED,
        id="set-home-alt-1e10",
    ),
    pytest.param(
        command_long(M.MAV_CMD_GET_MESSAGE_INTERVAL, 70000),
        M.MAV_RESULT_DENIED,
        id="get-interval-id-70000",
    ),
    pytest.param(
        command_long(M.MAV_CMD_SET_MESSAGE_INTERVAL, 70000, 1000),
        M.MAV_RESULT_DENIED,
        id="set-interval-id-70000",
    ),
    pytest.param(
        command_long(M.MAV_CMD_NAV_TAKEOFF, NAN, NAN, NAN, NAN, NAN, NAN, 3e38),
        M.MAV_RESULT_DENIED,
        id="takeoff-alt-3e38",
    ),
    pytest.param(
        command_long(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, math.inf, 35.38, -120.06, 650),
        M.MAV_RESULT_DENIED,
        id="reposition-yaw-inf",
    ),
    pytest.param(
        command_long(M.MAV_CMD_REQUEST_MESSAGE, 2**30),
        M.MAV_RESULT_DENIED,
        id="request-message-id-2e30",
    ),
    pytest.param(
        command_long(M.MAV_CMD_IMAGE_START_CAPTURE, 0, 5, 1e30, target=(1, 100)),
        M.MAV_RESULT_DENIED,
        id="image-count-1e30",
    ),
    pytest.param(
        command_long(M.MAV_CMD_DO_SET_CAM_TRIGG_DIST, math.inf),
        M.MAV_RESULT_DENIED,
        id="trigger-distance-inf",
    ),
    pytest.param(
        command_long(M.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, 1e9, 0, NAN, NAN, 0, NAN, 154),
        M.MAV_RESULT_DENIED,
        id="gimbal-pitch-1e9",
    ),
]


@pytest.mark.parametrize(("frame", "answer"), REPRODUCERS)
def test_a_reproducer_is_refused_and_the_vehicle_keeps_flying_its_streams(
    frame: Any, answer: int
) -> None:
    sim = Sim(speedup=20.0)
    home = sim.ap.vehicle.home
    sim.run(0.2)
    acks = [m for m in sim.send(frame) if m.get_type() == "COMMAND_ACK"]
    assert [a.result for a in acks] == [answer]
    out = sim.run(1.0)  # twenty simulated seconds: every stream, packed as the endpoint does
    stats = wire.PackStats()
    frames = [wire.pack(m, M.MAVLink(None, 1, 1), stats) for m in out]
    assert all(f is not None for f in frames) and not stats.fitted
    kinds = {m.get_type() for m in out}
    assert {"GLOBAL_POSITION_INT", "HOME_POSITION", "HEARTBEAT"} <= kinds
    assert sim.ap.vehicle.home == home
    assert sim.ap.camera.remaining == 0  # no interval capture started


def test_every_bounded_parameter_of_every_rule_is_refused_beyond_its_range() -> None:
    for command, rules in RULES.items():
        valid = [rules[i].low if i in rules else NAN for i in range(1, 8)]
        assert refusal(command, valid) is None, command
        for index, bound in rules.items():
            for bad in (bound.low - 1.0, bound.high + 1.0, math.inf, -math.inf):
                params = list(valid)
                params[index - 1] = bad
                assert refusal(command, params) is not None, (command, index, bad)


def test_an_interval_capture_at_the_camera_minimum_runs_and_a_stall_does_not_burst() -> None:
    sim = Sim(speedup=10.0)
    start = command_long(M.MAV_CMD_IMAGE_START_CAPTURE, 0, MIN_INTERVAL_S, 0, target=(1, 100))
    assert sim.send(start)[0].result == M.MAV_RESULT_ACCEPTED
    sim.link += 100.0  # the loop stalled for 100 s (1000 simulated seconds)
    out = sim.run(0.05)
    assert 0 < sum(m.get_type() == "CAMERA_IMAGE_CAPTURED" for m in out) <= 10


def test_a_value_the_wire_cannot_carry_is_fitted_at_packing_not_dropped() -> None:
    msg = M.MAVLink_home_position_message(
        353833000, -1200667000, round(1e13), 0, 0, 0, [1, 0, 0, 0], 0, 0, 0, 0
    )
    stats = wire.PackStats()
    frame = wire.pack(msg, M.MAVLink(None, 1, 1), stats)
    assert frame is not None and stats.fitted == {"HOME_POSITION": 1}
    decoded = M.MAVLink(None).decode(bytearray(frame))
    assert decoded.altitude == 2**31 - 1


# --- over real UDP, with MAVSDK connected ---------------------------------------------------


async def test_after_each_reproducer_frame_the_stub_streams_and_answers_mavsdk(
    start_stub: Any, mavsdk_to: Any
) -> None:
    stub = await start_stub()
    drone = await mavsdk_to(stub.port)
    await healthy(drone)
    local = stub.fleet.endpoints[0].local_port
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        for case in REPRODUCERS:
            frame = case.values[0]
            sock.sendto(frame.pack(GCS_MAV), ("127.0.0.1", local))
            await asyncio.sleep(0.05)
            position = await first(drone.telemetry.subscribe_position(), timeout_s=5)
            assert math.isfinite(position.absolute_altitude_m), case.id
            home = await first(drone.telemetry.subscribe_home(), timeout_s=5)
            assert abs(home.absolute_altitude_m - 600.0) < 1.0, case.id
            await drone.action.set_takeoff_altitude(9.0)  # a parameter round trip
    assert await first(drone.telemetry.subscribe_health_all_ok(), bool)
    assert stub.fleet.endpoints[0].pack_stats.dropped == {}
