"""`pvswarm sim`: a whole fleet on this machine — stub autopilots and agents as separate
processes, real MAVSDK, real Zenoh on loopback, real capture scoring — with a fault plan."""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
import tempfile
from pathlib import Path
from typing import Any

from fleetsim.faults import DRONE_FAULTS, FaultSpecError, parse_drone_fault, parse_partition

FAULT_HELP = "ID@F: drone ID, when it has done fraction F (0..1) of its work"
SIM_SWAP_TIME_S = 60.0
"""A battery swap by the sim's crews unless told otherwise: a plant that does not fit the
packs is flown in sorties, as a field crew would fly it."""


def sim_swap_time(asked: float | None, *, stubs: bool) -> float:
    """The swap time the sim runs with: the one asked, else the crews' default on stub
    autopilots (the crews swap through their control sockets), else none."""
    if asked is not None:
        return asked
    return SIM_SWAP_TIME_S if stubs else 0.0


def add_parser(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "sim", help="simulate a whole fleet locally (stubs + agents) with injected faults",
        description=__doc__,
    )
    p.add_argument("--drones", type=int, required=True, help="number of drones")
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument("--waypoints", type=int, metavar="M",
                        help="a generated PV-plant layout of M row waypoints")
    source.add_argument("--plan", type=Path,
                        help="a plan file: a coverage plan (pvswarm plan), GeoJSON points or "
                             "rows, CSV, QGC .plan")
    p.add_argument("--seed", type=int, default=0, help="layout seed (default 0)")
    p.add_argument("--launch", action="append", default=[], metavar="LAT,LON",
                   help="a launch site (repeat for more; in place of the plan's): the drones "
                        "are spread over the sites, each takes off, swaps and lands at its own "
                        "(default: the plan's sites or home, else beside the plant)")
    p.add_argument("--speedup", type=float, default=10.0,
                   help="simulated time runs this many times faster (default 10)")
    p.add_argument("--altitude", type=float, default=20.0,
                   help="inspection altitude, m (a coverage plan flies its own)")
    p.add_argument("--kill", action="append", default=[], metavar="ID@F", help=FAULT_HELP)
    p.add_argument("--restart", action="append", default=[], metavar="ID@F",
                   help="ID's agent is SIGKILLed and restarted (its vehicle keeps flying)")
    p.add_argument("--blur", action="append", default=[], metavar="ID@F",
                   help="ID's captures are motion-blurred from then on")
    p.add_argument("--glare", action="append", default=[], metavar="ID@F",
                   help="ID's captures show sun glare from then on")
    p.add_argument("--battery", action="append", default=[], metavar="ID@F:PCT",
                   help="ID's battery drops to PCT %% at that point")
    p.add_argument("--partition", action="append", default=[], metavar="A,B|C,D@F[:S]",
                   help="split the fleet into groups at fraction F of the mission, for S "
                        "simulated seconds (default: to the end)")
    p.add_argument("--partition-policy", choices=["conservative", "optimistic"],
                   default="conservative")
    p.add_argument("--partition-grace", type=float, default=60.0, metavar="S",
                   help="conservative policy: simulated seconds a lost drone keeps its route")
    p.add_argument("--on-stranded", choices=["wait", "fail"], default="wait",
                   help="work no live drone can take: wait for a drone to join (the run ends "
                        "and reports it stranded), or record it failed and finish")
    p.add_argument("--scope", choices=["remaining", "orphaned"], default="remaining",
                   help="what a re-auction covers")
    p.add_argument("--plugin", default="", help="auction plugin (default: the agent's)")
    p.add_argument("--objective", choices=["makespan", "total-distance"], default="makespan")
    p.add_argument("--endurance", type=float, default=None, metavar="S",
                   help="flight time on a full battery, s (the stubs' packs and the agents' "
                        "[flight] endurance_s; default: the agent's)")
    p.add_argument("--swap-time", type=float, default=None, metavar="S",
                   help="batteries are swapped on the ground in S simulated seconds: the "
                        "drones fly their routes in sorties (default: "
                        f"{SIM_SWAP_TIME_S:g} s with stub autopilots, none with --autopilot; "
                        "0: no swaps)")
    p.add_argument("--crews", type=int, default=1, metavar="K",
                   help="people swapping batteries at once at each launch site (default 1)")
    p.add_argument("--camera", choices=["rgb", "thermal"], default="rgb",
                   help="frame kind of a point mission (a coverage plan's drones fly its camera)")
    p.add_argument("--skip-refused", action="store_true",
                   help="fly a plan without the items it says cannot be flown")
    p.add_argument("--vehicle-params", action="append", default=[], metavar="ID=FILE",
                   help="drone ID's stub starts with this parameter file (QGC .params or "
                        "NAME=VALUE lines) instead of the recommended failsafe set")
    p.add_argument("--mavlink-camera", action="store_true",
                   help="shoot through each vehicle's MAVLink camera: every frame's pose is its "
                        "CAMERA_IMAGE_CAPTURED, the image rendered at that pose")
    p.add_argument("--autopilot", action="append", default=[], metavar="URL",
                   help="use running vehicles (one URL per drone) instead of stubs")
    p.add_argument("--telemetry", choices=["px4", "light"], default=None,
                   help="the stubs' stream rates: PX4's, or light (fast streams at 10 Hz); "
                        "default: light above 8 drones")
    p.add_argument("--timeout", type=float, default=600.0, help="give up after S wall seconds")
    p.add_argument("--out", type=Path, default=None, help="report folder (default: a temp dir)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.add_argument("--web", metavar="HOST:PORT", default=None,
                   help="serve the live view (a map of the fleet) on HOST:PORT; a non-loopback "
                        "address needs the access token printed at start")
    p.add_argument("--tiles", metavar="URL", default=None,
                   help="live view: a map tile URL template ({z}/{x}/{y}); default: none")
    p.add_argument("--verbose", action="store_true",
                   help="log the operator link's events here too (default: warnings only; "
                        "each agent's log is in OUT/fleet/drone-N/agent.log)")
    p.set_defaults(handler=run, quiet_log_level="WARNING")


def _options(args: argparse.Namespace) -> Any:
    from agent.kb.facts import MissionSpec
    from fleetsim.fleet import AgentSettings
    from fleetsim.runner import SimOptions
    from ground.mission_plan import MissionPlan
    from ground.plan_file import PlanError, check_sendable
    from ground.pv_layout import pv_plant_layout
    from pvswarm.plan_input import reviewed_plan
    from survey.launch_sites import LaunchSiteError, assign_drones, sites_from_options
    from swarmlink.config import DEFAULT_MAX_PAYLOAD

    if args.drones < 1:
        raise ValueError("--drones must be at least 1")
    if args.autopilot and len(args.autopilot) != args.drones:
        raise ValueError(f"--autopilot given {len(args.autopilot)} times for {args.drones} drones")
    if args.speedup <= 0:
        raise ValueError("--speedup must be > 0")
    if args.endurance is not None and not 60 <= args.endurance <= 36_000:
        raise ValueError("--endurance must be 60..36000 s")
    if args.swap_time is not None and args.swap_time > 0 and args.autopilot:
        raise ValueError("--swap-time needs stub autopilots (the crews swap through them)")
    swap_time_s = sim_swap_time(args.swap_time, stubs=not args.autopilot)
    if swap_time_s < 0 or args.crews < 1:
        raise ValueError("--swap-time must be >= 0 and --crews >= 1")
    ids = {str(i + 1) for i in range(args.drones)}
    faults = [parse_drone_fault(kind, text, ids)
              for kind in DRONE_FAULTS for text in getattr(args, kind)]
    if args.autopilot and any(f.kind == "battery" for f in faults):
        raise ValueError("--battery needs stub autopilots (not --autopilot)")
    partitions = [parse_partition(text, ids) for text in args.partition]
    vehicle_params = _vehicle_params(args.vehicle_params, ids)
    try:
        work = (reviewed_plan(args.plan, skip_refused=args.skip_refused) if args.plan
                else MissionPlan(tuple(pv_plant_layout(args.waypoints, args.seed))))
    except PlanError as exc:
        raise ValueError(f"{exc}; nothing was flown") from None
    try:
        work = work.with_sites(sites_from_options(args.launch))
        if work.sites:  # a pin names a drone of this fleet
            assign_drones(work.sites, sorted(ids, key=int))
    except (PlanError, LaunchSiteError) as exc:
        raise ValueError(f"{exc}; nothing was flown") from None
    try:
        check_sendable(MissionSpec.create("sim", "check", 0.0, work.altitude_m or args.altitude,
                                          work.targets, coverage=work.coverage,
                                          safety=work.safety), DEFAULT_MAX_PAYLOAD)
    except PlanError as exc:
        raise ValueError(f"{args.plan or 'the generated plant'}: {exc}") from None
    out = (args.out or Path(tempfile.mkdtemp(prefix="pvswarm-sim-"))).resolve()
    return SimOptions(
        drones=args.drones, waypoints=work.targets, out=out, speedup=args.speedup,
        altitude_m=work.altitude_m or args.altitude, faults=tuple(faults),
        partitions=tuple(partitions), timeout_s=args.timeout,
        autopilots=tuple(args.autopilot),
        agents=AgentSettings(
            camera_kind=args.camera, partition_policy=args.partition_policy,
            partition_grace_s=args.partition_grace, scope=args.scope, plugin=args.plugin,
            objective=args.objective, on_stranded=args.on_stranded,
            camera_model=work.plan.camera if work.plan is not None else None,
            mavlink_camera=args.mavlink_camera,
            endurance_s=args.endurance, swap_time_s=swap_time_s, crews=args.crews,
        ),
        name=str(args.plan.name) if args.plan else f"generated plant, seed {args.seed}",
        coverage=work.coverage, plan=work.plan,
        safety=work.safety, sites=work.sites, vehicle_params=vehicle_params,
        telemetry=args.telemetry,
    )


def _vehicle_params(texts: list[str], ids: set[str]) -> dict[str, Path]:
    out: dict[str, Path] = {}
    for text in texts:
        drone, sep, path = text.partition("=")
        if not sep or drone not in ids:
            raise ValueError(f"--vehicle-params {text!r}: expected ID=FILE with ID one of the "
                             f"drones ({', '.join(sorted(ids))})")
        if not Path(path).is_file():
            raise ValueError(f"--vehicle-params {text!r}: no such file")
        out[drone] = Path(path).resolve()
    return out


def run(args: argparse.Namespace) -> int:
    from pvswarm.sim_view import SimView

    try:
        options = _options(args)
        web = _live_view(args.web, args.tiles) if args.web else None
    except (ValueError, FaultSpecError) as exc:
        print(f"pvswarm sim: {exc}", file=sys.stderr)
        return 2
    return asyncio.run(_run(options, args.json, SimView(enabled=not args.json), web))


def _live_view(bind_text: str, tiles: str | None) -> Any:
    from fleetsim.runner import MAX_ATTEMPTS
    from ground.web import LiveView, parse_bind

    return LiveView(parse_bind(bind_text), fleet_id="sim", max_attempts=MAX_ATTEMPTS, tiles=tiles)


async def _run(options: Any, as_json: bool, view: Any, web: Any = None) -> int:
    from fleetsim.report import write_report
    from fleetsim.runner import run_simulation

    update, watch = view.update, None
    if web is not None:
        try:
            url = await web.start()
        except OSError as exc:
            print(f"pvswarm sim: cannot serve the live view on {web.bind.host}:{web.bind.port}: "
                  f"{exc.strerror or exc}", file=sys.stderr)
            return 2
        print(f"live view: {url}", file=sys.stderr, flush=True)
        noted = 0

        def update(progress: Any) -> None:
            nonlocal noted
            view.update(progress)
            for event in progress.events[noted:]:  # the faults this launcher injected
                web.note("fault", event.description, event.drone_id, event.at)
            noted = len(progress.events)

        watch = web.watching
    try:
        with view:
            sim = await run_simulation(options, update, watch)
    finally:
        if web is not None:
            await web.stop()
    summary = write_report(sim, plan=options.plan)
    if as_json:
        print(json.dumps(summary, sort_keys=True))
    else:
        view.print_summary(summary)
    if sim.error:
        print(f"pvswarm sim: {sim.error} (summary: {summary['summary']})", file=sys.stderr)
        return 1
    accounted = (summary["waypoints_inspected"] + summary["waypoints_failed"]
                 + summary["waypoints_stranded"])
    ended = summary["outcome"] in ("complete", "stranded")
    return 0 if ended and accounted == summary["waypoints_total"] else 1
