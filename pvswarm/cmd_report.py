"""`pvswarm report`: the mission report folder from collected capture folders (frames and
their sidecars), with coverage against a coverage plan when one is given. The report
itself lives in `ground.report`."""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path
from typing import Any

from pvswarm.errors import fail


def add_parser(subparsers: Any) -> None:
    parser = subparsers.add_parser(
        "report", help="write the mission report from capture folders",
        description="Read every capture sidecar under CAPTURES_DIR and write the report "
                    "folder: footprints and routes (GeoJSON, KML), OpenDroneMap's geo.txt, a "
                    "PV-Hawk layout of thermal frames, the map, coverage against --plan. Exit "
                    "0 written (unusable files are listed, not fatal), 2 bad arguments or plan.")
    parser.add_argument("captures", metavar="CAPTURES_DIR",
                        help="a folder of captures (frames with their .json sidecars), at any "
                             "depth: one drone's store or the folders of several")
    parser.add_argument("--plan", metavar="PLAN.geojson", default=None,
                        help="the coverage plan flown (pvswarm plan): coverage and gaps")
    parser.add_argument("--out", required=True, metavar="DIR")
    parser.add_argument("--irradiance", type=float, default=None, metavar="W/M2",
                        help="irradiance measured on site (IEC TS 62446-3 wants >= 600)")
    parser.add_argument("--ambient-temp", type=float, default=None, metavar="C",
                        help="ambient temperature measured on site, °C")
    parser.add_argument("--wind", type=float, default=None, metavar="M/S",
                        help="wind speed measured on site, m/s")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    parser.set_defaults(handler=_report)


def _fail(message: str) -> int:
    return fail("report", message)


def _report(args: argparse.Namespace) -> int:
    from ground.report import Conditions, write_report
    from survey.files import FileProblem, read_plan

    logging.getLogger("fastkml").setLevel(logging.CRITICAL)
    captures = Path(args.captures)
    if not captures.is_dir():
        return _fail(f"{captures}: not a folder of captures")
    try:
        conditions = None
        if any(v is not None for v in (args.irradiance, args.ambient_temp, args.wind)):
            conditions = Conditions(args.irradiance, args.ambient_temp, args.wind)
        plan = read_plan(args.plan) if args.plan is not None else None
    except (ValueError, FileProblem) as exc:
        return _fail(str(exc))
    out = Path(args.out)
    try:
        report = write_report(captures, out, plan=plan, conditions=conditions)
    except OSError as exc:
        return _fail(f"{out}: cannot write the report ({exc.strerror or exc})")
    if args.json:
        print(json.dumps({"report": str(out), **report.summary}))
        return 0
    print(f"{out}: report written")
    sys.stdout.write((out / "report.txt").read_text(encoding="utf-8"))
    return 0
