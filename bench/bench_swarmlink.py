"""SwarmLink benchmarks, all in one run on loopback (multicast off, tcp/127.0.0.1 endpoints).

* round trip of a small message: SwarmLink vs raw zenoh-python put/subscribe (callback echo),
  and vs raw Zenoh with the same asyncio hand-over on both ends, for express on and off;
* throughput: one sender's burst to one receiver, messages/s;
* failure detection: SIGKILL and SIGSTOP (frozen) peers, median and max over >= 20 trials;
* time from a node's start to seeing every peer (the heartbeat handshake included);
* hostile traffic (`bench/swarmlink_hostile.py`): what heartbeats cost, a copied liveliness
  token, replays to a restarted receiver, floods.

The peers are child processes of this module (`python -m bench.bench_swarmlink ROLE ...`).
"""

from __future__ import annotations

import abc
import argparse
import asyncio
import contextlib
import json
import os
import signal
import statistics
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import zenoh

from fleetsim.ports import free_loopback_port as free_port
from swarmlink import MembershipEvent, Message, SwarmLinkConfig, SwarmLinkNode

SECRET = b"bench-fleet-secret-0123456789"
FLEET = "bench"
RTT_ROUNDS = 2000
RTT_WARMUP = 200
RTT_BLOCKS = 5
BURST = 20_000
DETECTION_TRIALS = 20
VIEW_PEERS = 4
VIEW_TRIALS = 5
REPO = Path(__file__).resolve().parent.parent


class Ping(Message, frozen=True):
    TYPE = "bench.ping"
    n: int
    body: bytes


class Pong(Message, frozen=True):
    TYPE = "bench.pong"
    n: int
    body: bytes


class Burst(Message, frozen=True):
    TYPE = "bench.burst"
    index: int
    total: int


class Done(Message, frozen=True):
    TYPE = "bench.done"
    count: int
    in_order: bool


# -- helpers ----------------------------------------------------------------------------------


def endpoint(port: int) -> str:
    return f"tcp/127.0.0.1:{port}"


def raw_config(listen: list[str], connect: list[str]) -> Any:
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("listen/endpoints", json.dumps(listen))
    conf.insert_json5("connect/endpoints", json.dumps(connect))
    return conf


def node_config(drone_id: str, port: int, connect: list[int], **kw: Any) -> SwarmLinkConfig:
    return SwarmLinkConfig(
        drone_id=drone_id, fleet_id=FLEET, fleet_secret=SECRET, listen=(endpoint(port),),
        connect=tuple(endpoint(p) for p in connect), **kw,
    )


class Children:
    """Child processes in their own sessions, all killed on exit."""

    def __init__(self) -> None:
        self.procs: list[subprocess.Popen[bytes]] = []

    def start(self, *args: str) -> subprocess.Popen[bytes]:
        proc = subprocess.Popen(
            [sys.executable, "-m", "bench.bench_swarmlink", *args], cwd=REPO,
            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, start_new_session=True,
        )
        self.procs.append(proc)
        return proc

    @staticmethod
    def signal(proc: subprocess.Popen[bytes], sig: int) -> None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, sig)

    @staticmethod
    def wait_ready(proc: subprocess.Popen[bytes], timeout_s: float = 30.0) -> None:
        assert proc.stdout is not None
        ready = threading.Event()

        def read() -> None:
            assert proc.stdout is not None
            if proc.stdout.readline().strip() == b"ready":
                ready.set()

        threading.Thread(target=read, daemon=True).start()
        if not ready.wait(timeout_s):
            raise RuntimeError("child did not become ready")

    def close(self) -> None:
        for proc in self.procs:
            self.signal(proc, signal.SIGCONT)
            self.signal(proc, signal.SIGKILL)
        for proc in self.procs:
            proc.wait(timeout=10)
            if proc.stdout is not None:
                proc.stdout.close()


@contextlib.contextmanager
def children() -> Iterator[Children]:
    group = Children()
    try:
        yield group
    finally:
        group.close()


def quantiles(samples: list[float]) -> tuple[float, float]:
    ordered = sorted(samples)
    return statistics.median(ordered), ordered[min(len(ordered) - 1, int(len(ordered) * 0.99))]


async def until(predicate: Callable[[], bool], what: str, timeout_s: float = 30.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise TimeoutError(what)
        await asyncio.sleep(0.0005)


def resolve(future: asyncio.Future[Any], value: Any = None) -> None:
    if not future.done():
        future.set_result(value)


def ready(word: str = "ready") -> None:
    sys.stdout.write(f"{word}\n")
    sys.stdout.flush()


# -- round trip ---------------------------------------------------------------------------------


class Pinger(abc.ABC):
    """Sends a 64-byte ping and waits for its echo; `rounds(n)` returns the round-trip times."""

    body = b"x" * 64

    @abc.abstractmethod
    async def open(self) -> None: ...

    @abc.abstractmethod
    async def rounds(self, count: int) -> list[float]: ...

    @abc.abstractmethod
    async def close(self) -> None: ...


class RawPinger(Pinger):
    """Raw zenoh-python: put, the echo's callback puts back, a threading.Event wakes us."""

    def __init__(self, port: int, express: bool) -> None:
        self.port, self.express = port, express
        self.got = threading.Event()

    async def open(self) -> None:
        self.session: Any = await asyncio.to_thread(
            zenoh.open, raw_config([], [endpoint(self.port)])
        )
        self.session.declare_subscriber("bench/pong", lambda _s: self.got.set())
        self.pub = self.session.declare_publisher(
            "bench/ping", congestion_control=zenoh.CongestionControl.BLOCK, express=self.express
        )

    def _rounds(self, count: int) -> list[float]:
        samples: list[float] = []
        for _ in range(count):
            self.got.clear()
            t0 = time.perf_counter()
            self.pub.put(self.body)
            if not self.got.wait(5):
                raise RuntimeError("raw echo lost a ping")
            samples.append(time.perf_counter() - t0)
        return samples

    async def rounds(self, count: int) -> list[float]:
        return await asyncio.to_thread(self._rounds, count)

    async def close(self) -> None:
        await asyncio.to_thread(self.session.close)


class AsyncRawPinger(Pinger):
    """Raw Zenoh with the hand-over any asyncio program needs: callback -> loop -> put."""

    def __init__(self, port: int, express: bool) -> None:
        self.port, self.express = port, express

    async def open(self) -> None:
        loop = asyncio.get_running_loop()
        self.waiter: asyncio.Future[None] = loop.create_future()
        self.session: Any = await asyncio.to_thread(
            zenoh.open, raw_config([], [endpoint(self.port)])
        )
        self.session.declare_subscriber(
            "bench/apong", lambda _s: loop.call_soon_threadsafe(resolve, self.waiter)
        )
        self.pub = self.session.declare_publisher(
            "bench/aping", congestion_control=zenoh.CongestionControl.BLOCK, express=self.express
        )

    async def rounds(self, count: int) -> list[float]:
        loop = asyncio.get_running_loop()
        samples: list[float] = []
        for _ in range(count):
            self.waiter = loop.create_future()
            t0 = time.perf_counter()
            self.pub.put(self.body)
            await asyncio.wait_for(self.waiter, 5)
            samples.append(time.perf_counter() - t0)
        return samples

    async def close(self) -> None:
        await asyncio.to_thread(self.session.close)


class SwarmPinger(Pinger):
    """A SwarmLink node forwarding Ping to the echo node and awaiting its Pong."""

    def __init__(self, echo: tuple[str, int], express: bool, direct_send: bool) -> None:
        self.echo_id, echo_port = echo
        self.node = SwarmLinkNode(
            node_config(f"pinger{free_port()}", free_port(), [echo_port], express=express),
            direct_send=direct_send,
        )
        self.client = self.node.client()

    async def open(self) -> None:
        loop = asyncio.get_running_loop()
        self.waiter: asyncio.Future[None] = loop.create_future()
        self.client.register(Pong, lambda _m, _s: resolve(self.waiter))
        await self.node.start()
        await until(lambda: self.echo_id in self.client.peers, "echo peer")

    async def rounds(self, count: int) -> list[float]:
        loop = asyncio.get_running_loop()
        samples: list[float] = []
        for i in range(count):
            self.waiter = loop.create_future()
            t0 = time.perf_counter()
            self.client.forward(Ping, Ping(n=i, body=self.body), [self.echo_id])
            await asyncio.wait_for(self.waiter, 5)
            samples.append(time.perf_counter() - t0)
        return samples

    async def close(self) -> None:
        await self.node.stop()


async def interleaved_rtts(pingers: dict[str, Pinger]) -> dict[str, list[float]]:
    """Round trips of every pinger, measured in alternating blocks so load drift hits all alike."""
    for pinger in pingers.values():
        await pinger.open()
    await asyncio.sleep(0.3)
    samples: dict[str, list[float]] = {label: [] for label in pingers}
    try:
        for pinger in pingers.values():
            await pinger.rounds(RTT_WARMUP)
        for _ in range(RTT_BLOCKS):
            for label, pinger in pingers.items():
                samples[label] += await pinger.rounds(RTT_ROUNDS // RTT_BLOCKS)
    finally:
        for pinger in pingers.values():
            await pinger.close()
    return samples


async def throughput(echo: tuple[str, int], express: bool) -> tuple[float, float, bool]:
    """(messages/s end to end, messages/s accepted by forward, order held) for one burst."""
    echo_id, echo_port = echo
    node = SwarmLinkNode(node_config("sender", free_port(), [echo_port], express=express))
    client = node.client()
    loop = asyncio.get_running_loop()
    done: asyncio.Future[Done] = loop.create_future()
    client.register(Done, lambda m, _s: resolve(done, m))
    async with node:
        await until(lambda: echo_id in client.peers, "echo peer")
        await asyncio.sleep(0.3)
        t0 = time.perf_counter()
        for i in range(BURST):
            client.forward(Burst, Burst(index=i, total=BURST), [echo_id])
        t_enqueued = time.perf_counter() - t0
        result = await asyncio.wait_for(done, 120)
        elapsed = time.perf_counter() - t0
    return BURST / elapsed, BURST / t_enqueued, result.in_order and result.count == BURST


def report_rtt(label: str, samples: list[float], baseline: float | None = None) -> float:
    median, p99 = quantiles(samples)
    ratio = f"  ratio {median / baseline:.2f}x" if baseline else ""
    print(f"  {label:<38} median {median * 1e6:7.1f} us  p99 {p99 * 1e6:7.1f} us{ratio}")
    return median


async def bench_messaging(group: Children) -> None:
    raw_port = free_port()
    Children.wait_ready(group.start("raw-echo", "--listen", endpoint(raw_port)))
    echoes: dict[tuple[bool, bool], tuple[str, int]] = {}
    for express in (True, False):
        for direct in (True, False):
            echo_id, port = f"echo-{int(express)}{int(direct)}", free_port()
            echoes[(express, direct)] = (echo_id, port)
            flags = [*(["--express"] if express else []), *([] if direct else ["--threaded"])]
            Children.wait_ready(
                group.start("sl-echo", "--id", echo_id, "--port", str(port), *flags)
            )
    print(f"round trip, 64-byte payload, {RTT_ROUNDS} rounds each (after {RTT_WARMUP} warm-up),"
          f" variants interleaved in {RTT_BLOCKS} blocks:")
    for express in (True, False):
        print(f" express={express}:")
        samples = await interleaved_rtts({
            "raw zenoh (callback echo)": RawPinger(raw_port, express),
            "raw zenoh + asyncio hand-over": AsyncRawPinger(raw_port, express),
            "SwarmLink, every put via sender thread": SwarmPinger(
                echoes[(express, False)], express, direct_send=False),
            "SwarmLink": SwarmPinger(echoes[(express, True)], express, direct_send=True),
        })
        medians = {label: quantiles(values)[0] for label, values in samples.items()}
        base = medians["raw zenoh (callback echo)"]
        for label, values in samples.items():
            report_rtt(label, values, None if label.startswith("raw zenoh (") else base)
        print(f"  SwarmLink / raw zenoh median ratio: {medians['SwarmLink'] / base:.2f}x "
              f"(goal <= 1.3x); SwarmLink / raw+asyncio: "
              f"{medians['SwarmLink'] / medians['raw zenoh + asyncio hand-over']:.2f}x")
    print(f"throughput, one sender -> one receiver, burst of {BURST}:")
    for express in (True, False):
        rate, enqueue, ok = await throughput(echoes[(express, True)], express)
        print(f"  express={express!s:<5}  {rate:9.0f} msg/s delivered   "
              f"{enqueue:9.0f} msg/s accepted by forward()   order+complete: {ok}")


# -- failure detection ---------------------------------------------------------------------------


class Watch:
    """When each membership event was seen, by (kind, peer)."""

    def __init__(self) -> None:
        self.seen: dict[tuple[str, str], float] = {}

    def on_event(self, event: MembershipEvent) -> None:
        self.seen[(event.kind, event.peer)] = time.perf_counter()

    async def wait(self, kind: str, peer: str, timeout_s: float = 30.0) -> float:
        await until(lambda: (kind, peer) in self.seen, f"{kind} {peer}", timeout_s)
        return self.seen.pop((kind, peer))


async def bench_detection(group: Children) -> None:
    port = free_port()
    node = SwarmLinkNode(node_config("watcher", port, [], lease_ms=1000))
    watch = Watch()
    node.client().on_membership(watch.on_event)
    kill_s: list[float] = []
    freeze_s: list[float] = []
    async with node:
        pool = [group.start("victim", "--id", f"k{i}", "--connect", endpoint(port))
                for i in range(DETECTION_TRIALS)]
        for i, proc in enumerate(pool):
            await watch.wait("joined", f"k{i}")
            t0 = time.perf_counter()
            Children.signal(proc, signal.SIGKILL)
            kill_s.append(await watch.wait("lost", f"k{i}") - t0)
            await asyncio.to_thread(proc.wait, 10)
        frozen = group.start("victim", "--id", "frozen", "--connect", endpoint(port))
        await watch.wait("joined", "frozen")
        for _ in range(DETECTION_TRIALS):
            t0 = time.perf_counter()
            Children.signal(frozen, signal.SIGSTOP)
            freeze_s.append(await watch.wait("lost", "frozen") - t0)
            Children.signal(frozen, signal.SIGCONT)
            await watch.wait("joined", "frozen")
    print(f"failure detection ({DETECTION_TRIALS} trials each, peer lease 1000 ms):")
    for label, samples in (("SIGKILL", kill_s), ("SIGSTOP (frozen)", freeze_s)):
        print(f"  {label:<17} median {statistics.median(samples) * 1e3:7.1f} ms   "
              f"max {max(samples) * 1e3:7.1f} ms")


async def time_to_full_view(drone_id: str, ports: list[int], expected: set[str]) -> float:
    node = SwarmLinkNode(node_config(drone_id, free_port(), ports))
    t0 = time.perf_counter()
    async with node:
        await until(lambda: node.peers == expected, "full view")
        return time.perf_counter() - t0


async def bench_full_view(group: Children) -> None:
    ports = [free_port() for _ in range(VIEW_PEERS)]
    for i, port in enumerate(ports):
        proc = group.start("victim", "--id", f"p{i}", "--port", str(port),
                           *[a for p in ports[:i] for a in ("--connect", endpoint(p))])
        Children.wait_ready(proc)
    expected = {f"p{i}" for i in range(VIEW_PEERS)}
    samples: list[float] = []
    for trial in range(VIEW_TRIALS):
        samples.append(await time_to_full_view(f"late{trial}", ports, expected))
    print(f"time from node start to seeing all {VIEW_PEERS} peers ({VIEW_TRIALS} trials): "
          f"median {statistics.median(samples) * 1e3:.1f} ms, max {max(samples) * 1e3:.1f} ms")


async def run_all() -> None:
    with children() as group:
        await bench_messaging(group)
    with children() as group:
        await bench_detection(group)
    with children() as group:
        await bench_full_view(group)
    from bench import swarmlink_hostile  # it uses this module's helpers

    await swarmlink_hostile.run_all()


def main() -> None:
    import logging

    import structlog

    structlog.configure(wrapper_class=structlog.make_filtering_bound_logger(logging.WARNING))
    asyncio.run(run_all())


# -- child roles ---------------------------------------------------------------------------------


def child_raw_echo(args: argparse.Namespace) -> None:
    session: Any = zenoh.open(raw_config([args.listen], []))
    cc = zenoh.CongestionControl.BLOCK
    session.declare_subscriber("bench/ping", lambda s: session.put(
        "bench/pong", s.payload, congestion_control=cc, express=s.express))
    loop = asyncio.new_event_loop()

    def echo_on_loop(payload: bytes, express: bool) -> None:
        session.put("bench/apong", payload, congestion_control=cc, express=express)

    session.declare_subscriber("bench/aping", lambda s: loop.call_soon_threadsafe(
        echo_on_loop, s.payload.to_bytes(), s.express))
    ready()
    loop.run_forever()


async def child_sl_echo(args: argparse.Namespace) -> None:
    node = SwarmLinkNode(
        node_config(args.id, args.port, [], express=args.express), direct_send=not args.threaded
    )
    client = node.client()
    state = {"count": 0, "last": -1, "in_order": True}

    def on_burst(msg: Burst, sender: str) -> None:
        state["in_order"] = bool(state["in_order"]) and msg.index == int(state["last"]) + 1
        state["last"] = msg.index
        state["count"] = int(state["count"]) + 1
        if msg.index == msg.total - 1:
            client.forward(Done, Done(count=int(state["count"]),
                                      in_order=bool(state["in_order"])), [sender])
            state.update(count=0, last=-1, in_order=True)

    client.register(Ping, lambda m, s: client.forward(Pong, Pong(n=m.n, body=m.body), [s]))
    client.register(Burst, on_burst)
    async with node:
        ready()
        await asyncio.Event().wait()


async def child_victim(args: argparse.Namespace) -> None:
    config = SwarmLinkConfig(
        drone_id=args.id, fleet_id=FLEET, fleet_secret=SECRET,
        listen=(endpoint(args.port or free_port()),), connect=tuple(args.connect), lease_ms=1000,
    )
    async with SwarmLinkNode(config):
        ready()
        await asyncio.Event().wait()


def quiet_child_logging() -> None:
    """A child process logs errors only, to stderr (its stdout is the parent's channel)."""
    import logging

    import structlog

    structlog.configure(
        wrapper_class=structlog.make_filtering_bound_logger(logging.ERROR),
        logger_factory=structlog.PrintLoggerFactory(file=sys.stderr),
    )


def child_main(argv: list[str]) -> None:
    quiet_child_logging()
    parser = argparse.ArgumentParser()
    parser.add_argument("role", choices=["raw-echo", "sl-echo", "victim"])
    parser.add_argument("--listen", default="")
    parser.add_argument("--port", type=int, default=0)
    parser.add_argument("--id", default="victim")
    parser.add_argument("--connect", action="append", default=[])
    parser.add_argument("--express", action="store_true")
    parser.add_argument("--threaded", action="store_true")
    args = parser.parse_args(argv)
    if args.role == "raw-echo":
        child_raw_echo(args)
    elif args.role == "sl-echo":
        asyncio.run(child_sl_echo(args))
    else:
        asyncio.run(child_victim(args))


if __name__ == "__main__":
    child_main(sys.argv[1:])
