"""Malformed frames, invalid commands, parameters and mission items get PX4's answers.

The client is pymavlink over real UDP (MAVSDK validates its own requests, so it cannot send
most of these); the stub is the `pvswarm stub-autopilot` process.
"""

from __future__ import annotations

import math
import os
import shutil
import socket
import struct
import time
from collections.abc import Iterator
from typing import Any

import pytest

from mavlink_sim import control
from mavlink_sim.dialect import mavlink as M
from tests.mavlink_sim.support import short_tempdir, start_stub_process
from tests.support import ProcessGroup, free_port

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil

NAN = math.nan
TIMEOUT_S = 5.0


class Client:
    """A pymavlink ground station on the stub's remote port."""

    def __init__(self, port: int) -> None:
        self.conn = mavutil.mavlink_connection(
            f"udpin:127.0.0.1:{port}", source_system=245, source_component=190
        )
        self.conn.wait_heartbeat(timeout=TIMEOUT_S)
        self.mav = self.conn.mav

    def close(self) -> None:
        self.conn.close()

    def drain(self) -> None:
        while self.conn.recv_match(blocking=False) is not None:
            pass

    def expect(self, types: str | list[str], timeout_s: float = TIMEOUT_S, **fields: Any) -> Any:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            msg = self.conn.recv_match(
                type=types, blocking=True, timeout=deadline - time.monotonic()
            )
            if msg is not None and all(getattr(msg, k) == v for k, v in fields.items()):
                return msg
        raise AssertionError(f"no {types} {fields} within {timeout_s} s")

    def nothing(self, types: str | list[str], within_s: float = 1.0, **fields: Any) -> None:
        with pytest.raises(AssertionError):
            self.expect(types, within_s, **fields)

    def command_long(self, command: int, *params: float, target_component: int = 1) -> int:
        p = list(params) + [NAN] * (7 - len(params))
        self.drain()
        self.mav.command_long_send(1, target_component, command, 0, *p)
        return int(self.expect("COMMAND_ACK", command=command).result)

    def command_int(
        self, command: int, frame: int, params: tuple[float, ...], xyz: tuple[int, int, float]
    ) -> int:
        self.drain()
        self.mav.command_int_send(1, 1, frame, command, 0, 0, *params, *xyz)
        return int(self.expect("COMMAND_ACK", command=command).result)

    def upload(self, items: list[Any]) -> int:
        """Run an upload answering each request with `items[seq]`; returns the final ACK type."""
        self.drain()
        self.mav.mission_count_send(1, 1, len(items), 0)
        while True:
            msg = self.expect(["MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"])
            if msg.get_type() == "MISSION_ACK":
                return int(msg.type)
            item = items[msg.seq]
            item.seq = msg.seq
            self.mav.send(item)


def waypoint(
    x: int = 353833000,
    y: int = -1200667000,
    z: float = 20.0,
    *,
    frame: int = 6,
    command: int = M.MAV_CMD_NAV_WAYPOINT,
    p1: float = 0.0,
    p2: float = 2.0,
) -> Any:
    return M.MAVLink_mission_item_int_message(
        1, 1, 0, frame, command, 0, 1, p1, p2, 0.0, NAN, x, y, z, 0
    )


def speed(value: float) -> Any:
    return M.MAVLink_mission_item_int_message(
        1,
        1,
        0,
        M.MAV_FRAME_MISSION,
        M.MAV_CMD_DO_CHANGE_SPEED,
        0,
        1,
        1.0,
        value,
        -1.0,
        0.0,
        0,
        0,
        NAN,
        0,
    )


@pytest.fixture(scope="module")
def stub() -> Iterator[dict[str, Any]]:
    port = free_port()
    d = short_tempdir()
    path = os.path.join(d, "ctl.sock")
    group = ProcessGroup()
    try:
        _, ready = start_stub_process(
            group,
            "--speedup",
            "20",
            "--mavlink-port",
            str(port),
            "--local-port",
            "0",
            "--control",
            path,
        )
        yield {"port": port, "local": ready["vehicles"][0]["local_port"], "control": path}
    finally:
        group.close()
        shutil.rmtree(d, ignore_errors=True)


@pytest.fixture
def client(stub: dict[str, Any]) -> Iterator[Client]:
    c = Client(stub["port"])
    yield c
    c.close()


# --- commands ---------------------------------------------------------------------------


def test_unknown_command_is_unsupported(client: Client) -> None:
    assert client.command_long(M.MAV_CMD_USER_1) == M.MAV_RESULT_UNSUPPORTED


def test_arm_with_a_nan_action_is_unsupported_like_px4(client: Client) -> None:
    assert client.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, NAN) == M.MAV_RESULT_UNSUPPORTED


def test_reposition_off_the_globe_is_denied(client: Client) -> None:
    result = client.command_int(
        M.MAV_CMD_DO_REPOSITION,
        M.MAV_FRAME_GLOBAL_INT,
        (-1.0, 1.0, 0.0, NAN),
        (950_000_000, 0, 620.0),
    )
    assert result == M.MAV_RESULT_DENIED


def test_reposition_without_the_mode_change_flag_is_unsupported(client: Client) -> None:
    result = client.command_int(
        M.MAV_CMD_DO_REPOSITION,
        M.MAV_FRAME_GLOBAL_INT,
        (-1.0, 0.0, 0.0, NAN),
        (353833000, -1200667000, 620.0),
    )
    assert result == M.MAV_RESULT_UNSUPPORTED


def test_a_pilot_mode_without_manual_control_is_temporarily_rejected(client: Client) -> None:
    result = client.command_long(M.MAV_CMD_DO_SET_MODE, 1, 3, 0)  # POSCTL
    assert result == M.MAV_RESULT_TEMPORARILY_REJECTED
    text = client.expect("STATUSTEXT", severity=M.MAV_SEVERITY_CRITICAL).text
    assert "Position" in text and "not possible" in text


def test_set_mode_with_nan_is_denied(client: Client) -> None:
    assert client.command_long(M.MAV_CMD_DO_SET_MODE, NAN, NAN, NAN) == M.MAV_RESULT_DENIED


def test_mission_start_without_a_mission_is_denied(client: Client) -> None:
    client.mav.mission_clear_all_send(1, 1, 0)
    client.expect("MISSION_ACK")
    assert client.command_long(M.MAV_CMD_MISSION_START, 0, 0) == M.MAV_RESULT_DENIED


def test_negative_speed_change_is_denied(client: Client) -> None:
    assert client.command_long(M.MAV_CMD_DO_CHANGE_SPEED, 1, -5.0) == M.MAV_RESULT_DENIED


def test_set_message_interval_for_an_unknown_stream_is_unsupported(client: Client) -> None:
    assert (
        client.command_long(M.MAV_CMD_SET_MESSAGE_INTERVAL, 9999, 100000)
        == M.MAV_RESULT_UNSUPPORTED
    )


def test_set_message_interval_is_honoured(client: Client) -> None:
    msg_id = M.MAVLINK_MSG_ID_VFR_HUD
    assert client.command_long(M.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, -1) == M.MAV_RESULT_ACCEPTED
    time.sleep(0.3)  # let datagrams already in flight arrive
    client.drain()
    client.nothing("VFR_HUD", within_s=1.0)
    assert client.command_long(M.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 0) == M.MAV_RESULT_ACCEPTED
    client.expect("VFR_HUD")


def test_request_message_sends_the_message_then_the_ack(client: Client) -> None:
    client.drain()
    client.mav.command_long_send(
        1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, 148, NAN, NAN, NAN, NAN, NAN, NAN
    )
    version = client.expect("AUTOPILOT_VERSION")
    assert version.flight_sw_version >> 24 == 1
    assert (
        client.expect("COMMAND_ACK", command=M.MAV_CMD_REQUEST_MESSAGE).result
        == M.MAV_RESULT_ACCEPTED
    )


# --- parameters -------------------------------------------------------------------------


@pytest.mark.parametrize("bad", [NAN, math.inf, 1000.0, 0.1])
def test_param_set_with_nan_or_out_of_range_keeps_the_old_value(client: Client, bad: float) -> None:
    client.drain()
    client.mav.param_set_send(1, 1, b"MPC_XY_CRUISE", bad, M.MAV_PARAM_TYPE_REAL32)
    reply = client.expect("PARAM_VALUE", param_id="MPC_XY_CRUISE")
    assert reply.param_value == 5.0


def test_param_set_of_an_unknown_name_gets_no_answer(client: Client) -> None:
    client.drain()
    client.mav.param_set_send(1, 1, b"NOT_A_PARAM", 1.0, M.MAV_PARAM_TYPE_REAL32)
    client.nothing("PARAM_VALUE", within_s=1.0, param_id="NOT_A_PARAM")


def test_int_params_travel_bytewise_as_px4_sends_them(client: Client) -> None:
    client.drain()
    client.mav.param_request_read_send(1, 1, b"COM_DL_LOSS_T", -1)
    reply = client.expect("PARAM_VALUE", param_id="COM_DL_LOSS_T")
    assert reply.param_type == M.MAV_PARAM_TYPE_INT32
    assert struct.unpack("<i", struct.pack("<f", reply.param_value))[0] == 10


# --- mission items ----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("item", "answer"),
    [
        (waypoint(x=950_000_000), M.MAV_MISSION_INVALID_PARAM5_X),
        (waypoint(y=1_900_000_000), M.MAV_MISSION_INVALID_PARAM6_Y),
        (waypoint(z=NAN), M.MAV_MISSION_INVALID_PARAM7),
        (waypoint(p1=-3.0), M.MAV_MISSION_INVALID_PARAM1),
        (waypoint(p1=NAN), M.MAV_MISSION_INVALID_PARAM1),
        (waypoint(command=M.MAV_CMD_USER_1), M.MAV_MISSION_UNSUPPORTED),
        (waypoint(frame=M.MAV_FRAME_LOCAL_NED), M.MAV_MISSION_UNSUPPORTED_FRAME),
        (speed(NAN), M.MAV_MISSION_INVALID_PARAM2),
    ],
    ids=[
        "lat",
        "lon",
        "alt-nan",
        "hold-negative",
        "hold-nan",
        "unknown-command",
        "local-frame",
        "speed-nan",
    ],
)
def test_an_invalid_mission_item_is_nacked_and_the_stored_plan_kept(
    client: Client,
    stub: dict[str, Any],
    item: Any,
    answer: int,
) -> None:
    assert client.upload([waypoint(), waypoint()]) == M.MAV_MISSION_ACCEPTED
    assert client.upload([waypoint(), item, waypoint()]) == answer
    assert control.state(stub["control"])[0]["mission"]["count"] == 2


def test_a_mission_item_from_the_float_message_with_nan_latitude_is_invalid_param5(
    client: Client,
) -> None:
    item = M.MAVLink_mission_item_message(
        1, 1, 0, 3, M.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 2, 0, NAN, NAN, -120.0, 20.0, 0
    )
    assert client.upload([item]) == M.MAV_MISSION_INVALID_PARAM5_X


def test_out_of_sequence_item_is_ignored_and_the_expected_one_requested_again(
    client: Client,
) -> None:
    client.drain()
    client.mav.mission_count_send(1, 1, 2, 0)
    first = client.expect(["MISSION_REQUEST", "MISSION_REQUEST_INT"])
    assert first.seq == 0
    wrong = waypoint()
    wrong.seq = 1
    client.mav.send(wrong)
    again = client.expect(["MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"])
    assert again.get_type() != "MISSION_ACK" and again.seq == 0
    for seq in (0, 1):
        item = waypoint()
        item.seq = seq
        client.mav.send(item)
        if seq == 0:
            assert client.expect(["MISSION_REQUEST", "MISSION_REQUEST_INT"]).seq == 1
    assert client.expect("MISSION_ACK").type == M.MAV_MISSION_ACCEPTED


def test_a_mission_item_outside_any_transfer_gets_mission_error(client: Client) -> None:
    client.drain()
    item = waypoint()
    item.seq = 5
    client.mav.send(item)
    assert client.expect("MISSION_ACK").type == M.MAV_MISSION_ERROR


def test_more_items_than_px4_stores_get_no_space(client: Client) -> None:
    client.drain()
    client.mav.mission_count_send(1, 1, 5000, 0)
    assert client.expect("MISSION_ACK").type == M.MAV_MISSION_NO_SPACE


def test_a_download_request_for_an_unexpected_seq_aborts_with_mission_error(client: Client) -> None:
    assert client.upload([waypoint(), waypoint(), waypoint()]) == M.MAV_MISSION_ACCEPTED
    client.drain()
    client.mav.mission_request_list_send(1, 1, 0)
    assert client.expect("MISSION_COUNT").count == 3
    client.mav.mission_request_int_send(1, 1, 2, 0)
    assert client.expect("MISSION_ACK").type == M.MAV_MISSION_ERROR


# --- frames -----------------------------------------------------------------------------


def test_malformed_frames_are_counted_and_the_vehicle_keeps_answering(
    client: Client,
    stub: dict[str, Any],
) -> None:
    before = control.state(stub["control"])[0]["bad_frames"]
    good = M.MAVLink_command_long_message(1, 1, M.MAV_CMD_USER_1, 0, *[NAN] * 7).pack(
        M.MAVLink(None, 245, 190)
    )
    corrupt = bytearray(good)
    corrupt[-1] ^= 0xFF  # bad CRC
    unknown = bytearray(good)
    unknown[7:10] = (60000).to_bytes(3, "little")  # a message id no dialect has
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        for junk in (os.urandom(300), bytes(corrupt), bytes(unknown), good[:9], b"\xfd" * 64):
            sock.sendto(junk, ("127.0.0.1", stub["local"]))
    time.sleep(0.3)
    assert control.state(stub["control"])[0]["bad_frames"] > before
    assert client.command_long(M.MAV_CMD_USER_1) == M.MAV_RESULT_UNSUPPORTED
