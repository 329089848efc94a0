"""The live view's cost in the operator process.

[1] CPU (% of one core) of an operator process that hears ten drones, with the view off (the
baseline, measured in the same run), serving no page, one page and five pages; each mode
measured ROUNDS times, interleaved, and averaged. The drones are ten real SwarmLink nodes
(Zenoh on loopback, one helper process) reporting their status five times a second, as
drones of a 10x simulation do (the field sends one a second), on a mission whose state
changes twice a second (an inspection each time). Pages are server-sent-event readers in
this process, so their cost is not counted.

[2] The update loop alone, in process: CPU time of one tick (the picture, the diff, the JSON)
for the same fleet, and what it costs at the stream's rate; against a full snapshot.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import signal
import statistics
import sys
import time

import aiohttp
import msgspec

from agent.kb.facts import AssignmentFact, Facts, InspectionFact, MissionSpec, Target
from agent.logs import configure_logging
from agent.messages import DroneStatus, FactsUpdate
from agent.sync import split_facts
from bench.bench_agent import proc_sample
from fleetsim.ports import free_loopback_port, free_loopback_ports
from swarmlink import SwarmLinkConfig, SwarmLinkNode

DRONES = 10
WAYPOINTS = 600
STATUS_HZ = 5.0
FACTS_HZ = 2.0
SETTLE_S = 3.0
MEASURE_S = 12.0
ROUNDS = 2
RESEND_SPEC_S = 5.0
TICKS = 400
FLEET_ID = "bench-web"
SECRET = b"bench web view fleet secret 0123"
ORIGIN = (37.4419, -5.9876)
MODES = (("operator link alone (baseline)", 0), ("live view, no page", 0),
         ("live view, 1 page", 1), ("live view, 5 pages", 5))


def mission() -> MissionSpec:
    waypoints = tuple(Target(f"r{i}", ORIGIN[0] + 0.00007 * (i // 12),
                               ORIGIN[1] + 0.0004 * (i % 12)) for i in range(WAYPOINTS))
    return MissionSpec.create(FLEET_ID, "bench plant", 1000.0, 20.0, waypoints)


# -- the helper processes ----------------------------------------------------------------------

async def fleet(ports: list[int]) -> None:
    """Ten drones: statuses at STATUS_HZ; drone 1 also publishes the mission's facts."""
    spec = mission()
    nodes = [SwarmLinkNode(SwarmLinkConfig(
        drone_id=str(i + 1), fleet_id=FLEET_ID, fleet_secret=SECRET,
        listen=(f"tcp/127.0.0.1:{port}",))) for i, port in enumerate(ports)]
    async with contextlib.AsyncExitStack() as stack:
        for node in nodes:
            await stack.enter_async_context(node)
        clients = [n.client() for n in nodes]
        routes = {i: [w.id for w in spec.waypoints[i::DRONES]] for i in range(DRONES)}
        assigned = tuple(AssignmentFact(w, str(i + 1), "a1", 1, "1", 1, k)
                         for i, route in routes.items() for k, w in enumerate(route))
        print("up", flush=True)
        tick, done = 0, 0
        while True:
            now = time.time()
            for i, client in enumerate(clients):
                t = tick / STATUS_HZ
                client.forward(DroneStatus, DroneStatus(
                    drone_id=str(i + 1), incarnation=0, mission_id=spec.mission_id,
                    state="inspecting", battery_pct=90.0 - t / 100,
                    lat=ORIGIN[0] + 0.0001 * i + 0.00002 * (t % 50),
                    lon=ORIGIN[1] + 0.00003 * (t % 50), rel_alt_m=20.0, in_air=True,
                    assigned=len(routes[i]), inspected=0, rejected=0, distance_m=t,
                    digest="x", sent_at=now, heading_deg=90.0, work=routes[i][0]))
            if tick % round(RESEND_SPEC_S * STATUS_HZ) == 0:  # for operators joining late
                for part in split_facts(Facts(spec.mission_id, spec=spec, assignments=assigned)):
                    clients[0].forward(FactsUpdate, FactsUpdate(facts=part))
            if tick % round(STATUS_HZ / FACTS_HZ) == 0 and done < WAYPOINTS:
                w = spec.waypoints[done]
                clients[0].forward(FactsUpdate, FactsUpdate(facts=Facts(
                    spec.mission_id, inspections=(InspectionFact(w.id, "1", f"1-{w.id}", now),))))
                done += 1
            tick += 1
            await asyncio.sleep(1 / STATUS_HZ)


async def operator(ports: list[int], web_port: int) -> None:
    """An operator link (read-only) with, if `web_port`, the live view on it."""
    from ground.operator_link import OperatorLink
    from ground.web import Bind, LiveView

    config = SwarmLinkConfig(drone_id="operator", fleet_id=FLEET_ID, fleet_secret=SECRET,
                             role="operator",
                             connect=tuple(f"tcp/127.0.0.1:{p}" for p in ports))
    stop = asyncio.Event()
    asyncio.get_running_loop().add_signal_handler(signal.SIGTERM, stop.set)
    async with OperatorLink(config, serve=False) as op:
        view = LiveView(Bind("127.0.0.1", web_port), max_attempts=3) if web_port else None
        if view is not None:
            await view.start()
            view.attach(op)
        heard = await op.wait_until(
            lambda: len(op.statuses) == DRONES and op.kb.state.spec is not None, 60)
        print("ready" if heard else "the fleet is not heard", flush=True)
        await stop.wait()
        if view is not None:
            await view.stop()


# -- the measurement ---------------------------------------------------------------------------

async def read_pages(url: str, pages: int, stop: asyncio.Event) -> tuple[int, int]:
    """(events, bytes) read by `pages` concurrent stream readers until `stop`."""
    totals = [0, 0]

    async def page(session: aiohttp.ClientSession) -> None:
        async with session.get(url) as response:
            async for line in response.content:
                totals[1] += len(line)
                if line.startswith(b"event: "):
                    totals[0] += 1

    async with aiohttp.ClientSession(timeout=aiohttp.ClientTimeout(total=None)) as session:
        tasks = [asyncio.create_task(page(session)) for _ in range(pages)]
        await stop.wait()
        for task in tasks:
            task.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
    return totals[0], totals[1]


async def measure(ports: list[int], web: bool, pages: int) -> tuple[float, float, float]:
    """(CPU %, stream events/s per page, bytes/s per page) of one operator process."""
    web_port = free_loopback_port() if web else 0
    proc = await asyncio.create_subprocess_exec(
        sys.executable, "-m", "bench.bench_web", "operator", "--web-port", str(web_port),
        *map(str, ports), stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.DEVNULL)
    try:
        assert proc.stdout is not None
        line = await asyncio.wait_for(proc.stdout.readline(), 90)
        if line.strip() != b"ready":
            raise RuntimeError("the operator did not hear the fleet")
        stop = asyncio.Event()
        reader = asyncio.create_task(read_pages(
            f"http://127.0.0.1:{web_port}/api/stream", pages, stop)) if pages else None
        await asyncio.sleep(SETTLE_S)
        cpu0, _ = proc_sample(proc.pid)
        started = time.perf_counter()
        await asyncio.sleep(MEASURE_S)
        cpu1, _ = proc_sample(proc.pid)
        elapsed = time.perf_counter() - started
        stop.set()
        events, size = await reader if reader is not None else (0, 0)
        span = MEASURE_S + SETTLE_S
        return (100 * (cpu1 - cpu0) / elapsed, events / span / max(pages, 1),
                size / span / max(pages, 1))
    finally:
        if proc.returncode is None:
            proc.send_signal(signal.SIGTERM)
            try:
                await asyncio.wait_for(proc.wait(), 10)
            except TimeoutError:
                proc.kill()
                await proc.wait()


async def operator_cpu(ports: list[int]) -> None:
    print(f"[1] operator process: {DRONES} drones reporting {STATUS_HZ:g} times a second, "
          f"a new fact {FACTS_HZ:g} times a second; CPU over {MEASURE_S:g} s x {ROUNDS}")
    figures: dict[str, list[tuple[float, float, float]]] = {name: [] for name, _ in MODES}
    for _ in range(ROUNDS):
        for index, (name, pages) in enumerate(MODES):
            figures[name].append(await measure(ports, web=index > 0, pages=pages))
    baseline = statistics.mean(f[0] for f in figures[MODES[0][0]])
    print(f"  {MODES[0][0]:32s} {baseline:5.2f} % CPU")
    for name, pages in MODES[1:]:
        cpu = statistics.mean(f[0] for f in figures[name])
        rate = statistics.mean(f[1] for f in figures[name])
        volume = statistics.mean(f[2] for f in figures[name])
        stream = f"  {rate:4.1f} updates/s, {volume / 1024:5.1f} KiB/s a page" if pages else ""
        print(f"  {name:32s} {cpu:5.2f} % CPU  view costs {cpu - baseline:+5.2f} % of a core "
              f"(x{cpu / max(baseline, 1e-6):.2f} the baseline){stream}")


def update_loop() -> None:
    """Time the feed's tick and a snapshot on a picture like the bench fleet's."""
    from agent.kb.state import MissionState
    from ground.web.feed import UPDATE_HZ, Feed
    from ground.web.model import FleetPicture, Heard

    spec = mission()
    state = MissionState()
    state.merge(Facts(spec.mission_id, spec=spec, assignments=tuple(
        AssignmentFact(w.id, str(i % DRONES + 1), "a1", 1, "1", 1, i)
        for i, w in enumerate(spec.waypoints))))
    picture = FleetPicture(FLEET_ID, 3)
    picture.facts(state.facts(), state, time.time())
    heard = Heard(state, frozenset(str(i + 1) for i in range(DRONES)), {})
    feed = Feed(picture, lambda: heard)
    feed.tick()

    def statuses(t: int) -> None:
        for i in range(DRONES):
            picture.status(DroneStatus(
                drone_id=str(i + 1), incarnation=0, mission_id=spec.mission_id, state="x",
                battery_pct=90.0, lat=ORIGIN[0] + 0.0001 * i + 0.00002 * t, lon=ORIGIN[1],
                rel_alt_m=20.0, in_air=True, assigned=3, inspected=0, rejected=0,
                distance_m=0.0, digest="x", sent_at=0.0), str(i + 1), time.time())

    quiet = changed = 0.0
    for t in range(TICKS):
        statuses(t)
        started = time.process_time()
        feed.tick()
        quiet += time.process_time() - started
        w = spec.waypoints[t % WAYPOINTS]
        new = state.merge(Facts(spec.mission_id, inspections=(
            InspectionFact(w.id, "1", f"1-{w.id}-{t}", float(t)),)))
        picture.facts(new, state, time.time())
        started = time.process_time()
        feed.tick()
        changed += time.process_time() - started
    started = time.process_time()
    for _ in range(20):
        msgspec.json.encode(feed.document())
    snapshot = (time.process_time() - started) / 20
    per_tick, per_change = quiet / TICKS, changed / TICKS
    print(f"\n[2] the update loop alone ({DRONES} drones, {WAYPOINTS} waypoints, "
          f"{UPDATE_HZ:g} ticks/s)")
    print(f"  a tick, drones moved:                 {per_tick * 1e6:7.0f} µs  = "
          f"{100 * per_tick * UPDATE_HZ:5.2f} % of a core at {UPDATE_HZ:g} Hz")
    print(f"  a tick, mission state changed too:    {per_change * 1e6:7.0f} µs  = "
          f"{100 * per_change * UPDATE_HZ:5.2f} % of a core at {UPDATE_HZ:g} Hz")
    print(f"  baseline, a full snapshot (new page): {snapshot * 1e6:7.0f} µs  "
          f"(a tick is x{per_tick / snapshot:.2f} of it)")


async def run_all() -> None:
    ports = free_loopback_ports(DRONES)
    helper = await asyncio.create_subprocess_exec(
        sys.executable, "-m", "bench.bench_web", "fleet", *map(str, ports),
        stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.DEVNULL)
    try:
        assert helper.stdout is not None
        await asyncio.wait_for(helper.stdout.readline(), 60)
        await operator_cpu(ports)
    finally:
        helper.kill()
        await helper.wait()


def main() -> None:
    configure_logging("console", "ERROR")
    asyncio.run(run_all())
    update_loop()


def _helper(argv: list[str]) -> None:
    parser = argparse.ArgumentParser(prog="bench.bench_web")
    parser.add_argument("role", choices=["fleet", "operator"])
    parser.add_argument("--web-port", type=int, default=0)
    parser.add_argument("ports", type=int, nargs="+")
    args = parser.parse_args(argv)
    configure_logging("console", "ERROR")
    if args.role == "fleet":
        asyncio.run(fleet(args.ports))
    else:
        asyncio.run(operator(args.ports, args.web_port))


if __name__ == "__main__":
    _helper(sys.argv[1:])
