"""Entry point of the `pvswarm` command: builds the parser from the subcommand modules."""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import re
import sys
from collections.abc import Sequence

import pvswarm
from agent.logs import configure_logging


def subcommand_modules() -> list[str]:
    """Modules of `pvswarm` named `cmd_*`: each defines `add_parser(subparsers)`.

    A module sets `handler` on its parser; heavy imports (MAVSDK, Zenoh, OpenCV)
    happen inside the handlers so `pvswarm --help` stays fast.
    """
    return sorted(
        m.name for m in pkgutil.iter_modules(pvswarm.__path__) if m.name.startswith("cmd_")
    )


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="pvswarm",
        description="Ground-station-free coordination for PV-inspection drone fleets.",
    )
    parser.add_argument(
        "--log-format", choices=["auto", "console", "json"], default="auto",
        help="log line format on stderr (auto: console on a terminal, JSON otherwise)",
    )
    parser.add_argument(
        "--log-level", default=None,
        help="DEBUG, INFO, WARNING or ERROR (default INFO; commands with a live view of their "
             "own, such as sim, log warnings only unless --verbose)",
    )
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in subcommand_modules():
        importlib.import_module(f"pvswarm.{name}").add_parser(subparsers)
    return parser


def log_level(args: argparse.Namespace) -> str:
    """The chosen --log-level, else the command's quiet default unless --verbose, else INFO."""
    if args.log_level:
        return str(args.log_level)
    if getattr(args, "verbose", False):
        return "INFO"
    return str(getattr(args, "quiet_log_level", "INFO"))


COORDINATE_OPTIONS = frozenset({"--launch", "--home", "--origin"})
_COORDINATES = re.compile(r"^-\d+(\.\d*)?(,-?\d+(\.\d*)?)+$")


def glue_coordinates(argv: Sequence[str]) -> list[str]:
    """`--launch -27.37,-70.33` as `--launch=-27.37,-70.33`: argparse takes a value that
    starts with "-" (any site south of the equator) for an option and refuses the command."""
    out: list[str] = []
    for token in argv:
        if out and out[-1] in COORDINATE_OPTIONS and _COORDINATES.match(token):
            out[-1] = f"{out[-1]}={token}"
        else:
            out.append(token)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(glue_coordinates(sys.argv[1:] if argv is None else argv))
    handler = getattr(args, "handler", None)
    if handler is None:
        parser.print_help()
        return 2
    configure_logging(args.log_format, log_level(args))
    try:
        return int(handler(args))
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
