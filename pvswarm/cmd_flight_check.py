"""`pvswarm flight-check`: fly one vehicle through a short MAVSDK mission and report each step.

Connect, wait for health, read and judge the failsafe parameters a companion-led mission
depends on (`agent.failsafe_rules`: one line per parameter; a set the agent would refuse to
arm with fails the check before anything arms), arm, take off, fly a 4-waypoint mission, land.
With `--autopilot URL` it flies whatever answers there (PX4 SITL, a real drone: be careful);
without, it starts a stub autopilot on free loopback ports with time acceleration and the
recommended failsafe set (or `--params FILE`) and flies that. `--failsafes-only` stops after
the parameter report.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import math
import subprocess
import sys
import tempfile
import time
from collections.abc import AsyncIterator, Iterator
from pathlib import Path
from typing import Any

import structlog

from fleetsim.ports import free_loopback_port

log = structlog.get_logger()

AUTOPILOT_TYPE_WAIT_S = 15.0
AUTOPILOT_TYPE_POLL_S = 0.05
MAVSDK_SYSID, MAVSDK_COMPID = 245, 190


def add_parser(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "flight-check",
        help="fly a short MAVSDK mission (against a self-started stub by default) and report",
        description=__doc__.split("\n\n")[1] if __doc__ else None,
    )
    p.add_argument(
        "--autopilot",
        metavar="URL",
        default=None,
        help="MAVSDK connection URL, e.g. udpin://0.0.0.0:14540 (default: start a stub)",
    )
    p.add_argument(
        "--speedup",
        type=float,
        default=10.0,
        help="time acceleration of the self-started stub (default 10)",
    )
    p.add_argument("--altitude", type=float, default=15.0, help="mission altitude above home, m")
    p.add_argument("--side", type=float, default=40.0, help="side of the square mission, m")
    p.add_argument("--speed", type=float, default=8.0, help="mission ground speed, m/s")
    p.add_argument(
        "--timeout", type=float, default=180.0, help="give up after this many wall seconds"
    )
    p.add_argument("--params", type=Path, default=None, metavar="FILE",
                   help="parameter file the self-started stub starts with (QGC .params; "
                        "default: the recommended failsafe set)")
    p.add_argument("--failsafes-only", action="store_true",
                   help="report the failsafe parameters and stop (nothing arms)")
    p.set_defaults(handler=run)


class Report:
    """Step-by-step lines on stdout, timed from the start of the check."""

    def __init__(self) -> None:
        self.start = time.monotonic()

    def step(self, text: str) -> None:
        print(f"[{time.monotonic() - self.start:7.2f}s] {text}", flush=True)


def run(args: argparse.Namespace) -> int:


    from mavsdk import log_unsubscribe

    report = Report()
    _route_mavsdk_logs()
    try:
        with _autopilot(args, report) as url:
            return asyncio.run(asyncio.wait_for(_fly(url, args, report), args.timeout))
    except TimeoutError:
        report.step(f"FAILED: not done within {args.timeout:.0f} s")
    except Exception as exc:  # a failed check reports why instead of a traceback
        report.step(f"FAILED: {type(exc).__name__}: {exc}")
    finally:
        log_unsubscribe()
    return 1


@contextlib.contextmanager
def _autopilot(args: argparse.Namespace, report: Report) -> Iterator[str]:
    if args.autopilot:
        report.step(f"using autopilot at {args.autopilot}")
        yield args.autopilot
        return
    port = free_loopback_port()
    cmd = [
        sys.executable,
        "-m",
        "pvswarm",
        "--log-level",
        "WARNING",
        "stub-autopilot",
        "--instance",
        "0",
        "--speedup",
        str(args.speedup),
        "--mavlink-port",
        str(port),
        "--local-port",
        "0",
    ]
    if args.params is not None:
        cmd += ["--params", str(args.params)]
        yield from _stub(cmd, args, report, port)
        return
    from agent.failsafe_rules import params_file

    with tempfile.TemporaryDirectory(prefix="pvswarm-flight-check-") as work:
        recommended = Path(work) / "px4-failsafe.params"
        recommended.write_text(params_file())
        yield from _stub([*cmd, "--params", str(recommended)], args, report, port)


def _stub(cmd: list[str], args: argparse.Namespace, report: Report, port: int) -> Iterator[str]:
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        if not line:
            raise RuntimeError(f"the stub autopilot did not start (exit {proc.wait()})")
        vehicle = json.loads(line)["vehicles"][0]
        report.step(
            f"started stub autopilot (pid {proc.pid}, sysid {vehicle.get('sysid')}, "
            f"udp {vehicle.get('local_port')} -> 127.0.0.1:{port}, speedup {args.speedup:g}x)"
        )
        yield f"udpin://127.0.0.1:{port}"
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        report.step(f"stub autopilot stopped (exit {proc.returncode})")


async def _first(stream: AsyncIterator[Any], accept: Any = lambda _: True) -> Any:
    async for value in stream:
        if accept(value):
            return value
    raise RuntimeError("telemetry stream ended")


async def _fly(url: str, args: argparse.Namespace, report: Report) -> int:
    from mavsdk.asyncio import Configuration, Mavsdk
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.mission import MissionAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
    from mavsdk.plugins.mission import MissionItem, MissionPlan

    async with Mavsdk(Configuration.create_manual(MAVSDK_SYSID, MAVSDK_COMPID, True)) as mavsdk:
        await mavsdk.add_any_connection(url)
        report.step(f"MAVSDK {await mavsdk.version()} listening on {url}")
        system = await mavsdk.first_autopilot(timeout_s=30.0)
        if system is None:
            raise RuntimeError("no autopilot found within 30 s")
        # The type is known once MAVSDK has parsed a full heartbeat: on a loaded machine,
        # seconds after the system appeared.
        deadline = time.monotonic() + AUTOPILOT_TYPE_WAIT_S
        while time.monotonic() < deadline:
            if (await system.autopilot_type()).name != "UNKNOWN":
                break
            await asyncio.sleep(AUTOPILOT_TYPE_POLL_S)
        report.step(
            f"connected: system {await system.get_system_id()}, autopilot "
            f"{(await system.autopilot_type()).name}, vehicle {(await system.vehicle_type()).name}"
        )
        telemetry, action, mission = (
            TelemetryAsync(system),
            ActionAsync(system),
            MissionAsync(system),
        )
        await _first(telemetry.subscribe_health_all_ok(), bool)
        report.step("health all ok (gyro, accel, mag, local+global position, home, armable)")
        home = await _first(telemetry.subscribe_home())
        report.step(
            f"home {home.latitude_deg:.6f}, {home.longitude_deg:.6f}, "
            f"{home.absolute_altitude_m:.1f} m AMSL"
        )
        refused = await _failsafes(system, args, report)
        if refused:
            report.step(f"FAILED: the agent would not arm this vehicle: {refused}")
            return 1
        if args.failsafes_only:
            report.step("failsafe check passed")
            return 0
        battery = await _first(telemetry.subscribe_battery())
        start_pct = battery.remaining_percent

        items = [
            MissionItem(
                *_offset(home.latitude_deg, home.longitude_deg, north, east),
                args.altitude,
                args.speed,
                False,
                math.nan,
                math.nan,
                MissionItem.CameraAction.NONE,
                math.nan,
                math.nan,
                math.nan,
                math.nan,
                math.nan,
                MissionItem.VehicleAction.NONE,
            )
            for north, east in (
                (args.side, 0.0),
                (args.side, args.side),
                (0.0, args.side),
                (0.0, 0.0),
            )
        ]
        await mission.upload_mission(MissionPlan(items))
        report.step(
            f"uploaded a {len(items)}-waypoint mission: {args.side:g} m square at "
            f"{args.altitude:g} m, {args.speed:g} m/s"
        )

        await action.set_takeoff_altitude(10.0)
        await action.arm()
        report.step("armed")
        await action.takeoff()
        report.step(f"taking off to {await action.get_takeoff_altitude():.1f} m")
        await _first(telemetry.subscribe_position(), lambda p: p.relative_altitude_m >= 9.0)
        report.step("reached takeoff altitude")

        await mission.start_mission()
        report.step("mission started")
        async for progress in mission.subscribe_mission_progress():
            pos = await _first(telemetry.subscribe_position())
            lat, lon, alt = pos.latitude_deg, pos.longitude_deg, pos.relative_altitude_m
            report.step(
                f"mission progress {progress.current}/{progress.total} "
                f"(at {lat:.6f}, {lon:.6f}, {alt:.1f} m)"
            )
            if progress.total and progress.current == progress.total:
                break
        report.step(f"mission finished: {await mission.is_mission_finished()}")

        await action.land()
        report.step("landing")
        await _first(telemetry.subscribe_in_air(), lambda in_air: not in_air)
        report.step("landed")
        await _first(telemetry.subscribe_armed(), lambda armed: not armed)
        battery = await _first(telemetry.subscribe_battery())
        report.step(f"disarmed; battery {start_pct:.1f} % -> {battery.remaining_percent:.1f} %")
        report.step("flight check passed")
    return 0


async def _failsafes(system: Any, args: argparse.Namespace, report: Report) -> str:
    """Read and judge the failsafe parameters, one report line each; the refusal ('' if none)."""
    from agent.failsafe_rules import FAILSAFE_PARAMS, MissionContext, assess, refusal_text
    from agent.vehicle_safety import VehicleSafety

    safety = VehicleSafety(system, sysid=MAVSDK_SYSID, compid=MAVSDK_COMPID)
    values = await safety.read_parameters(FAILSAFE_PARAMS)
    reach = math.hypot(args.side, args.side)
    findings = assess(values, MissionContext(farthest_m=reach, highest_m=args.altitude))
    for finding in findings:
        report.step(f"failsafe {finding.line()}")
    return refusal_text(findings)


def _offset(lat: float, lon: float, north_m: float, east_m: float) -> tuple[float, float]:
    earth = 6_378_137.0
    return (
        lat + math.degrees(north_m / earth),
        lon + math.degrees(east_m / (earth * math.cos(math.radians(lat)))),
    )


def _route_mavsdk_logs() -> None:
    """MAVSDK's own warnings and errors into our log; its chatter off the report."""
    from mavsdk import LogLevel, log_subscribe

    def on_log(level: LogLevel, message: str, file: str | None, line: int) -> bool:
        if level >= LogLevel.WARN:
            log.warning("mavsdk", message=message, level=level.name)
        return True

    log_subscribe(on_log)
