"""SwarmLink under hostile traffic: floods, replays to a restarted receiver, a copied liveliness
token, and what the heartbeats cost. Part of `bench_swarmlink`; the rogue and the peers are child
processes of this module (`python -m bench.swarmlink_hostile ROLE ...`).

* flood: a legitimate sender sends FLOOD_LEGIT numbered messages while a process without the
  secret puts FLOOD_FRAMES junk frames as fast as it can, under its own key and under the
  legitimate sender's key; how many legitimate messages arrive, and how fast, against the same
  sender with no flood (the baseline);
* replay to a restarted receiver: a rogue records a sender's frames; the receiver restarts (a
  new incarnation, nothing remembered) and the rogue plays the recording back, once with the
  sender alive and idle, once with the sender killed;
* copied token: a rogue declares a copy of a drone's liveliness token, the drone is SIGKILLed;
  when its peer sees it lost (without the copy: the SIGKILL figure of the detection bench);
* heartbeat cost: frames and bytes each drone sends per second for membership, in a fleet of
  HEARTBEAT_FLEET drones doing nothing else.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import os
import signal
import statistics
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import zenoh

from bench.bench_swarmlink import (
    FLEET,
    endpoint,
    node_config,
    quiet_child_logging,
    raw_config,
    ready,
    until,
)
from fleetsim.ports import free_loopback_port as free_port
from swarmlink import MembershipEvent, Message, SwarmLinkNode

FLOOD_LEGIT = 2000
FLOOD_FRAMES = 100_000
FLOOD_FRAME_BYTES = 16384
LEGIT_PACE_S = 0.001
FLOOD_STALL_S = 3.0
REPLAY_MESSAGES = 300
TOKEN_TRIALS = 5
HEARTBEAT_FLEET = 5
HEARTBEAT_WINDOW_S = 5.0
REPO = Path(__file__).resolve().parent.parent


class Numbered(Message, frozen=True):
    TYPE = "bench.numbered"
    n: int
    body: bytes


def raw_session(connect: list[int]) -> Any:
    return zenoh.open(raw_config([endpoint(free_port())], [endpoint(p) for p in connect]))


class Child:
    """A child process of this module in its own session; talks in lines on stdin/stdout."""

    def __init__(self, *args: str) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "bench.swarmlink_hostile", *args], cwd=REPO,
            stdout=subprocess.PIPE, stdin=subprocess.PIPE, stderr=subprocess.DEVNULL,
            start_new_session=True,
        )

    def say(self, line: str) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(f"{line}\n".encode())
        self.proc.stdin.flush()

    async def expect(self, word: str, timeout_s: float = 60.0) -> None:
        assert self.proc.stdout is not None
        line = await asyncio.wait_for(asyncio.to_thread(self.proc.stdout.readline), timeout_s)
        if line.strip() != word.encode():
            raise RuntimeError(f"child said {line!r}, expected {word!r}")

    def signal(self, sig: int) -> None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.proc.pid, sig)

    def close(self) -> None:
        self.signal(signal.SIGCONT)
        self.signal(signal.SIGKILL)
        self.proc.wait(timeout=10)
        for stream in (self.proc.stdin, self.proc.stdout):
            if stream is not None:
                with contextlib.suppress(OSError):
                    stream.close()


@contextlib.contextmanager
def children() -> Iterator[list[Child]]:
    group: list[Child] = []
    try:
        yield group
    finally:
        for child in group:
            child.close()


def overload(node: SwarmLinkNode) -> int:
    return node.metrics.dropped("overload")


# -- flood ----------------------------------------------------------------------------------------


async def flood_trial(flood_key: str | None) -> tuple[int, float, float, int, int]:
    """(legit messages delivered, seconds until the last of them, seconds until the flood was
    all read, overload drops, junk refused)."""
    port = free_port()
    rx = SwarmLinkNode(node_config("rx", port, []))
    got: list[int] = []
    last_at = [0.0]

    def on_numbered(msg: Numbered, _sender: str) -> None:
        got.append(msg.n)
        last_at[0] = time.perf_counter()

    rx.client().register(Numbered, on_numbered)
    with children() as group:
        async with rx:
            legit = Child("sender", "--id", "legit", "--connect", str(port),
                          "--count", str(FLOOD_LEGIT))
            group.append(legit)
            await legit.expect("ready")
            await until(lambda: "legit" in rx.peers, "legit sender joined")
            flooder = None
            if flood_key is not None:
                flooder = Child("flooder", "--connect", str(port), "--key",
                                f"pvswarm/{FLEET}/msg/{flood_key}")
                group.append(flooder)
                await flooder.expect("ready")
                flooder.say("go")
            t0 = time.perf_counter()
            legit.say("go")
            if flooder is not None:
                await asyncio.sleep(0.2)
                time.sleep(FLOOD_STALL_S)  # noqa: ASYNC251 - a receiver busy elsewhere, on purpose
            await legit.expect("done")
            if flooder is not None:
                await flooder.expect("done", 300)

            def junk() -> int:
                return rx.metrics.dropped() - overload(rx)

            def settled() -> bool:
                done = flooder is None or junk() + overload(rx) >= FLOOD_FRAMES
                return done and len(got) + overload(rx) >= FLOOD_LEGIT

            with contextlib.suppress(TimeoutError):
                await until(settled, "flood settled", 300)
            flood_s = time.perf_counter() - t0
            await asyncio.sleep(0.5)
            return len(set(got)), last_at[0] - t0, flood_s, overload(rx), junk()


async def bench_flood() -> None:
    print(f"flood: {FLOOD_LEGIT} legitimate messages (one per {LEGIT_PACE_S * 1e3:g} ms) while "
          f"a rogue puts {FLOOD_FRAMES} junk frames of {FLOOD_FRAME_BYTES} B, the receiver's "
          f"loop stalled {FLOOD_STALL_S:g} s meanwhile:")
    base_got, base_s, _, _, _ = await flood_trial(None)
    print(f"  no flood (baseline)            delivered {base_got}/{FLOOD_LEGIT}, the last after "
          f"{base_s:.2f} s")
    for label, key in (("flood under the rogue's key", "rogue"),
                       ("flood under the sender's key", "legit")):
        got, last_s, flood_s, lost, junk = await flood_trial(key)
        print(f"  {label:<30} delivered {got}/{FLOOD_LEGIT}, the last after {last_s:.2f} s "
              f"(ratio {last_s / base_s:.2f}x); overload drops {lost}; {junk} junk frames "
              f"refused, all read after {flood_s:.1f} s")


# -- replay to a restarted receiver -------------------------------------------------------------


class Recorder:
    """A rogue without the secret: records every SwarmLink frame it sees, plays them back."""

    def __init__(self, connect: list[int]) -> None:
        self.session = raw_session(connect)
        self.frames: list[tuple[str, bytes]] = []
        self._lock = threading.Lock()
        self._sub = self.session.declare_subscriber(f"pvswarm/{FLEET}/msg/*", self._capture)

    def _capture(self, sample: Any) -> None:
        with self._lock:
            self.frames.append((str(sample.key_expr), sample.payload.to_bytes()))

    def replay(self) -> int:
        with self._lock:
            frames = list(self.frames)
        for key, frame in frames:
            self.session.put(key, frame, congestion_control=zenoh.CongestionControl.BLOCK)
        return len(frames)

    def close(self) -> None:
        self._sub.undeclare()
        self.session.close()


async def replay_trial(kill_sender: bool) -> tuple[int, int, bool]:
    """(frames replayed, messages the restarted receiver delivered, sender still its peer)."""
    port = free_port()
    with children() as group:
        first = SwarmLinkNode(node_config("rx", port, []))
        await first.start()
        sender = Child("sender", "--id", "legit", "--connect", str(port),
                       "--count", str(REPLAY_MESSAGES))
        group.append(sender)
        await sender.expect("ready")
        await until(lambda: "legit" in first.peers, "sender joined")
        recorder = await asyncio.to_thread(Recorder, [port])
        try:
            await asyncio.sleep(0.5)
            sender.say("go")
            await sender.expect("done")
            await asyncio.sleep(0.5)
            await first.stop()
            if kill_sender:
                sender.signal(signal.SIGKILL)
                await asyncio.to_thread(sender.proc.wait, 10)
            second = SwarmLinkNode(node_config("rx", port, []))
            got: list[int] = []
            second.client().register(Numbered, lambda m, _s: got.append(m.n))
            async with second:
                if not kill_sender:
                    await until(lambda: "legit" in second.peers, "sender rejoined")
                await asyncio.sleep(1.0)  # the recorder reconnects to the new receiver
                replayed = await asyncio.to_thread(recorder.replay)
                await asyncio.sleep(1.5)
                return replayed, len(got), "legit" in second.peers
        finally:
            await asyncio.to_thread(recorder.close)


async def bench_replay() -> None:
    print(f"replay to a restarted receiver ({REPLAY_MESSAGES} messages recorded, "
          "staleness window 30 s):")
    for label, kill in (("sender alive, idle", False), ("sender killed", True)):
        replayed, accepted, member = await replay_trial(kill)
        print(f"  {label:<20} replayed {replayed} frames: {accepted} messages accepted; "
              f"sender a peer afterwards: {member}")


# -- copied liveliness token -----------------------------------------------------------------------


async def copied_token_trial() -> float:
    port = free_port()
    watcher = SwarmLinkNode(node_config("watcher", port, [], lease_ms=1000))
    lost: dict[str, float] = {}

    def on_event(event: MembershipEvent) -> None:
        if event.kind == "lost":
            lost[event.peer] = time.perf_counter()

    watcher.client().on_membership(on_event)
    with children() as group:
        async with watcher:
            victim = Child("victim", "--id", "victim", "--connect", str(port))
            group.append(victim)
            await victim.expect("ready")
            await until(lambda: "victim" in watcher.peers, "victim joined")
            rogue = Child("copier", "--connect", str(port))
            group.append(rogue)
            await rogue.expect("ready")
            await asyncio.sleep(0.3)
            t0 = time.perf_counter()
            victim.signal(signal.SIGKILL)
            with contextlib.suppress(TimeoutError):
                await until(lambda: "victim" in lost, "victim lost", 30)
            return lost.get("victim", float("inf")) - t0


async def bench_copied_token() -> None:
    samples = [await copied_token_trial() for _ in range(TOKEN_TRIALS)]
    shown = "never (30 s)" if max(samples) == float("inf") else (
        f"median {statistics.median(samples) * 1e3:.0f} ms, max {max(samples) * 1e3:.0f} ms")
    print(f"SIGKILLed drone whose liveliness token a rogue copied ({TOKEN_TRIALS} trials, lease "
          f"1000 ms): seen lost {shown}")


# -- heartbeat cost --------------------------------------------------------------------------------


async def bench_heartbeat_cost() -> None:
    ports = [free_port() for _ in range(HEARTBEAT_FLEET)]
    nodes = [SwarmLinkNode(node_config(f"h{i}", port, ports[:i]))
             for i, port in enumerate(ports)]
    for node in nodes:
        await node.start()
    try:
        everyone = {n.self_id for n in nodes}
        await until(lambda: all(n.peers == everyone - {n.self_id} for n in nodes), "full view")
        await asyncio.sleep(0.5)
        before = [n.stats().get("heartbeats", {}) for n in nodes]
        await asyncio.sleep(HEARTBEAT_WINDOW_S)
        after = [n.stats().get("heartbeats", {}) for n in nodes]
    finally:
        for node in nodes:
            await node.stop()
    if not any(after):
        print("heartbeat cost: no heartbeats (membership from liveliness tokens only)")
        return
    frames = [a["sent"] - b["sent"] for a, b in zip(after, before, strict=True)]
    sizes = [a["bytes_sent"] - b["bytes_sent"] for a, b in zip(after, before, strict=True)]
    per_s = statistics.mean(frames) / HEARTBEAT_WINDOW_S
    bytes_s = statistics.mean(sizes) / HEARTBEAT_WINDOW_S
    print(f"heartbeat cost ({HEARTBEAT_FLEET} drones, lease 1000 ms): {per_s:.2f} frames/s and "
          f"{bytes_s:.0f} B/s sent per drone ({bytes_s / per_s:.0f} B each, one put for all "
          f"peers); each drone receives {per_s * (HEARTBEAT_FLEET - 1):.1f} frames/s")


async def run_all() -> None:
    """Every hostile scenario; the drops they cause are the point, so only errors are logged."""
    import logging

    import structlog

    structlog.configure(wrapper_class=structlog.make_filtering_bound_logger(logging.ERROR))
    await bench_heartbeat_cost()
    await bench_copied_token()
    await bench_replay()
    await bench_flood()


# -- child roles -----------------------------------------------------------------------------------


async def child_sender(args: argparse.Namespace) -> None:
    node = SwarmLinkNode(node_config(args.id, free_port(), [args.connect]))
    client = node.client()
    async with node:
        await until(lambda: bool(client.peers), "a peer")
        ready()
        await asyncio.to_thread(sys.stdin.readline)
        body = b"x" * 64
        for n in range(args.count):
            client.forward(Numbered, Numbered(n=n, body=body))
            await asyncio.sleep(LEGIT_PACE_S)
        ready("done")
        await asyncio.Event().wait()


def child_flooder(args: argparse.Namespace) -> None:
    session = raw_session([args.connect])
    time.sleep(0.5)
    ready()
    sys.stdin.readline()
    junk = os.urandom(FLOOD_FRAME_BYTES)
    for _ in range(FLOOD_FRAMES):
        session.put(args.key, junk, congestion_control=zenoh.CongestionControl.BLOCK)
    ready("done")
    sys.stdin.readline()


def child_copier(args: argparse.Namespace) -> None:
    """Declares a copy of every fleet liveliness token it sees (it has no fleet secret)."""
    session = raw_session([args.connect])
    copies: dict[str, Any] = {}
    lock = threading.Lock()

    def copy(sample: Any) -> None:
        key = str(sample.key_expr)
        with lock:
            if sample.kind == zenoh.SampleKind.PUT and key not in copies:
                copies[key] = session.liveliness().declare_token(key)

    session.liveliness().declare_subscriber(f"pvswarm/{FLEET}/alive/**", copy, history=True)
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        with lock:
            if copies:
                break
        time.sleep(0.01)
    ready()
    sys.stdin.readline()


async def child_victim(args: argparse.Namespace) -> None:
    async with SwarmLinkNode(node_config(args.id, free_port(), [args.connect])) as node:
        await until(lambda: bool(node.peers), "a peer")
        ready()
        await asyncio.Event().wait()


def child_main(argv: list[str]) -> None:
    quiet_child_logging()
    parser = argparse.ArgumentParser()
    parser.add_argument("role", choices=["sender", "flooder", "copier", "victim"])
    parser.add_argument("--id", default="peer")
    parser.add_argument("--connect", type=int, required=True)
    parser.add_argument("--count", type=int, default=0)
    parser.add_argument("--key", default="")
    args = parser.parse_args(argv)
    if args.role == "sender":
        asyncio.run(child_sender(args))
    elif args.role == "flooder":
        child_flooder(args)
    elif args.role == "copier":
        child_copier(args)
    else:
        asyncio.run(child_victim(args))


def main() -> None:
    asyncio.run(run_all())


if __name__ == "__main__":
    child_main(sys.argv[1:])
