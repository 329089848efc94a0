"""Offline auctions over real Zenoh: one process per drone, each with its own SwarmLinkNode on
loopback (multicast scouting off, tcp/127.0.0.1 on a free port, full mesh of connects).

Parent and worker speak JSON lines: the parent writes commands on the worker's stdin (`Go`
with waypoints and participants, `Leave`), the worker writes the lab's typed events on stdout
(`auctionlab/events.py`: ready, started, converged, ended, membership, metrics). A worker
told to die at round R SIGKILLs itself on receiving a bid of round R, so a kill lands
mid-round, with its own traffic half sent (or at "start", "digest", "agreed": see
RunRequest).
Run a worker by hand with `python -m auctionlab.zenoh_fleet JOB.json`.
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import json
import os
import shutil
import signal
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import IO, Any

import msgspec

from auction.model import Participant, Waypoint
from auction.sortie_clock import SortieTerms
from auctionlab.events import (
    AnyLabEvent,
    Converged,
    Ended,
    Exited,
    Failed,
    LabEvent,
    Metrics,
    PeerChanged,
    Ready,
    Started,
)
from auctionlab.request import RunRequest
from fleetsim.ports import free_loopback_ports

_READY_TIMEOUT_S = 60.0
_EXIT_TIMEOUT_S = 10.0
_LINE_LIMIT_BYTES = 16 * 2**20  # one JSON line per command or event: a plant's passes and routes


class Go(msgspec.Struct, frozen=True, kw_only=True, tag_field="cmd", tag="go"):
    """Parent to worker: start an auction."""

    reason: str
    epoch: int
    waypoints: list[Waypoint]
    participants: list[Participant]


class Leave(msgspec.Struct, frozen=True, kw_only=True, tag_field="cmd", tag="exit"):
    """Parent to worker: report your metrics and exit."""


Command = Go | Leave
_read_event = msgspec.json.Decoder(AnyLabEvent).decode
_read_command = msgspec.json.Decoder(Command).decode


class ZenohLabFleet:
    """N worker processes, one SwarmLinkNode each; every process is killed on close()."""

    def __init__(self, request: RunRequest) -> None:
        self.request = request
        self.events: asyncio.Queue[AnyLabEvent] = asyncio.Queue()
        self.procs: dict[str, asyncio.subprocess.Process] = {}
        self.exited: set[str] = set()
        self._dir = Path(tempfile.mkdtemp(prefix="pvswarm-auction-"))
        self._logs: list[IO[bytes]] = []
        self._readers: list[asyncio.Task[None]] = []
        self._ready: set[str] = set()
        self._ready_event = asyncio.Event()

    async def start(self) -> None:
        """Start every worker and wait until each sees all the others; a fleet that fails to
        form (a port taken meanwhile, a worker that died) is torn down and tried once more."""
        for attempt in (1, 2):
            try:
                await self._start_once()
                return
            except RuntimeError:
                if attempt == 2:
                    raise
                await self._stop_workers()

    async def _stop_workers(self) -> None:
        for proc in self.procs.values():
            if proc.returncode is None:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(proc.pid, signal.SIGKILL)
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(proc.wait(), 5.0)
        for task in self._readers:
            task.cancel()
        for task in self._readers:
            with contextlib.suppress(asyncio.CancelledError):
                await task
        for log in self._logs:
            log.close()
        self.procs.clear()
        self._readers.clear()
        self._logs.clear()
        self._ready.clear()
        self._ready_event.clear()
        self.exited.clear()
        while not self.events.empty():
            self.events.get_nowait()

    def _log_tails(self) -> str:
        tails = []
        for d in sorted(self.procs):
            path = self._dir / f"{d}.log"
            text = path.read_text(errors="replace").strip().splitlines() if path.exists() else []
            if text:
                tails.append(f"{d}: {text[-1][-300:]}")
        return "; ".join(tails[:5])

    async def _start_once(self) -> None:
        req = self.request
        ids = [d.id for d in req.drones]
        ports = dict(zip(ids, free_loopback_ports(len(ids)), strict=True))
        secret = os.urandom(32).hex()
        fleet = f"auction-{os.getpid()}-{int(time.monotonic() * 1000) % 10**8}"
        kills = dict(req.kills)
        for i, d in enumerate(ids):
            job = {
                "drone": d, "fleet": fleet, "secret": secret, "lease_ms": req.lease_ms,
                "listen": f"tcp/127.0.0.1:{ports[d]}",
                "connect": [f"tcp/127.0.0.1:{ports[o]}" for o in ids[:i]],
                "peers": len(ids) - 1, "kill_at": kills.get(d),
                "core": msgspec.to_builtins(req.core), "plugin": req.plugin, "cost": req.cost,
                "sorties": msgspec.to_builtins(req.sorties),
            }
            path = self._dir / f"{d}.json"
            path.write_text(json.dumps(job))
            log = (self._dir / f"{d}.log").open("wb")
            self._logs.append(log)
            self.procs[d] = await asyncio.create_subprocess_exec(
                sys.executable, "-m", "auctionlab.zenoh_fleet", str(path),
                stdin=asyncio.subprocess.PIPE, stdout=asyncio.subprocess.PIPE, stderr=log,
                start_new_session=True, limit=_LINE_LIMIT_BYTES,
            )
            self._readers.append(asyncio.get_running_loop().create_task(self._read(d)))
        deadline = time.monotonic() + _READY_TIMEOUT_S
        while not self._ready_event.is_set():
            if self.exited or time.monotonic() > deadline:
                missing = sorted(set(ids) - self._ready)
                raise RuntimeError(f"zenoh workers not ready: {missing} (exited: "
                                   f"{sorted(self.exited)}); {self._log_tails()}")
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._ready_event.wait(), 0.2)

    async def _read(self, drone: str) -> None:
        proc = self.procs[drone]
        assert proc.stdout is not None
        while line := await proc.stdout.readline():
            try:
                ev = _read_event(line)
            except msgspec.DecodeError:
                continue
            if isinstance(ev, Ready):
                self._ready.add(drone)
                if len(self._ready) == len(self.procs):
                    self._ready_event.set()
                continue
            self.events.put_nowait(ev)
        rc = await proc.wait()
        self.exited.add(drone)
        self.events.put_nowait(Exited(drone=drone, t=time.monotonic(), rc=rc))

    def _command(self, drone: str, cmd: Command) -> None:
        proc = self.procs[drone]
        if drone in self.exited or proc.stdin is None or proc.returncode is not None:
            return
        with contextlib.suppress(ConnectionError, RuntimeError):
            proc.stdin.write(msgspec.json.encode(cmd) + b"\n")

    def go(self, drones: Sequence[str], waypoints: Sequence[Waypoint],
           participants: Sequence[Participant], reason: str, epoch: int) -> None:
        cmd = Go(reason=reason, epoch=epoch, waypoints=list(waypoints),
                 participants=list(participants))
        for d in drones:
            self._command(d, cmd)

    def alive(self) -> set[str]:
        return set(self.procs) - self.exited

    async def finish(self) -> dict[str, int]:
        sent: dict[str, int] = {}
        for d in self.alive():
            self._command(d, Leave())
        deadline = time.monotonic() + _EXIT_TIMEOUT_S
        while self.alive() and time.monotonic() < deadline:
            try:
                ev = await asyncio.wait_for(self.events.get(), deadline - time.monotonic())
            except TimeoutError:
                break
            if isinstance(ev, Metrics):
                sent[ev.drone] = ev.sent
        return sent

    async def close(self) -> None:
        self.exited.update(self.procs)
        await self._stop_workers()
        shutil.rmtree(self._dir, ignore_errors=True)


# ---- the worker process -----------------------------------------------------------------


def _emit(event: LabEvent) -> None:
    sys.stdout.buffer.write(msgspec.json.encode(event) + b"\n")
    sys.stdout.buffer.flush()


def _die() -> None:
    os.kill(os.getpid(), signal.SIGKILL)


async def _worker(job: dict[str, Any]) -> None:
    from auction.behaviour import AuctionBehaviour, AuctionEvent, AuctionFailed
    from auction.events import AuctionConverged, AuctionEnded, AuctionStarted
    from auction.messages import AuctionDigest, Bid
    from auction.run import CoreConfig
    from swarmlink import MembershipEvent, SwarmLinkConfig, SwarmLinkNode

    drone = job["drone"]
    config = SwarmLinkConfig(
        drone_id=drone, fleet_id=job["fleet"], fleet_secret=bytes.fromhex(job["secret"]),
        listen=(job["listen"],), connect=tuple(job["connect"]), multicast_scouting=False,
        lease_ms=job["lease_ms"],
    )
    kill_at = job["kill_at"]
    loop = asyncio.get_running_loop()
    tasks: set[asyncio.Task[None]] = set()
    async with SwarmLinkNode(config) as node:
        beh = AuctionBehaviour(node.client(), config=msgspec.convert(job["core"], CoreConfig))
        sorties = msgspec.convert(job.get("sorties"), SortieTerms | None)

        def on_event(ev: AuctionEvent) -> None:
            sent = beh.metrics.messages_sent
            if isinstance(ev, AuctionStarted):
                _emit(Started(drone=drone, t=time.monotonic(), sent=sent))
                if kill_at == "start":
                    _die()
            elif isinstance(ev, AuctionConverged):
                _emit(Converged.of(drone, ev.assignment, time.monotonic(), sent))
                if kill_at == "agreed":
                    _die()
            elif isinstance(ev, AuctionEnded):
                _emit(Ended.of(drone, ev, time.monotonic(), sent))

        def on_membership(ev: MembershipEvent) -> None:
            _emit(PeerChanged(drone=drone, t=time.monotonic(), kind=ev.kind, peer=ev.peer))

        def on_bid(msg: Bid, _sender: str) -> None:
            if isinstance(kill_at, int) and msg.round >= kill_at:
                _die()

        beh.subscribe(on_event)
        node.client().on_membership(on_membership)
        if isinstance(kill_at, int):
            node.client().register(Bid, on_bid)
        elif kill_at == "digest":
            node.client().register(AuctionDigest, lambda _msg, _sender: _die())
        await beh.start()
        all_seen = asyncio.Event()

        def on_peer(_ev: MembershipEvent) -> None:
            if len(node.peers) >= job["peers"]:
                all_seen.set()

        node.client().on_membership(on_peer)
        on_peer(MembershipEvent("joined", drone))
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(all_seen.wait(), _READY_TIMEOUT_S)
        _emit(Ready(drone=drone, t=time.monotonic(), peers=sorted(node.peers)))

        async def go(cmd: Go) -> None:
            try:
                await beh.run_auction(cmd.waypoints, cmd.participants, cmd.reason,
                                      plugin=job["plugin"], cost=job["cost"], epoch=cmd.epoch,
                                      sorties=sorties)
            except (AuctionFailed, ValueError) as exc:
                _emit(Failed(drone=drone, t=time.monotonic(), error=str(exc)))

        reader = asyncio.StreamReader(limit=_LINE_LIMIT_BYTES)
        await loop.connect_read_pipe(functools.partial(asyncio.StreamReaderProtocol, reader),
                                     sys.stdin)
        while line := await reader.readline():
            cmd = _read_command(line)
            if isinstance(cmd, Go):
                task = loop.create_task(go(cmd))
                tasks.add(task)
                task.add_done_callback(tasks.discard)
            else:
                break
        for task in list(tasks):
            task.cancel()
        await beh.stop()
        _emit(Metrics(drone=drone, t=time.monotonic(), sent=beh.metrics.messages_sent,
                      by_type=dict(beh.metrics.sent), received=dict(beh.metrics.received),
                      swarmlink=msgspec.to_builtins(node.stats())))


def main(argv: list[str]) -> int:
    from agent.logs import configure_logging

    configure_logging("json", os.environ.get("PVSWARM_AUCTION_LOG", "WARNING"))
    job = json.loads(Path(argv[0]).read_text())
    asyncio.run(_worker(job))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
