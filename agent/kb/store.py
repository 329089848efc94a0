"""Durable knowledge base: the mission state in memory, every new fact committed to SQLite (WAL).

Reads are served from memory on the event loop; writes go, in order, through one
writer thread so a slow SD card never stalls the loop. `apply` returns only after
the new facts are committed, so what a drone broadcasts it has already stored.
"""

from __future__ import annotations

import asyncio
import hashlib
import sqlite3
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import msgspec
import structlog

from agent.kb.facts import (
    FACT_KINDS,
    AssignmentFact,
    AuctionRecord,
    CoverageFact,
    DroneFact,
    Facts,
    FailureFact,
    InspectionFact,
    RejectionFact,
)
from agent.kb.state import MissionState

log = structlog.get_logger(__name__)

SCHEMA = """
CREATE TABLE IF NOT EXISTS mission (id INTEGER PRIMARY KEY CHECK (id = 0), body BLOB NOT NULL);
CREATE TABLE IF NOT EXISTS facts (
    kind TEXT NOT NULL, key TEXT NOT NULL, body BLOB NOT NULL, PRIMARY KEY (kind, key)
);
CREATE TABLE IF NOT EXISTS local (key TEXT PRIMARY KEY, value BLOB NOT NULL);
"""


class KnowledgeBase:
    """One drone's knowledge base: `state` for reads, `apply` for durable updates."""

    def __init__(self, path: Path) -> None:
        self.path = path
        path.parent.mkdir(parents=True, exist_ok=True)
        self._db = sqlite3.connect(path, check_same_thread=False, isolation_level=None)
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute("PRAGMA synchronous=NORMAL")
        self._db.executescript(SCHEMA)
        self._writer = ThreadPoolExecutor(max_workers=1, thread_name_prefix="kb-writer")
        self.state = MissionState()
        self._listeners: list[Callable[[Facts], None]] = []
        self._load()

    def _load(self) -> None:
        row = self._db.execute("SELECT body FROM mission WHERE id = 0").fetchone()
        if row is None:
            return
        spec_facts = msgspec.msgpack.decode(row[0], type=Facts)
        batches: dict[str, list[bytes]] = {kind: [] for kind in FACT_KINDS}
        for kind, body in self._db.execute("SELECT kind, body FROM facts"):
            if kind in batches:
                batches[kind].append(body)
        decoded: dict[str, object] = {kind: self._decode_rows(kind, bodies)
                                      for kind, bodies in batches.items()}
        self.state.merge(msgspec.structs.replace(spec_facts, **decoded))
        log.info("kb_loaded", mission_id=self.state.mission_id, path=str(self.path))

    def _decode_rows(self, kind: str, bodies: list[bytes]) -> tuple[msgspec.Struct, ...]:
        facts = []
        for body in bodies:
            try:
                facts.append(msgspec.msgpack.decode(body, type=_FACT_TYPES[kind]))
            except msgspec.DecodeError as exc:
                log.error("kb_row_unreadable", kind=kind, error=str(exc), path=str(self.path))
        return tuple(facts)

    def on_change(self, listener: Callable[[Facts], None]) -> None:
        """Call `listener(new_facts)` after every apply that changed the state."""
        self._listeners.append(listener)

    async def apply(self, facts: Facts) -> Facts:
        """Merge `facts`; once the new ones are committed, return them (empty if none)."""
        new = self.state.merge(facts)
        if not new.is_empty():
            await asyncio.get_running_loop().run_in_executor(self._writer, self._commit, new)
            for listener in self._listeners:
                listener(new)
        return new

    def _commit(self, new: Facts) -> None:
        with self._db:
            self._db.execute("BEGIN")
            if new.spec is not None:
                self._db.execute("DELETE FROM facts")
                spec_only = Facts(mission_id=new.mission_id, spec=new.spec)
                self._db.execute(
                    "INSERT OR REPLACE INTO mission (id, body) VALUES (0, ?)",
                    (msgspec.msgpack.encode(spec_only),),
                )
            rows = []
            for kind in FACT_KINDS:
                for fact in new.of_kind(kind):
                    body = msgspec.msgpack.encode(fact)
                    rows.append((kind, _row_key(fact, body), body))
            self._db.executemany(
                "INSERT OR REPLACE INTO facts (kind, key, body) VALUES (?, ?, ?)", rows
            )

    async def get_local(self, key: str) -> bytes | None:
        """Agent-local value (not shared with peers), e.g. this drone's incarnation counter."""
        def read() -> bytes | None:
            row = self._db.execute("SELECT value FROM local WHERE key = ?", (key,)).fetchone()
            return None if row is None else bytes(row[0])

        return await asyncio.get_running_loop().run_in_executor(self._writer, read)

    async def set_local(self, key: str, value: bytes) -> None:
        def write() -> None:
            with self._db:
                self._db.execute(
                    "INSERT OR REPLACE INTO local (key, value) VALUES (?, ?)", (key, value)
                )

        await asyncio.get_running_loop().run_in_executor(self._writer, write)

    def close(self) -> None:
        self._writer.shutdown(wait=True)
        self._db.close()


def _digest(body: bytes) -> str:
    return hashlib.sha256(body).hexdigest()[:24]


def _row_key(fact: msgspec.Struct, body: bytes) -> str:
    """A register's row is replaced by its newer value: an assignment per waypoint, a pass
    flight's coverage per (pass, drone, flight); every other fact is a row of its own."""
    if isinstance(fact, AssignmentFact):
        return fact.waypoint_id
    if isinstance(fact, CoverageFact):
        return "/".join(fact.key())
    return _digest(body)


_FACT_TYPES: dict[str, type[msgspec.Struct]] = {
    "assignments": AssignmentFact,
    "inspections": InspectionFact,
    "rejections": RejectionFact,
    "failures": FailureFact,
    "auctions": AuctionRecord,
    "drones": DroneFact,
    "coverage": CoverageFact,
}
