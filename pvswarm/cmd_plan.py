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
    parser.add_argument("--out", required=True, metavar="PLAN.geojson")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    parser.set_defaults(handler=_plan)


def _fail(message: str) -> int:
    return fail("plan", message)


def _plan(args: argparse.Namespace) -> int:
    from survey.files import FileProblem, read_camera, read_plant, write_plan
    from survey.planner import PlanRefused, PlanSettings, plan_coverage
    from survey.summary import plan_summary

    logging.getLogger("fastkml").setLevel(logging.CRITICAL)
    settings = PlanSettings(
        gsd_m=args.gsd_cm / 100.0, front_overlap=args.front_overlap,
        side_overlap=args.side_overlap, max_speed_m_s=args.max_speed,
        ceiling_m=args.ceiling, max_gap_m=args.max_gap, line_heading_deg=args.heading)
    try:
        camera = read_camera(args.camera)
        plant = read_plant(args.plant)
        plan = plan_coverage(plant, camera, settings)
        write_plan(args.out, plan)
    except (FileProblem, PlanRefused) as exc:
        return _fail(str(exc))
    summary = {"plan": str(args.out), **plan_summary(plan)}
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
    return 0
