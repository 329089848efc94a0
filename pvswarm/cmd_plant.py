"""`pvswarm plant example`: write a synthetic plant (tables as GeoJSON polygons) to try
`pvswarm plan` and the simulation on. The layouts live in `survey.synth`."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any


def add_parser(subparsers: Any) -> None:
    from survey.defaults import EXAMPLE_PLANTS

    parser = subparsers.add_parser("plant", help="plant layouts: write an example plant",
                                   description="Plant layout tools.")
    sub = parser.add_subparsers(dest="plant_command", metavar="ACTION", required=True)
    example = sub.add_parser(
        "example", help="write a synthetic plant as GeoJSON",
        description="fixed-tilt: about 2 ha, 14 rows of 25 m x 4 m tables, a road across; "
                    "tracker: about 3 ha of 80 m x 2.4 m north-south trackers in two "
                    "sections; large: about 50 ha of fixed-tilt blocks with roads between.")
    example.add_argument("kind", choices=EXAMPLE_PLANTS)
    example.add_argument("--origin", metavar="LAT,LON", default=None,
                         help="south-west corner of the layout (default near Seville; "
                              "write --origin=-33.9,18.6 for a southern latitude)")
    example.add_argument("--out", required=True, metavar="PLANT.geojson")
    example.set_defaults(handler=_example)


def _origin(text: str | None) -> tuple[float, float] | None:
    """(lon, lat) from 'LAT,LON', or None for the default."""
    if text is None:
        return None
    try:
        lat, lon = (float(v) for v in text.split(","))
    except ValueError:
        raise ValueError(f"--origin {text!r}: expected LAT,LON in degrees") from None
    if not (-85.0 <= lat <= 85.0 and -180.0 <= lon <= 180.0):
        raise ValueError(f"--origin {text!r}: LAT in -85..85, LON in -180..180")
    return lon, lat


def _example(args: argparse.Namespace) -> int:
    from survey.files import FileProblem, write_json
    from survey.synth import EXAMPLES

    try:
        origin = _origin(args.origin)
        doc = EXAMPLES[args.kind](origin) if origin else EXAMPLES[args.kind]()
        write_json(args.out, doc)
    except (ValueError, FileProblem) as exc:
        sys.stderr.write(f"pvswarm plant example: error: {exc}\n")
        return 2
    print(json.dumps({"plant": str(args.out), "tables": len(doc["features"]),
                      "name": doc["name"]}))
    return 0
