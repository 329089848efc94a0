"""Run simulated PX4 quadrotors (mavlink_sim) that MAVSDK flies, on loopback UDP only.

    pvswarm stub-autopilot --instance I [--count N] [--speedup X] [--home LAT,LON,ALT ...]
                           [--fault SPEC ...] [--mavlink-port BASE] [--local-port BASE]
                           [--control PATH] [--telemetry px4|light] [--param NAME=VALUE ...]
                           [--params FILE] [--camera NAME|FILE] [--no-gimbal] [--endurance S]

Vehicle i (I <= i < I+N) has system id i+1 and sends from 127.0.0.1:<local base>+i to
127.0.0.1:<mavlink base>+i, as PX4 SITL does (bases 14580 and 14540); MAVSDK connects with
udpin://127.0.0.1:<mavlink base>+i. Once every vehicle is up, one JSON line is printed on
stdout ({"event": "ready", "vehicles": [...], "control": PATH}); logs go to stderr.
SIGTERM or SIGINT stops it cleanly. Faults (--fault) use the syntax of mavlink_sim.faults;
the control socket (--control) speaks the JSON lines of mavlink_sim.control (faults, state,
parameters, battery swaps). --params loads a QGroundControl .params file or NAME=VALUE lines
(a vehicle with a given failsafe set); --param values given after it win.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

FAULT_HELP = (
    "inject a fault (repeatable): [iN:]KIND[:ARG][@t=S|@airborne=S] with KIND one of "
    "crash, link-loss:T (wall s), battery:P (%%), gps-loss[:T] (sim s), reject:N, motor-failure; "
    "@t= is simulated seconds after start, @airborne= after first takeoff; iN: one vehicle only"
)


def add_parser(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "stub-autopilot",
        help="run simulated PX4 vehicles that MAVSDK can fly (loopback UDP only)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--instance",
        type=int,
        default=0,
        help="first PX4 SITL instance number (sysid = instance+1)",
    )
    p.add_argument(
        "--count", type=int, default=1, help="vehicles in this process: instances I..I+N-1"
    )
    p.add_argument(
        "--speedup",
        type=_speedup,
        default=1.0,
        help="time acceleration of flight, battery and timing",
    )
    p.add_argument(
        "--home",
        type=_home,
        action="append",
        default=[],
        help="home LAT,LON,ALT (deg, deg, m AMSL); once for all (vehicle i then starts i*spacing "
        "east of it) or once per vehicle; default: Topaz Solar Farm, California",
    )
    p.add_argument(
        "--spacing",
        type=float,
        default=5.0,
        metavar="M",
        help="vehicle i starts i*M metres east of home (default 5)",
    )
    p.add_argument(
        "--fault", type=_fault, action="append", default=[], metavar="SPEC", help=FAULT_HELP
    )
    p.add_argument(
        "--mavlink-port",
        type=int,
        default=14540,
        metavar="BASE",
        help="ground-side UDP port base the vehicles send to (PX4: 14540)",
    )
    p.add_argument(
        "--local-port",
        type=int,
        default=14580,
        metavar="BASE",
        help="UDP port base the vehicles send from (PX4: 14580; 0: ephemeral)",
    )
    p.add_argument(
        "--control",
        metavar="PATH",
        default=None,
        help="Unix socket for run-time faults and state queries (JSON lines)",
    )
    p.add_argument(
        "--telemetry",
        choices=["px4", "light"],
        default="px4",
        help="stream rates: PX4's (default) or light (fast streams capped at 10 Hz)",
    )
    p.add_argument(
        "--param",
        type=_param,
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="set a PX4 parameter at boot, e.g. COM_LOW_BAT_ACT=2 (repeatable)",
    )
    p.add_argument(
        "--params",
        type=_param_file,
        default={},
        metavar="FILE",
        help="PX4 parameters at boot from a QGroundControl .params file or NAME=VALUE lines",
    )
    p.add_argument(
        "--camera",
        type=_camera,
        default=None,
        metavar="NAME|FILE",
        help="the camera's model: thermal-640, rgb-20mp (default) or a camera TOML file",
    )
    p.add_argument(
        "--no-gimbal",
        dest="gimbal",
        action="store_false",
        help="no gimbal: the camera is fixed to the airframe",
    )
    p.add_argument(
        "--endurance",
        type=float,
        default=None,
        metavar="S",
        help="seconds of cruise flight on a full battery (sets the battery capacity)",
    )
    p.set_defaults(handler=run, stub_parser=p)


def run(args: argparse.Namespace) -> int:
    import asyncio
    import signal

    from mavlink_sim.runner import DEFAULT_HOME, StubConfig, StubFleet

    homes = list(args.home)
    config = StubConfig(
        instance=args.instance,
        count=args.count,
        speedup=args.speedup,
        home=homes[0] if homes else DEFAULT_HOME,
        homes=homes if len(homes) > 1 else [],
        spacing_m=args.spacing,
        mavlink_port=args.mavlink_port,
        local_port=args.local_port,
        control_path=args.control,
        faults=list(args.fault),
        profile=args.telemetry,
        params={**args.params, **dict(args.param)},
        gimbal=args.gimbal,
        endurance_s=args.endurance,
    )
    if args.camera is not None:
        config.camera = args.camera
    try:
        config.check()
    except ValueError as exc:
        args.stub_parser.error(str(exc))

    async def main() -> int:
        stop = asyncio.Event()
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGTERM, signal.SIGINT):
            loop.add_signal_handler(sig, stop.set)
        try:
            async with StubFleet(config) as fleet:
                ready = {
                    "event": "ready",
                    "vehicles": [
                        {
                            "instance": e.autopilot.instance,
                            "sysid": e.autopilot.sysid,
                            "local_port": e.local_port,
                            "remote_port": e.remote[1],
                        }
                        for e in fleet.endpoints
                    ],
                    "control": config.control_path,
                    "speedup": config.speedup,
                }
                print(json.dumps(ready), flush=True)
                await stop.wait()
        except OSError as exc:
            print(f"pvswarm stub-autopilot: error: {exc.strerror or exc}", file=sys.stderr)
            return 1
        return 0

    return asyncio.run(main())


def _speedup(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not 0.01 <= value <= 1000:
        raise argparse.ArgumentTypeError("must be between 0.01 and 1000")
    return value


def _home(text: str) -> Any:
    from mavlink_sim.geo import valid_lat_lon
    from mavlink_sim.vehicle import Home

    parts = text.split(",")
    try:
        lat, lon, alt = (float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected LAT,LON,ALT in degrees and metres, got {text!r}"
        ) from None
    if not valid_lat_lon(lat, lon) or not -500.0 <= alt <= 9000.0:
        raise argparse.ArgumentTypeError(
            f"out of range: {text!r} (lat -90..90, lon -180..180, alt -500..9000 m)"
        )
    return Home(lat, lon, alt)


def _fault(text: str) -> Any:
    from mavlink_sim.faults import parse_fault

    try:
        return parse_fault(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _param(text: str) -> tuple[str, float]:
    from mavlink_sim.params import ParamStore

    name, sep, raw = text.partition("=")
    try:
        value = float(raw)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected NAME=VALUE with a number, got {text!r}"
        ) from None
    if not sep or not ParamStore().set(name.strip(), value):
        raise argparse.ArgumentTypeError(f"unknown parameter or value out of range: {text!r}")
    return name.strip(), value


def _param_file(text: str) -> dict[str, float]:
    from pathlib import Path

    from mavlink_sim.params import MAX_PARAM_FILE_BYTES, read_param_file

    path = Path(text)
    try:
        if path.stat().st_size > MAX_PARAM_FILE_BYTES:
            raise argparse.ArgumentTypeError(f"{text}: larger than {MAX_PARAM_FILE_BYTES} bytes")
        content = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise argparse.ArgumentTypeError(f"cannot read {text}: {exc}") from None
    try:
        return read_param_file(content, text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _camera(text: str) -> Any:
    from pathlib import Path

    from survey.camera import PRESETS, camera_from_toml

    if text in PRESETS:
        return PRESETS[text]
    path = Path(text)
    try:
        return camera_from_toml(path.read_text(encoding="utf-8"), name=path.stem)
    except FileNotFoundError:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a camera preset ({', '.join(PRESETS)}) or a camera TOML file"
        ) from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise argparse.ArgumentTypeError(f"camera file {text}: {exc}") from None
