"""`pvswarm plan`: from a plant's tables and a camera to a coverage plan file (passes at the
altitude and speed the ground resolution needs). The planning lives in `survey`."""

from __future__ import annotations

import argparse
import json
import logging
from typing import Any

from pvswarm.errors import fail


def add_parser(subparsers: Any) -> None:
    from survey.defaults import (
        DEFAULT_CEILING_M,
        DEFAULT_FRONT_OVERLAP,
        DEFAULT_MAX_GAP_M,
        DEFAULT_SIDE_OVERLAP,
    )

    parser = subparsers.add_parser(
        "plan", help="plan a coverage mission over a plant's tables",
        description="Lay flight lines along the plant's rows so that every table is imaged at "
                    "the asked ground resolution, and write the plan (GeoJSON: passes, "
                    "targets, settings). Exit 0 written, 2 bad plant, camera or arguments.")
    parser.add_argument("plant", metavar="PLANT",
                        help="GeoJSON FeatureCollection of table Polygons/MultiPolygons, or "
                             "KML/KMZ placemarks")
    parser.add_argument("--camera", required=True, metavar="NAME|FILE",
                        help="a preset (thermal-640, rgb-20mp) or a camera TOML file")
    parser.add_argument("--gsd-cm", type=float, required=True, metavar="G",
                        help="ground sampling distance to reach, cm per pixel")
    parser.add_argument("--front-overlap", type=float, default=DEFAULT_FRONT_OVERLAP,
                        metavar="F", help=f"along the line (default {DEFAULT_FRONT_OVERLAP})")
    parser.add_argument("--side-overlap", type=float, default=DEFAULT_SIDE_OVERLAP,
                        metavar="S", help=f"between lines (default {DEFAULT_SIDE_OVERLAP})")
    parser.add_argument("--max-speed", type=float, default=None, metavar="V",
                        help="ground speed cap, m/s (the blur limit always applies)")
    parser.add_argument("--ceiling", type=float, default=DEFAULT_CEILING_M, metavar="M",
                        help=f"highest altitude allowed above home, m (default "
                             f"{DEFAULT_CEILING_M:g})")
    parser.add_argument("--max-gap", type=float, default=None, metavar="M",
                        help="gaps without tables up to this are flown over; longer ones cut "
                             f"the line into passes (default {DEFAULT_MAX_GAP_M:g} m along the "
                             "rows; with --heading, what one frame spans)")
    parser.add_argument("--heading", type=float, default=None, metavar="DEG",
                        help="compass heading of every flight line (default: along each "
                             "block's rows)")
    fleet = parser.add_argument_group(
        "mission time", "with --drones: the fleet's auction run on the plan, its routes cut into "
        "sorties, the predicted mission time, sorties per drone and when each swap is due")
    fleet.add_argument("--drones", type=int, default=None, metavar="N",
                       help="predict the mission of N drones")
    fleet.add_argument("--endurance", type=float, default=None, metavar="S",
                       help="flight time on a full battery, s (default: the agent's)")
    fleet.add_argument("--swap-time", type=float, default=60.0, metavar="S",
                       help="seconds a battery swap takes (default 60)")
    fleet.add_argument("--crews", type=int, default=1, metavar="K",
                       help="people swapping batteries at once at each launch site (default 1)")
    parser.add_argument("--launch", action="append", default=[], metavar="LAT,LON",
                        help="a launch site, written into the plan (repeat for more); with "
                             "--drones the drones are spread over the sites (default: 15 m "
                             "south-west of the plant, as the simulation)")
    parser.add_argument("--out", required=True, metavar="PLAN.geojson")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    parser.set_defaults(handler=_plan, quiet_log_level="WARNING")


def _fail(message: str) -> int:
    return fail("plan", message)


def _plan(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from ground.mission_plan import coverage_work
    from ground.plan_values import PlanError
    from survey.files import FileProblem, read_camera, read_plant, write_plan
    from survey.launch_sites import LaunchSiteError, sites_from_options
    from survey.planner import PlanRefused, PlanSettings, plan_coverage
    from survey.summary import plan_summary

    logging.getLogger("fastkml").setLevel(logging.CRITICAL)
    settings = PlanSettings(
        gsd_m=args.gsd_cm / 100.0, front_overlap=args.front_overlap,
        side_overlap=args.side_overlap, max_speed_m_s=args.max_speed,
        ceiling_m=args.ceiling, max_gap_m=args.max_gap, line_heading_deg=args.heading)
    if args.drones is not None and not (1 <= args.drones <= 100 and args.crews >= 1
                                        and args.swap_time > 0):
        return _fail("--drones must be 1..100, --crews >= 1 and --swap-time > 0")
    try:
        sites = sites_from_options(args.launch)
        camera = read_camera(args.camera)
        plant = read_plant(args.plant)
        plan = plan_coverage(plant, camera, settings)
        plan = replace(plan, launch_sites=coverage_work(plan).with_sites(sites).launch_sites)
        write_plan(args.out, plan)
    except (FileProblem, PlanRefused, PlanError, LaunchSiteError) as exc:
        return _fail(str(exc))
    summary = {"plan": str(args.out), **plan_summary(plan)}
    if plan.launch_sites:
        summary["launch_sites"] = [s.to_json() for s in plan.launch_sites]
    if args.drones is not None:
        try:
            summary["fleet"] = _fleet_forecast(args, plan)
        except ValueError as exc:
            return _fail(str(exc))
    if args.json:
        print(json.dumps(summary))
        return 0
    print(f"{summary['plan']}: {summary['passes']} passes, {summary['pass_length_m']:.0f} m, "
          f"{summary['captures_planned']} captures over {summary['targets']} tables "
          f"({summary['target_area_m2'] / 10_000:.2f} ha of tables)")
    along, across = summary["footprint_m"]
    print(f"  {camera.name} at {summary['altitude_m']:g} m for {summary['gsd_cm']:g} cm/px: "
          f"footprint {along:g} m along x {across:g} m across, lines {summary['line_spacing_m']:g}"
          f" m apart, a capture every {summary['capture_spacing_m']:g} m")
    print(f"  speed {summary['speed_m_s']:g} m/s (limited by {summary['speed_limited_by']}; "
          f"blur limit {summary['blur_limit_m_s']:g} m/s), {summary['pass_time_s'] / 60:.1f} min "
          f"on the passes; planned coverage {summary['planned_coverage']:.4%}")
    if "fleet" in summary:
        _print_fleet(summary["fleet"])
    elif plan.launch_sites:
        print(f"  launch sites: {', '.join(s.describe() for s in plan.launch_sites)}")
    return 0


def _fleet_forecast(args: argparse.Namespace, plan: Any) -> dict[str, Any]:
    """The predicted mission of `args.drones` drones on `plan` (`auctionlab.forecast`)."""
    import asyncio

    from agent.config import FlightConfig
    from agent.sorties import SortieSettings
    from auctionlab.forecast import forecast_fleet
    from fleetsim.runner import DEFAULT_SITE_NAME, launch_point
    from ground.mission_plan import coverage_work
    from survey.launch_sites import LaunchSite, site_of

    work = coverage_work(plan)
    sites = work.sites or (LaunchSite(DEFAULT_SITE_NAME, *launch_point(work.targets)),)
    flight = FlightConfig()
    settings = SortieSettings(
        endurance_s=args.endurance or flight.endurance_s, reserve_pct=flight.battery_reserve_pct,
        cruise_m_s=flight.cruise_speed_m_s, hover_s=flight.capture_hover_s,
        altitude_m=plan.altitude_m, swap_time_s=args.swap_time, crews=args.crews)
    got = asyncio.run(forecast_fleet(work, args.drones, sites, settings))
    f = got.forecast
    at = site_of(got.sites)
    return {
        "drones": args.drones, "endurance_s": settings.endurance_s,
        "swap_time_s": settings.swap_time_s, "crews": settings.crews,
        "launch": list(got.sites[0].lat_lon), "launch_sites": [s.to_json() for s in got.sites],
        "mission_time_predicted_s": round(f.mission_time_s, 1),
        "sorties": {d: len(s) for d, s in f.sorties.items()},
        "swaps": [{"drone": s.drone_id, "site": at[s.drone_id].name,
                   "landed_at_s": round(s.landed_at, 1), "starts_at_s": round(s.starts_at, 1),
                   "done_at_s": round(s.done_at, 1), "crew": s.crew} for s in f.swaps],
        "ground_time_s": {d: round(f.ground_time_s(d), 1) for d in f.sorties},
        "unflyable": list(f.unflyable), "unassigned": list(got.unassigned),
    }


def _print_fleet(fleet: dict[str, Any]) -> None:
    minutes = fleet["mission_time_predicted_s"] / 60
    sorties = fleet["sorties"]
    print(f"  {fleet['drones']} drones, {fleet['endurance_s']:g} s batteries, swaps of "
          f"{fleet['swap_time_s']:g} s by {fleet['crews']} crew(s) per site: "
          f"mission {minutes:.1f} min, "
          f"{sum(sorties.values())} sorties ({', '.join(f'{d}: {n}' for d, n in sorties.items())})")
    for site in fleet["launch_sites"]:
        drones = ", ".join(site["drones"]) or "none"
        print(f"    site {site['name']} ({site['lat']:.6f}, {site['lon']:.6f}): drones {drones}")
    for drone in sorties:
        due = [f"{s['landed_at_s'] / 60:.1f}" for s in fleet["swaps"] if s["drone"] == drone]
        if due:
            print(f"    drone {drone}: swaps due at {', '.join(due)} min")
    for key, what in (("unflyable", "longer than a battery"), ("unassigned", "not assigned")):
        if fleet[key]:
            print(f"  {len(fleet[key])} passes {what}: {', '.join(fleet[key][:5])}")
