"""A SwarmLink node in its own process, driven by JSON lines on stdin, reporting on stdout.

Commands: {"cmd": "note", "text": T, "to": [ids] | null}, {"cmd": "burst", "n": N, "to": ...},
{"cmd": "auction", "auction": A} (a broadcast Start then a Bid directed to every peer),
{"cmd": "summary", "id": K} (answered by {"ev": "reply", "id": K, "data": {...}}),
{"cmd": "stop"}. Membership events are also pushed as {"ev": "member", ...} lines.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import logging
import sys
import threading
import time
from typing import Any

import structlog

from swarmlink import SwarmLinkConfig, SwarmLinkNode
from tests.swarmlink.msgs import Bid, Burst, Note, Recorder, Start


def emit(event: dict[str, Any]) -> None:
    sys.stdout.write(json.dumps(event) + "\n")
    sys.stdout.flush()


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    parser.add_argument("--id", required=True)
    parser.add_argument("--fleet", default="testfleet")
    parser.add_argument("--secret", default="test-fleet-secret-0123456789")
    parser.add_argument("--role", default="drone")
    parser.add_argument("--listen", action="append", default=[])
    parser.add_argument("--connect", action="append", default=[])
    parser.add_argument("--lease-ms", type=int, default=1000)
    parser.add_argument("--staleness-s", type=float, default=30.0)
    return parser.parse_args(argv)


def config_from(args: argparse.Namespace) -> SwarmLinkConfig:
    return SwarmLinkConfig(
        drone_id=args.id, fleet_id=args.fleet, fleet_secret=args.secret.encode(),
        role=args.role, listen=tuple(args.listen), connect=tuple(args.connect),
        lease_ms=args.lease_ms, staleness_s=args.staleness_s,
    )


def read_commands(loop: asyncio.AbstractEventLoop, commands: asyncio.Queue[dict[str, Any]]) -> None:
    for line in sys.stdin:
        if line.strip():
            loop.call_soon_threadsafe(commands.put_nowait, json.loads(line))
    loop.call_soon_threadsafe(commands.put_nowait, {"cmd": "stop"})


async def serve(args: argparse.Namespace) -> None:
    node = SwarmLinkNode(config_from(args))
    client = node.client()
    recorder = Recorder(client)
    client.on_membership(
        lambda e: emit({"ev": "member", "kind": e.kind, "peer": e.peer, "t": time.time()})
    )
    commands: asyncio.Queue[dict[str, Any]] = asyncio.Queue()
    loop = asyncio.get_running_loop()
    threading.Thread(target=read_commands, args=(loop, commands), daemon=True).start()
    async with node:
        emit({"ev": "ready", "incarnation": node.incarnation, "t": time.time()})
        while (cmd := await commands.get())["cmd"] != "stop":
            to = cmd.get("to")
            if cmd["cmd"] == "note":
                client.forward(Note, Note(text=cmd["text"]), to)
            elif cmd["cmd"] == "burst":
                for i in range(cmd["n"]):
                    client.forward(Burst, Burst(index=i, total=cmd["n"]), to)
            elif cmd["cmd"] == "auction":
                client.forward(Start, Start(auction=cmd["auction"]))
                client.forward(Bid, Bid(auction=cmd["auction"], cost=1.0), client.peers)
            elif cmd["cmd"] == "summary":
                data = recorder.summary()
                data["metrics"] = node.stats()
                emit({"ev": "reply", "id": cmd["id"], "data": data})


def main() -> None:
    structlog.configure(
        wrapper_class=structlog.make_filtering_bound_logger(logging.WARNING),
        logger_factory=structlog.PrintLoggerFactory(file=sys.stderr),
    )
    asyncio.run(serve(parse_args()))


if __name__ == "__main__":
    main()
