"""One fleet-test interface, two transports: in-process nodes, or SwarmLinkNode processes.

Behaviour tests drive a `Fleet` (add nodes, send, kill, freeze, replay, read what each node
saw) and run unchanged over `InProcFleet` and `ZenohFleet`.
"""

from __future__ import annotations

import abc
import asyncio
import contextlib
import json
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from swarmlink import InProcNetwork, InProcNode
from tests.support import REPO_ROOT, ProcessGroup, free_port
from tests.swarmlink.msgs import Bid, Burst, Note, Recorder, Start

SECRET = "test-fleet-secret-0123456789"
Summary = dict[str, Any]


class Fleet(abc.ABC):
    transport: str

    @abc.abstractmethod
    async def add(
        self, drone_id: str, *, role: str = "drone", secret: str = SECRET,
        lease_ms: int = 1000, staleness_s: float = 30.0,
    ) -> None:
        """Start a node and return once it runs."""

    @abc.abstractmethod
    async def command(self, drone_id: str, cmd: dict[str, Any]) -> None:
        """Run a peer_program command (note, burst, auction) at a node."""

    @abc.abstractmethod
    async def summary(self, drone_id: str) -> Summary:
        """What the node saw: notes, events, bursts, auction_log, peers, metrics."""

    @abc.abstractmethod
    async def kill(self, drone_id: str) -> None: ...

    @abc.abstractmethod
    async def freeze(self, drone_id: str) -> None: ...

    @abc.abstractmethod
    async def thaw(self, drone_id: str) -> None: ...

    @abc.abstractmethod
    async def stop(self, drone_id: str) -> None: ...

    @abc.abstractmethod
    async def start_capture(self) -> None:
        """Start a passive listener (no fleet secret) and return once it hears every node.

        To know that, every running node sends a probe note addressed to nobody (delivered
        to no one, so no test sees it) until the listener has captured one of each.
        """

    @abc.abstractmethod
    async def replay(self) -> int:
        """Put every captured frame back on the network; returns how many."""

    async def replay_until(
        self, drone_id: str, predicate: Callable[[Summary], bool], attempts: int = 10
    ) -> Summary:
        """Replay until `predicate` holds at `drone_id` (a link may still be forming)."""
        for _ in range(attempts - 1):
            await self.replay()
            with contextlib.suppress(AssertionError):
                return await self.until(drone_id, predicate, timeout_s=2.0)
        await self.replay()
        return await self.until(drone_id, predicate)

    @abc.abstractmethod
    async def close(self) -> None: ...

    async def note(self, sender: str, text: str, to: list[str] | None = None) -> None:
        await self.command(sender, {"cmd": "note", "text": text, "to": to})

    async def until(
        self, drone_id: str, predicate: Callable[[Summary], bool], timeout_s: float = 20.0
    ) -> Summary:
        """Poll the node's summary until `predicate` holds; fail with the last one seen."""
        deadline = time.monotonic() + timeout_s
        while True:
            summary = await self.summary(drone_id)
            if predicate(summary):
                return summary
            if time.monotonic() > deadline:
                raise AssertionError(f"{drone_id}: condition not met in {timeout_s} s: {summary}")
            await asyncio.sleep(0.05)

    async def until_peers(self, drone_id: str, peers: set[str], timeout_s: float = 20.0) -> None:
        await self.until(drone_id, lambda s: set(s["peers"]) == peers, timeout_s)


class InProcFleet(Fleet):
    transport = "inproc"

    def __init__(self) -> None:
        self.network = InProcNetwork(fleet_id="testfleet", fleet_secret=SECRET.encode())
        self.nodes: dict[str, tuple[InProcNode, Recorder]] = {}
        self.captured: list[tuple[str, bytes]] = []

    async def add(
        self, drone_id: str, *, role: str = "drone", secret: str = SECRET,
        lease_ms: int = 1000, staleness_s: float = 30.0,
    ) -> None:
        node = self.network.node(
            drone_id, role=role, fleet_secret=secret.encode(), lease_ms=lease_ms,
            staleness_s=staleness_s,
        )
        recorder = Recorder(node.client())
        await node.start()
        self.nodes[drone_id] = (node, recorder)

    async def command(self, drone_id: str, cmd: dict[str, Any]) -> None:
        client = self.nodes[drone_id][1].client
        to = cmd.get("to")
        if cmd["cmd"] == "note":
            client.forward(Note, Note(text=cmd["text"]), to)
        elif cmd["cmd"] == "burst":
            for i in range(cmd["n"]):
                client.forward(Burst, Burst(index=i, total=cmd["n"]), to)
        elif cmd["cmd"] == "auction":
            client.forward(Start, Start(auction=cmd["auction"]))
            client.forward(Bid, Bid(auction=cmd["auction"], cost=1.0), client.peers)
        await asyncio.sleep(0)

    async def summary(self, drone_id: str) -> Summary:
        node, recorder = self.nodes[drone_id]
        data = recorder.summary()
        data["metrics"] = node.stats()
        return data

    async def kill(self, drone_id: str) -> None:
        self.network.kill(drone_id)

    async def freeze(self, drone_id: str) -> None:
        self.network.freeze(drone_id)

    async def thaw(self, drone_id: str) -> None:
        self.network.thaw(drone_id)

    async def stop(self, drone_id: str) -> None:
        await self.nodes[drone_id][0].stop()

    async def start_capture(self) -> None:
        self.network.tap(lambda sender, frame: self.captured.append((sender, frame)))
        for drone_id in self.nodes:
            await self.note(drone_id, "probe", ["nobody"])

    async def replay(self) -> int:
        frames = list(self.captured)
        for node in self.network.running:
            for sender, frame in frames:
                self.network.inject(node.self_id, frame, key_sender=sender)
        await asyncio.sleep(0)
        return len(frames)

    async def close(self) -> None:
        for node, _ in self.nodes.values():
            await node.stop()


class _Child:
    """A child process speaking JSON lines; a reader thread collects what it prints."""

    def __init__(self, proc: subprocess.Popen[bytes]) -> None:
        self.proc = proc
        self.lines: list[dict[str, Any]] = []
        self._next_id = 0
        self._lock = threading.Lock()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for raw in self.proc.stdout:
            event = json.loads(raw)
            with self._lock:
                self.lines.append(event)

    def send(self, cmd: dict[str, Any]) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write((json.dumps(cmd) + "\n").encode())
        self.proc.stdin.flush()

    async def wait_line(
        self, predicate: Callable[[dict[str, Any]], bool], timeout_s: float = 20.0
    ) -> dict[str, Any]:
        deadline = time.monotonic() + timeout_s
        while True:
            with self._lock:
                for event in self.lines:
                    if predicate(event):
                        return event
            if self.proc.poll() is not None:
                raise AssertionError(f"child exited with {self.proc.returncode}")
            if time.monotonic() > deadline:
                raise AssertionError(f"no matching line within {timeout_s} s")
            await asyncio.sleep(0.01)

    async def request(self, cmd: dict[str, Any], timeout_s: float = 20.0) -> Any:
        self._next_id += 1
        request_id = self._next_id
        self.send({**cmd, "id": request_id})
        reply = await self.wait_line(
            lambda e: e.get("ev") == "reply" and e.get("id") == request_id, timeout_s
        )
        return reply["data"]


class ZenohFleet(Fleet):
    """Every node a separate process on loopback (multicast off, tcp/127.0.0.1:PORT)."""

    transport = "zenoh"

    def __init__(self, procs: ProcessGroup, log_dir: Path) -> None:
        self.procs = procs
        self.log_dir = log_dir
        self.ports: dict[str, int] = {}
        self.children: dict[str, _Child] = {}
        self.replayer: _Child | None = None
        self.replayer_port: int | None = None

    def _endpoint(self, drone_id: str) -> str:
        return f"tcp/127.0.0.1:{self.ports[drone_id]}"

    def _running(self) -> list[str]:
        return [d for d, c in self.children.items() if c.proc.poll() is None]

    @staticmethod
    def _python() -> list[str]:
        return [sys.executable]

    async def add(
        self, drone_id: str, *, role: str = "drone", secret: str = SECRET,
        lease_ms: int = 1000, staleness_s: float = 30.0,
    ) -> None:
        others = [self._endpoint(d) for d in self._running() if d != drone_id]
        if self.replayer_port is not None:
            others.append(f"tcp/127.0.0.1:{self.replayer_port}")
        connect = [arg for endpoint in others for arg in ("--connect", endpoint)]
        self.ports.setdefault(drone_id, free_port())
        args = [
            "--id", drone_id, "--role", role, "--secret", secret, "--listen",
            self._endpoint(drone_id), "--lease-ms", str(lease_ms),
            "--staleness-s", str(staleness_s), *connect,
        ]
        child = self._spawn("tests.swarmlink.peer_program", args, drone_id)
        self.children[drone_id] = child
        await child.wait_line(lambda e: e.get("ev") == "ready")

    def _spawn(self, module: str, args: list[str], log_name: str) -> _Child:
        log = (self.log_dir / f"{log_name}.log").open("ab")
        try:
            proc = self.procs.start(
                [*self._python(), "-m", module, *args], cwd=REPO_ROOT,
                stdout=subprocess.PIPE, stderr=log.fileno(), stdin=subprocess.PIPE,
            )
        finally:
            log.close()
        return _Child(proc)

    async def command(self, drone_id: str, cmd: dict[str, Any]) -> None:
        self.children[drone_id].send(cmd)

    async def summary(self, drone_id: str) -> Summary:
        data: Summary = await self.children[drone_id].request({"cmd": "summary"})
        return data

    def _signal(self, drone_id: str, sig: int) -> None:
        self.procs.kill(self.children[drone_id].proc, sig)

    async def kill(self, drone_id: str) -> None:
        self._signal(drone_id, signal.SIGKILL)
        await asyncio.to_thread(self.children[drone_id].proc.wait, 10)

    async def freeze(self, drone_id: str) -> None:
        self._signal(drone_id, signal.SIGSTOP)

    async def thaw(self, drone_id: str) -> None:
        self._signal(drone_id, signal.SIGCONT)

    async def stop(self, drone_id: str) -> None:
        child = self.children[drone_id]
        child.send({"cmd": "stop"})
        await asyncio.to_thread(child.proc.wait, 10)

    async def start_capture(self) -> None:
        port = self.replayer_port = free_port()
        connect = [a for d in self._running() for a in ("--connect", self._endpoint(d))]
        replayer = self.replayer = self._spawn(
            "tests.swarmlink.replayer", ["--listen", f"tcp/127.0.0.1:{port}", *connect], "replayer"
        )
        await replayer.wait_line(lambda e: e.get("ev") == "ready")
        deadline = time.monotonic() + 20
        while True:
            for drone_id in self._running():
                await self.note(drone_id, "probe", ["nobody"])
            heard: dict[str, int] = await replayer.request({"cmd": "count"})
            if all(f"pvswarm/testfleet/msg/{d}" in heard for d in self._running()):
                return
            assert time.monotonic() < deadline, f"capture hears only {sorted(heard)}"
            await asyncio.sleep(0.1)

    async def replay(self) -> int:
        assert self.replayer is not None
        counts: dict[str, int] = await self.replayer.request({"cmd": "replay"})
        return sum(counts.values())

    async def copy_tokens(self) -> list[str]:
        """Make the capturing rogue declare a copy of every liveliness token it sees."""
        assert self.replayer is not None
        copies: dict[str, int] = await self.replayer.request({"cmd": "copy_tokens"})
        return sorted(copies)

    async def close(self) -> None:
        """Ask every live child to stop (thawing frozen ones); ProcessGroup kills stragglers."""
        children = [*self.children.values(), *([self.replayer] if self.replayer else [])]
        live = [c for c in children if c.proc.poll() is None]
        for child in live:
            self.procs.kill(child.proc, signal.SIGCONT)
            with contextlib.suppress(OSError):
                assert child.proc.stdin is not None
                child.proc.stdin.close()
        deadline = time.monotonic() + 5.0
        for child in live:
            with contextlib.suppress(subprocess.TimeoutExpired):
                await asyncio.to_thread(child.proc.wait, max(0.1, deadline - time.monotonic()))
