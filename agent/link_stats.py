"""What this drone has sent over SwarmLink, by message type, kept on disk
(`<data_dir>/swarmlink-stats-<incarnation>.json`): rewritten every few seconds and at stop, so
a simulation (or a crew after a flight) reads each incarnation's traffic even after a crash.
"""

from __future__ import annotations

import asyncio
import json
import os
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import structlog

from swarmlink import SwarmLinkNode

log = structlog.get_logger(__name__)

STATS_INTERVAL_S = 2.0
STATS_GLOB = "swarmlink-stats-*.json"
HEARTBEAT_TYPE = "swarmlink.heartbeat"


def stats_path(data_dir: Path, incarnation: int) -> Path:
    return data_dir / f"swarmlink-stats-{incarnation}.json"


def link_record(stats: dict[str, Any], drone_id: str, incarnation: int, started_at: float,
                now: float) -> dict[str, Any]:
    """The file's content: since when (wall seconds) and what was sent, heartbeats as a type."""
    sent = {name: {"messages": t["sent"], "bytes": t["bytes_sent"]}
            for name, t in stats["types"].items() if t["sent"]}
    beats = stats["heartbeats"]
    sent[HEARTBEAT_TYPE] = {"messages": beats["sent"], "bytes": beats["bytes_sent"]}
    return {"drone_id": drone_id, "incarnation": incarnation, "started_at": started_at,
            "written_at": now, "peers": len(stats["peers"]), "sent": sent}


class LinkStatsFile:
    """Writes the node's sent counters to this incarnation's file; `run()` until cancelled."""

    def __init__(self, node: SwarmLinkNode, data_dir: Path, drone_id: str,
                 incarnation: int, interval_s: float = STATS_INTERVAL_S) -> None:
        self.node, self.drone_id, self.incarnation = node, drone_id, incarnation
        self.path = stats_path(data_dir, incarnation)
        self.interval_s = interval_s
        self.started_at = time.time()

    async def run(self) -> None:
        """Never ends the agent: a file that cannot be written is logged and tried again."""
        while True:
            await asyncio.sleep(self.interval_s)
            try:
                await self.write()
            except OSError as exc:
                log.warning("link_stats_not_written", drone_id=self.drone_id,
                            path=str(self.path), error=str(exc))

    async def write(self) -> None:
        record = link_record(self.node.stats(), self.drone_id, self.incarnation,
                             self.started_at, time.time())
        await asyncio.get_running_loop().run_in_executor(None, _write_atomically, self.path,
                                                         json.dumps(record))


def _write_atomically(path: Path, text: str) -> None:
    partial = path.with_suffix(".partial")
    partial.write_text(text, encoding="utf-8")
    os.replace(partial, path)


def read_link_records(data_dir: Path) -> Iterator[dict[str, Any]]:
    """Every incarnation's record in a drone's folder (unreadable ones skipped)."""
    for path in sorted(data_dir.glob(STATS_GLOB)):
        try:
            record = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue
        if isinstance(record, dict) and isinstance(record.get("sent"), dict):
            yield record
