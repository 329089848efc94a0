"""`pvswarm auction run`: run the real Auction Behavior offline for N simulated drones."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any


def add_parser(subparsers: Any) -> None:
    parser = subparsers.add_parser("auction", help="distributed auction tools",
                                   description="Distributed auction tools.")
    sub = parser.add_subparsers(dest="auction_command", metavar="ACTION", required=True)
    run = sub.add_parser(
        "run", help="allocate waypoints among N simulated drones with the real protocol",
        description="Run the Auction Behavior for N simulated drones (in-process SwarmLink, or "
                    "one Zenoh process per drone on loopback) and print the allocation.",
    )
    source = run.add_mutually_exclusive_group(required=True)
    source.add_argument("--plan", metavar="FILE",
                        help="GeoJSON (Points or LineStrings), CSV id,lat,lon[,alt_m] or "
                             "QGroundControl .plan")
    source.add_argument("--random", type=int, metavar="M",
                        help="a PV-plant-like layout of M row waypoints")
    run.add_argument("--drones", type=int, required=True, metavar="N")
    run.add_argument("--seed", type=int, default=0, help="layout seed for --random")
    starts = run.add_mutually_exclusive_group()
    starts.add_argument("--launch", action="append", default=[], metavar="LAT,LON",
                        help="a launch site (repeat for more; in place of the plan's): the "
                             "drones are spread over the sites, each starting and returning to "
                             "its own (default: the plan's sites or home, else the south-west "
                             "corner of the waypoints)")
    starts.add_argument("--spread", action="store_true",
                        help="drones start spread over the plant (drone i below waypoint i*M/N), "
                             "as at a re-auction")
    run.add_argument("--objective", choices=["makespan", "total-distance"], default="makespan",
                     help="makespan: the shortest mission (plugin minmax, default); "
                          "total-distance: the paper's sequential greedy auction (plugin sga)")
    run.add_argument("--plugin", help="allocation plugin by name (overrides --objective)")
    run.add_argument("--cost", default="euclidean", help="cost function: euclidean or energy")
    run.add_argument("--transport", choices=["inproc", "zenoh"], default="inproc")
    run.add_argument("--alt", type=float, default=20.0, metavar="M",
                     help="altitude for waypoints that give none (default 20 m)")
    run.add_argument("--starters", metavar="IDS",
                     help="comma-separated drones that start the auction at once (default d1)")
    run.add_argument("--kill", action="append", default=[], metavar="ID@ROUND",
                     help="drone ID dies on receiving a bid of ROUND; or @start (as it joins "
                          "the auction), @digest (during agreement), @agreed (right after it); "
                          "repeatable")
    run.add_argument("--scope", choices=["orphaned", "remaining"], default="orphaned",
                     help="re-auction scope when a drone dies after agreement")
    run.add_argument("--timeout", type=float, default=120.0, metavar="S")
    run.add_argument("--skip-refused", action="store_true",
                     help="allocate a plan without the items it says cannot be flown")
    run.add_argument("--plot", metavar="OUT.png", help="write the route map picture")
    run.add_argument("--json", action="store_true", help="print one JSON object")
    run.add_argument("--verbose", action="store_true",
                     help="log every simulated drone's auction events (default: warnings only)")
    run.set_defaults(handler=_run, quiet_log_level="WARNING")


def _fail(message: str) -> int:
    sys.stderr.write(f"pvswarm auction run: error: {message}\n")
    return 2


def _parse_kills(specs: list[str], drones: int) -> list[tuple[str, int | str]]:
    kills: list[tuple[str, int | str]] = []
    ids = {f"d{i + 1}" for i in range(drones)}
    for spec in specs:
        who, sep, at = spec.partition("@")
        if not sep or who not in ids:
            raise ValueError(f"--kill {spec!r}: expected ID@ROUND with ID one of d1..d{drones}")
        if at in ("start", "digest", "agreed"):
            kills.append((who, at))
        elif at.isdigit():
            kills.append((who, int(at)))
        else:
            raise ValueError(f"--kill {spec!r}: ROUND must be a number, start, digest or agreed")
    return kills


def _run(args: argparse.Namespace) -> int:
    import asyncio

    from agent.kb.facts import UNREACHABLE
    from auction.geo import south_west_corner
    from auction.registry import COSTS, PLUGINS, plugin_for_objective
    from auctionlab.request import DRONE_PREFIX, RunRequest, fleet_at_sites, fleet_spread
    from auctionlab.runner import run_auction_offline
    from ground.mission_plan import MissionPlan
    from ground.plan_file import PlanError
    from ground.pv_layout import pv_plant_layout
    from pvswarm.plan_input import reviewed_plan
    from survey.launch_sites import LaunchSite, LaunchSiteError, assign_drones, sites_from_options

    if not 1 <= args.drones <= 256:
        return _fail("--drones must be in 1..256")
    plugin = args.plugin or plugin_for_objective(args.objective)
    if plugin not in PLUGINS:
        return _fail(f"unknown plugin {plugin!r}; known: {', '.join(sorted(PLUGINS))}")
    if args.cost not in COSTS:
        return _fail(f"unknown cost {args.cost!r}; known: {', '.join(sorted(COSTS))}")
    try:
        sites = sites_from_options(args.launch)
        if args.plan:
            work = reviewed_plan(args.plan, skip_refused=args.skip_refused)
        else:
            if not 0 <= args.random <= 1500:
                return _fail("--random must be in 0..1500")
            work = MissionPlan(tuple(pv_plant_layout(args.random, seed=args.seed)))
        work = work.with_sites(sites)
        kills = _parse_kills(args.kill, args.drones)
    except (PlanError, ValueError) as exc:
        return _fail(str(exc))
    waypoints = work.auction_items(args.alt)
    if not work.sites and not waypoints:
        return _fail("no waypoints and no --launch")
    sites = work.sites or (LaunchSite("launch", *south_west_corner(
        (w.lat, w.lon) for w in waypoints)),)
    try:  # the plan's pins name drones 1..N: auction run's d1..dN
        assigned = assign_drones(sites, [str(i + 1) for i in range(args.drones)])
    except LaunchSiteError as exc:
        return _fail(str(exc))
    launch = assigned[0].lat_lon
    drones = (fleet_spread(waypoints, args.drones) if args.spread
              else fleet_at_sites(assigned, prefix=DRONE_PREFIX))
    starters = tuple(s.strip() for s in args.starters.split(",")) if args.starters else ()
    unknown = [s for s in starters if s not in {d.id for d in drones}]
    if unknown:
        return _fail(f"--starters names unknown drones: {', '.join(unknown)}")
    request = RunRequest(waypoints, drones, plugin=plugin, cost=args.cost,
                         starters=starters, kills=tuple(kills),  # type: ignore[arg-type]
                         scope=args.scope, timeout_s=args.timeout)
    result = asyncio.run(run_auction_offline(request, args.transport))
    if args.plot:
        from ground.report_map import draw_routes

        draw_routes(
            args.plot, {w.id: (w.lat, w.lon) for w in waypoints}, result.routes,
            starts={d.id: (d.lat, d.lon) for d in drones if d.id not in result.killed},
            unassigned=result.unassigned,
            title=f"{plugin}: {args.drones} drones, {len(waypoints)} waypoints - makespan "
                  f"{result.makespan_m:.0f} m, total {result.total_distance_m:.0f} m",
        )
    if args.json:
        listed = [] if args.spread else [
            s.to_json() | {"drones": [f"{DRONE_PREFIX}{d}" for d in s.drones]} for s in assigned]
        sys.stdout.write(json.dumps(result.to_json() | {"launch_sites": listed}) + "\n")
    else:
        _print_table(result)
    for waypoint in result.unassigned:
        print(f"unassigned {waypoint}: {UNREACHABLE} (from {launch[0]:.6f}, {launch[1]:.6f})",
              file=sys.stderr)
    return 0 if result.converged and not result.unassigned else 1


def _print_table(result: Any) -> None:
    from rich.console import Console
    from rich.table import Table

    console = Console()
    table = Table(title=f"auction {result.auction_id or '-'} ({result.plugin}, "
                        f"{result.transport})")
    table.add_column("drone")
    table.add_column("waypoints", justify="right")
    table.add_column("distance m", justify="right")
    table.add_column("route")
    for drone in result.drone_ids:
        if drone in result.killed:
            table.add_row(drone, "-", "-", "[red]killed[/red]")
            continue
        route = result.routes.get(drone, [])
        shown = " ".join(route[:12]) + (f" … (+{len(route) - 12})" if len(route) > 12 else "")
        table.add_row(drone, str(len(route)), f"{result.distances_m.get(drone, 0.0):.1f}", shown)
    console.print(table)
    status = "[green]converged[/green]" if result.converged else (
        f"[red]not converged[/red] {result.detail}")
    console.print(
        f"{status}: {result.waypoints} waypoints, makespan {result.makespan_m:.1f} m, total "
        f"{result.total_distance_m:.1f} m, {result.messages} messages, {result.rounds} rounds, "
        f"{result.auctions} auction(s), {result.wall_s:.3f} s"
        + (f", unassigned {len(result.unassigned)}" if result.unassigned else "")
    )
