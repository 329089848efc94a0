"""The control channel: JSON lines on a Unix socket, sync and async clients, clear errors."""

from __future__ import annotations

import asyncio
import json
import socket

import pytest

from mavlink_sim import control


async def test_ping_state_fault_clear_and_param_round_trip(start_stub):
    stub = await start_stub(instance=1, count=2)
    ping = await control.request(stub.control, {"cmd": "ping"})
    assert ping["ok"] and ping["instances"] == [1, 2] and ping["speedup"] == 20.0
    assert set(ping["ports"]) == {"1", "2"}
    reply = await control.request(stub.control, {"cmd": "fault", "spec": "i2:reject:3"})
    assert reply["applied"] == [2]
    vehicles = (await control.request(stub.control, {"cmd": "state"}))["vehicles"]
    assert [v["faults"]["reject_remaining"] for v in vehicles] == [0, 3]
    assert vehicles[0]["sysid"] == 2 and vehicles[0]["mode"] == "HOLD" and not vehicles[0]["armed"]
    await control.request(stub.control, {"cmd": "clear", "fault": "reject", "instance": 2})
    assert stub.state(1)["faults"]["reject_remaining"] == 0
    reply = await control.request(
        stub.control, {"cmd": "param", "name": "COM_LOW_BAT_ACT", "value": 2, "instance": 1}
    )
    assert reply["values"] == {"1": 2.0}
    assert stub.fleet.autopilots[0].params["COM_LOW_BAT_ACT"] == 2.0


async def test_the_blocking_client_helpers_work_from_another_thread(start_stub):
    stub = await start_stub()
    (state,) = await asyncio.to_thread(control.state, stub.control, 0)
    assert state["instance"] == 0 and state["battery_pct"] == 100.0
    reply = await asyncio.to_thread(control.inject, stub.control, "battery:42")
    assert reply["applied"] == [0]
    assert stub.state()["battery_pct"] == 42.0
    with pytest.raises(control.ControlError, match="unknown kind"):
        await asyncio.to_thread(control.inject, stub.control, "meteor")


@pytest.mark.parametrize(
    ("request_", "complaint"),
    [
        ({"cmd": "launch"}, "unknown cmd"),
        ({"cmd": "state", "instance": 7}, "no vehicle with instance 7"),
        ({"cmd": "state", "instance": "0"}, "instance must be an integer"),
        ({"cmd": "fault", "spec": "battery:300"}, "0-100"),
        ({"cmd": "clear", "fault": "crash"}, "cannot be cleared"),
        ({"cmd": "param", "name": "NOPE"}, "unknown parameter"),
        ({"cmd": "param", "name": "MPC_XY_CRUISE", "value": -4}, "out of range"),
        ({"nocmd": 1}, '"cmd" string'),
    ],
)
async def test_bad_requests_get_an_error_reply_and_the_channel_stays_up(
    start_stub, request_, complaint
):
    stub = await start_stub()
    reply = await control.request(stub.control, request_)
    assert reply["ok"] is False and complaint in reply["error"]
    assert (await control.request(stub.control, {"cmd": "ping"}))["ok"]


async def test_garbage_lines_are_answered_not_fatal(start_stub):
    stub = await start_stub()

    def exchange() -> list[bytes]:
        with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as sock:
            sock.settimeout(5)
            sock.connect(stub.control)
            sock.sendall(b'not json\n[1,2]\n{"cmd": "ping"}\n')
            data = b""
            while data.count(b"\n") < 3:
                data += sock.recv(65536)
        return data.splitlines()

    replies = [json.loads(line) for line in await asyncio.to_thread(exchange)]
    assert "not JSON" in replies[0]["error"] and '"cmd" string' in replies[1]["error"]
    assert replies[2]["ok"] is True
