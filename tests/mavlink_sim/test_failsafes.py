"""Failsafe parameters with PX4 v1.16's defaults and ranges through MAVSDK's param plugin, a
vehicle started with a given failsafe set, and the data-link-loss failsafe when the
companion's MAVSDK goes away."""

from __future__ import annotations

import math
import os
import shutil
from typing import Any

import pytest
from mavsdk.asyncio.plugins.param import ParamAsync
from mavsdk.plugins.param import ParamError

from mavlink_sim import control
from mavlink_sim.dialect import mavlink as M
from mavlink_sim.modes import FlightMode
from mavlink_sim.params import read_param_file
from tests.mavlink_sim.support import (
    Sim,
    airborne,
    connect,
    short_tempdir,
    start_stub_process,
)
from tests.support import ProcessGroup, eventually, free_port

PX4_DEFAULTS_INT = {
    "NAV_DLL_ACT": 0,
    "COM_DL_LOSS_T": 10,
    "GF_ACTION": 2,
    "COM_OBL_RC_ACT": 0,
    "NAV_RCL_ACT": 2,
    "COM_RCL_EXCEPT": 0,
    "GF_PREDICT": 1,
}
PX4_DEFAULTS_FLOAT = {"COM_OF_LOSS_T": 1.0, "COM_FAIL_ACT_T": 5.0, "GF_MAX_HOR_DIST": 0.0}


async def test_failsafe_parameters_read_px4_defaults_and_refuse_values_px4_does_not_name(
    start_stub: Any, mavsdk_to: Any
) -> None:
    stub = await start_stub()
    drone = await mavsdk_to(stub.port)
    param = ParamAsync(drone.system)
    for name, value in PX4_DEFAULTS_INT.items():
        assert await param.get_param_int(name) == value, name
    for name, value in PX4_DEFAULTS_FLOAT.items():
        assert await param.get_param_float(name) == pytest.approx(value), name
    await param.set_param_int("NAV_DLL_ACT", 2)
    assert await param.get_param_int("NAV_DLL_ACT") == 2
    with pytest.raises(ParamError):
        await param.set_param_int("NAV_DLL_ACT", 4)  # 4 is no action PX4 names
    with pytest.raises(ParamError):
        await param.set_param_int("COM_DL_LOSS_T", 2)  # below PX4's 5 s
    assert stub.fleet.autopilots[0].params["NAV_DLL_ACT"] == 2
    assert stub.fleet.autopilots[0].params["COM_DL_LOSS_T"] == 10


def test_a_stub_started_with_a_parameter_file_presents_that_failsafe_set() -> None:
    port = free_port()
    folder = short_tempdir()
    params, sock = os.path.join(folder, "dangerous.params"), os.path.join(folder, "ctl.sock")
    with open(params, "w") as f:
        f.write("# a vehicle whose failsafes fight a companion-led mission\n")
        f.write("1\t1\tNAV_DLL_ACT\t0\t6\n1\t1\tGF_ACTION\t0\t6\nCOM_DL_LOSS_T=300\n")
    group = ProcessGroup()
    try:
        start_stub_process(
            group, "--mavlink-port", str(port), "--local-port", "0", "--params", params,
            "--param", "GF_ACTION=1", "--control", sock,
        )
        values = {
            name: control.send(sock, {"cmd": "param", "name": name})["values"]["0"]
            for name in ("NAV_DLL_ACT", "GF_ACTION", "COM_DL_LOSS_T")
        }
        assert values == {"NAV_DLL_ACT": 0.0, "GF_ACTION": 1.0, "COM_DL_LOSS_T": 300.0}
    finally:
        group.close()
        shutil.rmtree(folder, ignore_errors=True)


@pytest.mark.parametrize(
    ("text", "complaint"),
    [
        ("NAV_DLL_ACT=4", "NAV_DLL_ACT=4 outside"),
        ("1 1 NOT_A_PARAM 3 6", "unknown parameter"),
        ("GF_ACTION=two", "not a number"),
        ("1 1 GF_ACTION", "expected NAME=VALUE"),
    ],
)
def test_a_bad_parameter_file_is_refused_with_its_line(text: str, complaint: str) -> None:
    with pytest.raises(ValueError, match=complaint) as err:
        read_param_file("# header\n" + text, "vehicle.params")
    assert "vehicle.params:2" in str(err.value)


async def test_when_the_companion_link_dies_the_vehicle_returns_after_com_dl_loss_t(
    start_stub: Any,
) -> None:
    """Needs COM_DL_LOSS_T of wall time (PX4's minimum is 5 s) with no heartbeat."""
    params = {"NAV_DLL_ACT": 2, "COM_DL_LOSS_T": 5, "COM_FAIL_ACT_T": 0}
    stub = await start_stub(speedup=20.0, params=params)
    mavsdks: list[Any] = []
    drone = await connect(stub.port, cleanup=mavsdks)
    await airborne(drone)
    ap = stub.fleet.autopilots[0]
    # PX4 watches the link once it has heard a ground station (MAVSDK beats at 1 Hz).
    assert await eventually(lambda: ap.commander.last_gcs_heartbeat is not None)
    drone.mavsdk.destroy()  # the agent died: its heartbeats (type GCS) stop
    assert await eventually(lambda: ap.navigator.mode is FlightMode.RTL, timeout_s=15)
    assert ap.commander.datalink_lost
    assert await eventually(lambda: not ap.vehicle.armed, timeout_s=20)  # home and landed


def test_heartbeats_of_an_onboard_controller_do_not_keep_the_ground_link() -> None:
    sim = Sim(speedup=10.0, params={"NAV_DLL_ACT": 3, "COM_DL_LOSS_T": 5})
    sim.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, 8, 0, 0, 0, 3))
    sim.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    sim.command(M.MAV_CMD_NAV_TAKEOFF)
    for _ in range(12):
        sim.run(0.5)
        sim.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_ONBOARD_CONTROLLER, 8, 0, 0, 0, 3))
    texts = sim.texts()
    lost = texts.index("Connection to ground station lost")
    assert texts[lost + 1 : lost + 3] == [
        "Failsafe activated: entering Hold for 5 seconds",  # COM_FAIL_ACT_T
        "Failsafe activated: data link lost, Land",  # NAV_DLL_ACT 3
    ]


def test_a_landing_vehicle_ignores_the_data_link_loss_as_px4_does() -> None:
    sim = Sim(speedup=10.0, params={"NAV_DLL_ACT": 2, "COM_DL_LOSS_T": 5})
    sim.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, 8, 0, 0, 0, 3))
    sim.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    sim.command(M.MAV_CMD_NAV_TAKEOFF, math.nan, math.nan, math.nan, math.nan,
                math.nan, math.nan, 680.0)
    sim.run(4.0)  # 40 simulated seconds of climb
    sim.command(M.MAV_CMD_NAV_LAND)
    sim.run(1.5)  # the link is lost at 5 s, while still descending
    assert "Connection to ground station lost" in sim.texts()
    assert sim.ap.navigator.mode is FlightMode.LAND
    assert not any(t.startswith("Failsafe") for t in sim.texts())
