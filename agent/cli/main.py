"""Entry point of the `pvswarm` command: builds the parser from the subcommand modules."""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from collections.abc import Sequence

import agent.cli
from agent.logs import configure_logging


def subcommand_modules() -> list[str]:
    """Modules of `agent.cli` named `cmd_*`: each defines `add_parser(subparsers)`.

    A module sets `handler` on its parser; heavy imports (MAVSDK, Zenoh, OpenCV)
    happen inside the handlers so `pvswarm --help` stays fast.
    """
    return sorted(
        m.name for m in pkgutil.iter_modules(agent.cli.__path__) if m.name.startswith("cmd_")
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
    parser.add_argument("--log-level", default="INFO", help="DEBUG, INFO, WARNING or ERROR")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in subcommand_modules():
        importlib.import_module(f"agent.cli.{name}").add_parser(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    handler = getattr(args, "handler", None)
    if handler is None:
        parser.print_help()
        return 2
    configure_logging(args.log_format, args.log_level)
    try:
        return int(handler(args))
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
