"""`pvswarm agent --config FILE`: run this drone's agent (the systemd service's entry point)."""

from __future__ import annotations

import argparse
import asyncio
import faulthandler
import signal
import sys
from pathlib import Path
from typing import Any

EX_CONFIG = 78  # the unit does not restart on it: a bad config does not heal by itself


def add_parser(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "agent", help="run this drone's agent (what the systemd service starts)",
        description="Connect to the autopilot, join the fleet and fly whatever the fleet "
                    "assigns, until SIGTERM.",
    )
    p.add_argument("--config", type=Path, required=True, help="agent TOML file")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from agent.config import ConfigError, load_config
    from agent.runtime import Agent

    faulthandler.enable()  # a watchdog SIGABRT prints every thread's stack to the journal
    try:
        config = load_config(args.config)
        agent = Agent(config)
    except ConfigError as exc:
        print(f"pvswarm agent: {exc}", file=sys.stderr)
        return EX_CONFIG

    async def main() -> int:
        stop = asyncio.Event()
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGTERM, signal.SIGINT):
            loop.add_signal_handler(sig, stop.set)
        return await agent.run(stop)

    return asyncio.run(main())
