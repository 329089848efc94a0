"""Stub-autopilot benchmarks, with the real MAVSDK 4 on loopback UDP.

* start-up: stub process start -> MAVSDK connected -> health all ok (baseline: the bare
  start of the `pvswarm` CLI process, measured in the same run);
* cost: CPU and RSS of the stub process per vehicle at speedup 1 and 20, vehicles hovering,
  PX4 stream rates, MAVSDK connected (baseline: a bare asyncio loop sending the same number
  of datagrams per second);
* capacity: how many vehicles this machine holds at speedup 10 with PX4 stream rates while
  every MAVSDK link stays connected; vehicles as the fleet simulation runs them (one stub
  process each) and packed (`--count N`, two processes for two cores); MAVSDK runs in
  child processes of at most 12 instances. A step holds when no link drops during the
  window and the stubs keep >= 95 % of their nominal send rate.

Run with `python -m bench stub_autopilot`; the whole run takes about three minutes.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import socket
import statistics
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fleetsim.ports import free_loopback_port, free_loopback_ports

REPO = Path(__file__).resolve().parent.parent
STARTUP_TRIALS = 5
COST_WINDOW_S = 5.0
CAPACITY_WINDOW_S = 8.0
CAPACITY_SPEEDUP = 10.0
PER_PROCESS_STEPS = (4, 8, 16, 24, 32, 40)
PACKED_STEPS = (16, 32, 64, 96, 128)
BUDGET_S = 170.0
# MAVSDK instances per ground process. MAVSDK 4.1 corrupts its heap with 19 or more live
# instances in one process (the process aborts at exit), so the ground side is split.
GROUND_BATCH = 12
CONNECT_TIMEOUT_S = 30.0
# The stubs of a step start one after the other (each ~1 s, more on a loaded machine): the
# last vehicle of a large step shows up that much later than the first.
CONNECT_TIMEOUT_PER_VEHICLE_S = 3.0

BARE_SENDER = """
import asyncio, socket, sys
rate, port = float(sys.argv[1]), int(sys.argv[2])
async def main():
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    payload = bytes(40)
    loop = asyncio.get_running_loop()
    next_at, owed = loop.time(), 0.0
    while True:
        owed += rate / 100
        while owed >= 1:
            sock.sendto(payload, ("127.0.0.1", port))
            owed -= 1
        next_at += 0.01
        await asyncio.sleep(max(0.0, next_at - loop.time()))
asyncio.run(main())
"""


def main() -> None:
    from mavsdk import log_unsubscribe

    try:
        asyncio.run(_run())
    finally:
        log_unsubscribe()  # no MAVSDK thread may call into a finalizing interpreter


async def _run() -> None:
    _quiet_mavsdk()
    started = time.monotonic()
    one, five, fifteen = os.getloadavg()
    print(
        f"machine: {os.cpu_count()} cores, load average {one:.1f} / {five:.1f} / {fifteen:.1f}"
        " (1/5/15 min; other work shares these cores)"
    )
    await _startup()
    await _cost()
    left = BUDGET_S - (time.monotonic() - started)
    await _capacity(
        "one stub process per vehicle, as the fleet simulation runs them",
        PER_PROCESS_STEPS,
        per_process=True,
        budget_s=left / 2,
    )
    left = BUDGET_S - (time.monotonic() - started)
    await _capacity(
        "vehicles packed with --count into 2 processes",
        PACKED_STEPS,
        per_process=False,
        budget_s=left,
    )


# --- measuring ------------------------------------------------------------------------


def _cpu_s(pid: int) -> float:
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _rss_mb(pid: int) -> float:
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return 0.0


def _nominal_send_rate(speedup: float) -> float:
    """Datagrams per second one vehicle sends with PX4's rates (autopilot, camera, gimbal)."""
    from mavlink_sim.autopilot import send_rate_hz

    return send_rate_hz("px4", speedup)


@dataclass
class StubProcess:
    proc: subprocess.Popen[str]
    ready: dict[str, Any]
    control: str | None

    @property
    def pid(self) -> int:
        return self.proc.pid

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        if self.proc.stdout is not None:
            self.proc.stdout.close()


def _start_stub(*args: str, control: str | None = None) -> StubProcess:
    cmd = [
        sys.executable,
        "-m",
        "pvswarm",
        "--log-level",
        "WARNING",
        "stub-autopilot",
        "--local-port",
        "0",
        *args,
    ]
    if control:
        cmd += ["--control", control]
    proc = subprocess.Popen(
        cmd,
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
        start_new_session=True,
    )
    assert proc.stdout is not None
    line = proc.stdout.readline()
    if not line:
        raise RuntimeError(f"stub did not start (exit {proc.wait()})")
    return StubProcess(proc, json.loads(line), control)


def _quiet_mavsdk() -> None:
    from mavsdk import log_subscribe

    log_subscribe(lambda *_: True)


@dataclass
class Links:
    """MAVSDK instances, one per vehicle, and how often a link dropped."""

    mavsdk: list[Any] = field(default_factory=list)
    systems: list[Any] = field(default_factory=list)
    drops: int = 0
    _watchers: list[asyncio.Task[None]] = field(default_factory=list)

    async def listen(self, port: int, compid: int) -> Any:
        """Bind MAVSDK's udpin port before any stub starts, so no stub's port can take it."""
        from mavsdk.asyncio import Configuration, Mavsdk

        mavsdk = Mavsdk(Configuration.create_manual(245, compid, True))
        self.mavsdk.append(mavsdk)
        await mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}")
        return mavsdk

    async def wait_all(self, timeout_s: float = CONNECT_TIMEOUT_S) -> list[Any]:
        async def one(mavsdk: Any) -> Any:
            system = await mavsdk.first_autopilot(timeout_s=timeout_s)
            if system is None:
                raise RuntimeError(f"an autopilot did not show up within {timeout_s:g} s")
            return system

        self.systems = list(await asyncio.gather(*(one(m) for m in self.mavsdk)))
        return self.systems

    def watch(self) -> None:
        async def watch_one(system: Any) -> None:
            async for connected in system.is_connected_state():
                if not connected:
                    self.drops += 1

        self._watchers = [asyncio.create_task(watch_one(s)) for s in self.systems]

    async def close(self) -> None:
        for task in self._watchers:
            task.cancel()
        await asyncio.gather(*self._watchers, return_exceptions=True)
        for mavsdk in self.mavsdk:
            mavsdk.destroy()
        self.mavsdk.clear()
        self.systems.clear()


async def _health_ok(system: Any) -> None:
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

    async for ok in TelemetryAsync(system).subscribe_health_all_ok():
        if ok:
            return


async def _hover(system: Any) -> None:
    from mavsdk.asyncio.plugins.action import ActionAsync

    await _health_ok(system)
    action = ActionAsync(system)
    await action.arm()
    await action.takeoff()


# --- start-up -------------------------------------------------------------------------


def _cli_start_s() -> float:
    t0 = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "pvswarm", "--help"],
        cwd=REPO,
        capture_output=True,
        check=True,
    )
    return time.perf_counter() - t0


async def _startup() -> None:
    print(f"start-up, stub process start -> MAVSDK, median of {STARTUP_TRIALS} (min..max):")
    base = statistics.median([await asyncio.to_thread(_cli_start_s) for _ in range(3)])
    to_connected, to_health = [], []
    for _ in range(STARTUP_TRIALS):
        port = free_loopback_port()
        links = Links()
        mavsdk = await links.listen(port, 190)
        t0 = time.perf_counter()
        stub = await asyncio.to_thread(_start_stub, "--mavlink-port", str(port))
        try:
            system = await mavsdk.first_autopilot(timeout_s=20.0)
            to_connected.append(time.perf_counter() - t0)
            await _health_ok(system)
            to_health.append(time.perf_counter() - t0)
        finally:
            await links.close()
            stub.stop()
    for name, values in (("-> connected", to_connected), ("-> health all ok", to_health)):
        med = statistics.median(values)
        print(
            f"  {name:18s} {med:6.3f} s  ({min(values):.3f}..{max(values):.3f})"
            f"  = {med / base:4.2f} x baseline"
        )
    print(f"  baseline: `pvswarm --help` process start to exit {base:6.3f} s")


# --- cost -----------------------------------------------------------------------------


def _baseline(rate: float) -> tuple[float, float]:
    """CPU % and RSS of a bare asyncio loop sending `rate` datagrams/s at 100 Hz."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sink:
        sink.bind(("127.0.0.1", 0))
        port = sink.getsockname()[1]
        proc = subprocess.Popen([sys.executable, "-c", BARE_SENDER, str(rate), str(port)])
        try:
            time.sleep(1.0)
            c0, t0 = _cpu_s(proc.pid), time.monotonic()
            time.sleep(COST_WINDOW_S / 2)
            return (_cpu_s(proc.pid) - c0) / (time.monotonic() - t0) * 100, _rss_mb(proc.pid)
        finally:
            proc.kill()
            proc.wait()


async def _cost() -> None:
    print(
        f"\ncost of the stub process: vehicles hovering, MAVSDK connected, PX4 rates,"
        f" {COST_WINDOW_S:g} s window:"
    )
    for speedup in (1.0, 20.0):
        rate = _nominal_send_rate(speedup)
        base_cpu, base_rss = await asyncio.to_thread(_baseline, rate)
        rows = []
        for count in (1, 4):
            cpu, rss = await _measure_stub(count, speedup)
            rows.append((count, cpu, rss))
            print(
                f"  speedup {speedup:3g}x, {count} vehicle(s): {cpu:5.2f} % CPU, {rss:5.1f} MB RSS"
                f"  -> {cpu / count:5.2f} % CPU and {rss / count:5.1f} MB per vehicle"
            )
        (n1, c1, r1), (n4, c4, r4) = rows
        print(
            f"  speedup {speedup:3g}x, each vehicle after the first: "
            f"{(c4 - c1) / (n4 - n1):5.2f} % CPU, {(r4 - r1) / (n4 - n1):5.2f} MB RSS"
        )
        print(
            f"  speedup {speedup:3g}x baseline: bare asyncio loop sending the same {rate:.0f} "
            f"datagrams/s: {base_cpu:5.2f} % CPU, {base_rss:5.1f} MB RSS; one stub vehicle = "
            f"{c1 / max(base_cpu, 0.01):4.1f} x its CPU, {r1 / base_rss:4.2f} x its RSS"
        )


async def _measure_stub(count: int, speedup: float) -> tuple[float, float]:
    base = free_loopback_ports(count)[0]
    links = Links()
    for k in range(count):
        await links.listen(base + k, 190 + k)
    stub = await asyncio.to_thread(
        _start_stub, "--count", str(count), "--speedup", str(speedup), "--mavlink-port", str(base)
    )
    try:
        systems = await links.wait_all()
        await asyncio.gather(*(_hover(s) for s in systems))
        await asyncio.sleep(1.0)
        c0, t0 = _cpu_s(stub.pid), time.monotonic()
        await asyncio.sleep(COST_WINDOW_S)
        cpu = (_cpu_s(stub.pid) - c0) / (time.monotonic() - t0) * 100
        return cpu, _rss_mb(stub.pid)
    finally:
        await links.close()
        stub.stop()


# --- capacity -------------------------------------------------------------------------


async def _capacity(
    title: str, steps: tuple[int, ...], *, per_process: bool, budget_s: float
) -> None:
    print(f"\ncapacity at speedup {CAPACITY_SPEEDUP:g}x, PX4 stream rates, {title}:")
    nominal = _nominal_send_rate(CAPACITY_SPEEDUP)
    started = time.monotonic()
    held = 0
    tmp = Path(os.environ.get("TMPDIR", "/tmp")) / f"bench-stub-{os.getpid()}"
    tmp.mkdir(exist_ok=True)
    try:
        for n in steps:
            if time.monotonic() - started > budget_s:
                print(f"  (stopped before {n} vehicles: time budget used)")
                break
            ok, line = await _capacity_step(n, per_process, nominal, tmp)
            print(line)
            if not ok:
                break
            held = n
    finally:
        for leftover in tmp.glob("*.sock"):
            with contextlib.suppress(FileNotFoundError):
                leftover.unlink()
        with contextlib.suppress(OSError):
            tmp.rmdir()
    print(f"  => held {held} vehicles ({title})")


async def _capacity_step(n: int, per_process: bool, nominal: float, tmp: Path) -> tuple[bool, str]:
    base = free_loopback_ports(n)[0]
    grounds: list[subprocess.Popen[str]] = []
    stubs: list[StubProcess] = []
    half = (n + 1) // 2
    groups = [[k] for k in range(n)] if per_process else [list(range(half)), list(range(half, n))]
    try:
        # MAVSDK side first, so that no stub's ephemeral port can take a ground port.
        for first in range(0, n, GROUND_BATCH):
            count = min(GROUND_BATCH, n - first)
            grounds.append(await asyncio.to_thread(_start_ground, base + first, count, n))
        for g, members in enumerate(groups):
            stubs.append(
                await asyncio.to_thread(
                    _start_stub,
                    "--instance",
                    str(members[0]),
                    "--count",
                    str(len(members)),
                    "--speedup",
                    str(CAPACITY_SPEEDUP),
                    "--mavlink-port",
                    str(base),
                    "--spacing",
                    "3",
                    control=str(tmp / f"c{g}.sock"),
                )
            )
        t_connect = time.monotonic()
        for proc in grounds:
            await asyncio.to_thread(_expect_line, proc, "connected")
        connect_s = time.monotonic() - t_connect
        (sent0, t0), cpu0 = _sent(stubs), sum(_cpu_s(s.pid) for s in stubs)
        ground0 = sum(_cpu_s(p.pid) for p in grounds)
        await asyncio.sleep(CAPACITY_WINDOW_S)
        (sent1, t1), cpu1 = _sent(stubs), sum(_cpu_s(s.pid) for s in stubs)
        ground1 = sum(_cpu_s(p.pid) for p in grounds)
        reports = [json.loads(await asyncio.to_thread(_expect_line, p, "{")) for p in grounds]
    finally:
        for proc in grounds:
            if proc.poll() is None:
                proc.kill()
            proc.wait()
            if proc.stdout is not None:
                proc.stdout.close()
        for s in stubs:
            s.stop()
    elapsed = t1 - t0
    rate = (sent1 - sent0) / elapsed / n
    drops = sum(r["drops"] for r in reports)
    connected = sum(r["connected"] for r in reports)
    stub_cpu = (cpu1 - cpu0) / elapsed * 100
    ground_cpu = (ground1 - ground0) / elapsed * 100
    ok = drops == 0 and connected == n and rate >= 0.95 * nominal
    load = os.getloadavg()[0]
    return ok, (
        f"  {n:4d} vehicles: {'held  ' if ok else 'FAILED'} links {connected}/{n}, drops {drops},"
        f" sent {rate:5.1f}/s per vehicle = {rate / nominal * 100:5.1f} % of nominal"
        f" {nominal:.0f}/s; CPU: stubs {stub_cpu:5.1f} %, MAVSDK {ground_cpu:5.1f} %"
        f" ({len(grounds)} processes); connected in {connect_s:4.1f} s; load {load:.1f}"
    )


def _start_ground(base: int, count: int, step: int) -> subprocess.Popen[str]:
    """MAVSDK for `count` of the `step` vehicles of a capacity step, in a child process."""
    connect_timeout_s = CONNECT_TIMEOUT_S + CONNECT_TIMEOUT_PER_VEHICLE_S * step
    cmd = [
        sys.executable,
        "-m",
        "bench.bench_stub_autopilot",
        "--ground",
        str(base),
        str(count),
        str(CAPACITY_WINDOW_S),
        str(connect_timeout_s),
    ]
    proc = subprocess.Popen(
        cmd,
        cwd=REPO,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
        start_new_session=True,
    )
    try:
        _expect_line(proc, "listening")
    except BaseException:
        proc.kill()
        proc.wait()
        raise
    return proc


def _expect_line(proc: subprocess.Popen[str], start: str) -> str:
    assert proc.stdout is not None
    line = proc.stdout.readline()
    if not line.startswith(start):
        raise RuntimeError(f"ground process said {line!r}, expected {start!r}...")
    return line


def _sent(stubs: list[StubProcess]) -> tuple[int, float]:
    """Datagrams sent so far by every stub, and the moment that count holds for."""
    from mavlink_sim import control

    before = time.monotonic()
    total = sum(
        v["sent"]
        for s in stubs
        for v in control.send(str(s.control), {"cmd": "ping"})["datagrams"].values()
    )
    return total, (before + time.monotonic()) / 2


# --- ground side of the capacity run (a child process) --------------------------------


async def _ground(
    base: int, count: int, window_s: float, connect_timeout_s: float
) -> dict[str, int]:
    """MAVSDK instances on `count` ports: wait for every vehicle, then count link drops."""
    links = Links()
    try:
        for k in range(count):
            await links.listen(base + k, 1 + (base + k) % 200)
        print("listening", flush=True)
        systems = await links.wait_all(connect_timeout_s)
        links.watch()
        print("connected", flush=True)
        await asyncio.sleep(window_s)
        connected = sum([await system.is_connected() for system in systems])
        return {"connected": connected, "drops": links.drops}
    finally:
        await links.close()


def _ground_main(argv: list[str]) -> None:
    from mavsdk import log_unsubscribe

    _quiet_mavsdk()
    try:
        report = asyncio.run(
            _ground(int(argv[0]), int(argv[1]), float(argv[2]), float(argv[3]))
        )
    finally:
        log_unsubscribe()
    print(json.dumps(report), flush=True)


if __name__ == "__main__":
    if sys.argv[1:2] == ["--ground"]:
        _ground_main(sys.argv[2:])
    else:
        main()
