"""`pvswarm stub-autopilot` and `pvswarm flight-check` as processes: the way the fleet
simulation and the demo use them."""

from __future__ import annotations

import asyncio
import os
import shutil
import signal
import subprocess
import sys

import pytest
import structlog

from mavlink_sim import control
from pvswarm.main import main
from tests.mavlink_sim.support import Recorder, first, healthy, short_tempdir, start_stub_process
from tests.support import REPO_ROOT, free_port, free_port_block


@pytest.mark.slow
async def test_three_vehicles_in_one_process_on_their_own_ports_and_sysids(procs, mavsdk_to):
    base = free_port_block(3)
    _, ready = start_stub_process(
        procs,
        "--instance",
        "0",
        "--count",
        "3",
        "--speedup",
        "20",
        "--mavlink-port",
        str(base),
        "--local-port",
        "0",
    )
    assert [v["sysid"] for v in ready["vehicles"]] == [1, 2, 3]
    assert [v["remote_port"] for v in ready["vehicles"]] == [base, base + 1, base + 2]
    drones = [await mavsdk_to(base + k, sysid=245, compid=190 + k) for k in range(3)]
    assert [await d.system.get_system_id() for d in drones] == [1, 2, 3]
    for d in drones:
        await healthy(d)
    await drones[1].action.arm()
    await drones[1].action.takeoff()
    await first(drones[1].telemetry.subscribe_in_air(), bool)
    assert await first(drones[0].telemetry.subscribe_armed()) is False
    assert await first(drones[2].telemetry.subscribe_in_air()) is False


@pytest.mark.slow
async def test_stub_prints_a_ready_line_and_stops_cleanly_on_sigterm(procs, mavsdk_to):
    port = free_port()
    proc, ready = start_stub_process(
        procs,
        "--instance",
        "4",
        "--mavlink-port",
        str(port - 4),
        "--local-port",
        "0",
        "--speedup",
        "5",
    )
    assert ready["event"] == "ready" and ready["vehicles"][0]["sysid"] == 5
    drone = await mavsdk_to(port)
    await healthy(drone)
    proc.send_signal(signal.SIGTERM)
    assert await asyncio.to_thread(proc.wait, 10) == 0


@pytest.mark.slow
async def test_cli_fault_plan_crashes_the_vehicle_at_its_time(procs, mavsdk_to):
    port = free_port()
    d = short_tempdir()
    path = os.path.join(d, "c.sock")
    try:
        start_stub_process(
            procs,
            "--mavlink-port",
            str(port),
            "--local-port",
            "0",
            "--speedup",
            "10",
            "--control",
            path,
            "--fault",
            "crash@t=40",
            "--fault",
            "i0:battery:55",
        )
        drone = await mavsdk_to(port)
        battery = await first(drone.telemetry.subscribe_battery())
        assert battery.remaining_percent == pytest.approx(55.0, abs=0.5)
        (state,) = await asyncio.to_thread(control.state, path)
        assert state["faults"]["pending"] == ["crash@t=40"]
        states = Recorder(drone.system.is_connected_state())
        await states.wait_for(lambda connected: connected is False, timeout_s=15)
        await states.stop()
        (state,) = await asyncio.to_thread(control.state, path)
        assert state["faults"]["crashed"] and state["sim_time_s"] >= 40
    finally:
        shutil.rmtree(d, ignore_errors=True)


@pytest.mark.parametrize(
    ("args", "complaint"),
    [
        (["--fault", "explode"], "unknown kind 'explode'"),
        (["--fault", "battery:150"], "0-100"),
        (["--fault", "link-loss"], "needs an argument"),
        (["--fault", "reject:1.5"], "whole number"),
        (["--fault", "crash@t=soon"], "needs a number"),
        (["--home", "91,0,10"], "out of range"),
        (["--speedup", "0"], "between"),
        (["--param", "MPC_XY_CRUISE=99"], "out of range"),
        (["--count", "2", "--fault", "i5:crash"], "instance this process does not run"),
        (["--control", "/tmp/" + "x" * 120], "too long for a Unix socket"),
        (["--camera", "hasselblad"], "not a camera preset"),
        (["--endurance", "5"], "endurance must be"),
        (["--count", "3", "--home", "35,-120,600", "--home", "35,-120,600"], "one home per"),
        (["--params", "/nonexistent.params"], "cannot read"),
        (["--param", "NAV_DLL_ACT=4"], "out of range"),
    ],
)
def test_bad_stub_arguments_exit_2_with_a_clear_message(args, complaint, capsys):
    try:
        with pytest.raises(SystemExit) as exited:
            main(["stub-autopilot", *args])
    finally:
        structlog.reset_defaults()  # main() pointed logging at capsys's stream, closed after
    assert exited.value.code == 2
    assert complaint in capsys.readouterr().err


def test_flight_check_fails_a_vehicle_the_agent_would_not_arm_naming_the_parameter(tmp_path):
    params = tmp_path / "px4-defaults.params"
    params.write_text("NAV_DLL_ACT=0\n")
    result = subprocess.run(
        [sys.executable, "-m", "pvswarm", "flight-check", "--speedup", "20", "--params",
         str(params), "--failsafes-only"],
        capture_output=True, text=True, timeout=60, cwd=REPO_ROOT, check=False,
    )
    assert result.returncode == 1, result.stdout + result.stderr
    assert "FAILED: the agent would not arm this vehicle: NAV_DLL_ACT = 0: refuse" in result.stdout
    assert "armed" not in result.stdout.replace("would not arm", "")


@pytest.mark.slow
def test_flight_check_flies_a_self_started_stub_and_reports_every_step():
    result = subprocess.run(
        [sys.executable, "-m", "pvswarm", "flight-check", "--speedup", "20"],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=REPO_ROOT,
        check=False,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    out = result.stdout
    for step in (
        "started stub autopilot",
        "connected: system 1, autopilot PX4",
        "health all ok",
        "failsafe NAV_DLL_ACT = 2: ok",
        "failsafe GF_ACTION = 3: ok",
        "armed",
        "reached takeoff altitude",
        "mission progress 4/4",
        "mission finished: True",
        "landed",
        "disarmed",
        "flight check passed",
        "stub autopilot stopped (exit 0)",
    ):
        assert step in out, step


async def test_camera_and_homes_from_the_command_line_reach_every_vehicle(procs, tmp_path):
    camera_file = tmp_path / "wide.toml"
    camera_file.write_text(
        'kind = "rgb"\nwidth_px = 4000\nheight_px = 3000\npixel_pitch_um = 1.6\n'
        "focal_mm = 4.5\nexposure_ms = 1.0\n"
    )
    d = short_tempdir()
    path = os.path.join(d, "ctl.sock")
    try:
        start_stub_process(
            procs, "--count", "2", "--mavlink-port", str(free_port_block(2)), "--local-port",
            "0", "--camera", str(camera_file), "--control", path,
            "--home", "35.38,-120.06,600", "--home", "35.39,-120.05,610",
        )
        vehicles = await asyncio.to_thread(control.state, path)
        assert [v["camera"] for v in vehicles] == ["wide", "wide"]
        assert [(v["home"]["lat"], v["home"]["alt_amsl_m"]) for v in vehicles] == [
            (35.38, 600.0),
            (35.39, 610.0),
        ]
    finally:
        shutil.rmtree(d, ignore_errors=True)

