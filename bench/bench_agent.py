"""The agent in the fleet simulation: failure detection and recovery per kill, mission time
against fleet size for one plant, and one agent's RSS and CPU idle and flying.

Baselines measured in the same run: N=1 for mission time, and a bare process holding one
connected MAVSDK instance for the agent's footprint. Detection and recovery (until every row
of the dead drone is with a survivor) are printed with the policy that decides them and the
grace it held the rows for (the conservative grace dominates recovery by design).
"""

from __future__ import annotations

import asyncio
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from agent.logs import configure_logging
from fleetsim.faults import DroneFault
from fleetsim.fleet import AgentSettings, FleetOptions, SimFleet
from fleetsim.report import summarise
from fleetsim.runner import SimOptions, SimProgress, launch_point, run_simulation
from ground.pv_layout import pv_plant_layout

PLANT = tuple(pv_plant_layout(30, seed=3))
SPEEDUP = 10.0
TICKS = os.sysconf("SC_CLK_TCK")


def proc_sample(pid: int) -> tuple[float, float]:
    """(cpu seconds, rss MB) of a process from /proc."""
    with open(f"/proc/{pid}/stat") as handle:
        fields = handle.read().rsplit(")", 1)[1].split()
    cpu = (int(fields[11]) + int(fields[12])) / TICKS
    with open(f"/proc/{pid}/status") as handle:
        rss_kb = next(int(line.split()[1]) for line in handle if line.startswith("VmRSS:"))
    return cpu, rss_kb / 1024


def agent_pids(marker: str) -> list[int]:
    pids = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/cmdline", "rb") as handle:
                cmd = handle.read().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if " agent --config " in cmd and marker in cmd:
            pids.append(int(entry))
    return pids


async def footprint(pids: list[int], seconds: float) -> tuple[float, float]:
    """Mean CPU % and RSS MB per process over `seconds`."""
    start = {p: proc_sample(p) for p in pids}
    await asyncio.sleep(seconds)
    cpu, rss = [], []
    for pid, (cpu0, _) in start.items():
        try:
            cpu1, mb = proc_sample(pid)
        except OSError:
            continue
        cpu.append(100 * (cpu1 - cpu0) / seconds)
        rss.append(mb)
    return statistics.mean(cpu or [0.0]), statistics.mean(rss or [0.0])


async def mavsdk_baseline(seconds: float) -> tuple[float, float]:
    """A process that only holds one MAVSDK instance connected to a stub."""
    with tempfile.TemporaryDirectory() as tmp:
        fleet = SimFleet(Path(tmp), FleetOptions(drones=1, speedup=SPEEDUP,
                                                 home=(37.44, -5.99, 50.0)))
        fleet.write_configs()
        drone = fleet.drones["1"]
        async with fleet:
            await fleet.start_stub(drone)
            code = (
                "import asyncio\nfrom agent.autopilot import Autopilot\n"
                "async def main():\n"
                f"    a = Autopilot('udpin://127.0.0.1:{drone.mavlink_port}')\n"
                "    await a.connect(20)\n    await a.wait_healthy(20)\n"
                "    print('up', flush=True)\n    await asyncio.sleep(3600)\n"
                "asyncio.run(main())\n"
            )
            proc = await asyncio.create_subprocess_exec(
                sys.executable, "-c", code, stdout=asyncio.subprocess.PIPE,
                stderr=asyncio.subprocess.DEVNULL,
            )
            try:
                assert proc.stdout is not None
                await asyncio.wait_for(proc.stdout.readline(), 30)
                return await footprint([proc.pid], seconds)
            finally:
                proc.kill()
                await proc.wait()


async def idle_agents(seconds: float) -> tuple[float, float]:
    with tempfile.TemporaryDirectory() as tmp:
        fleet = SimFleet(Path(tmp), FleetOptions(drones=2, speedup=SPEEDUP,
                                                 home=(37.44, -5.99, 50.0)))
        fleet.write_configs()
        async with fleet:
            await fleet.start()
            await asyncio.sleep(8)  # connected, healthy, on the swarm link
            return await footprint(agent_pids(tmp), seconds)


async def simulate(drones: int, *, faults: tuple[DroneFault, ...] = (),
                   policy: str = "conservative",
                   sample: bool = False) -> tuple[dict[str, Any], tuple[float, float] | None]:
    with tempfile.TemporaryDirectory() as tmp:
        options = SimOptions(drones=drones, waypoints=PLANT, out=Path(tmp), speedup=SPEEDUP,
                             faults=faults, agents=AgentSettings(partition_policy=policy),
                             timeout_s=300)
        sampled: list[tuple[float, float]] = []
        flying = asyncio.Event()

        def on_progress(progress: SimProgress) -> None:
            if progress.mission_s > 40.0:  # take-off done, well into the routes
                flying.set()

        async def sampler() -> None:
            await flying.wait()
            sampled.append(await footprint(agent_pids(tmp), 3.0))

        task = asyncio.create_task(sampler()) if sample else None
        run = await run_simulation(options, on_progress)
        if task is not None:
            task.cancel()
        return summarise(run), (sampled[0] if sampled else None)


async def run_all() -> None:
    print(f"plant: {len(PLANT)} waypoints (seed 3), speedup {SPEEDUP:g}x, launch "
          f"{launch_point(PLANT)}")
    print("\n[1] failure detection and recovery, 5 drones, drone 2 killed at 40 % of its work")
    for policy in ("optimistic", "conservative"):
        summary, _ = await simulate(5, faults=(DroneFault("kill", "2", 0.4),), policy=policy)
        detect = summary["detection_latency_s"].get("2")
        recover = summary["recovery_latency_s"].get("2")
        grace = summary["recovery_grace_s"].get("2")
        print(f"  {policy:12s} detection {detect} s  recovery {recover} s (wall, of which "
              f"{grace} s grace)  "
              f"inspected {summary['waypoints_inspected']}/{summary['waypoints_total']}  "
              f"duplicated {summary['waypoints_duplicated']}  auctions {summary['auctions']}")
    print("  (conservative holds a lost drone's route for its 60 s simulated grace "
          f"= {60 / SPEEDUP:g} s wall before re-auctioning it)")

    print("\n[2] mission time against fleet size (same plant, no faults)")
    base: float | None = None
    for n in (1, 2, 3, 5):
        started = time.perf_counter()
        summary, _ = await simulate(n)
        mission = float(summary["mission_time_s"])
        base = base or mission
        print(f"  N={n}: mission {mission:7.1f} s simulated  x{base / mission:4.2f} faster than "
              f"N=1  makespan {summary['makespan_m']:6.1f} m  "
              f"total {summary['total_distance_m']:6.1f} m  "
              f"({time.perf_counter() - started:.0f} s wall)")

    print("\n[3] one agent's footprint (CPU % of one core, RSS)")
    base_cpu, base_rss = await mavsdk_baseline(5.0)
    print(f"  baseline: a process holding one connected MAVSDK instance: {base_cpu:5.2f} % CPU"
          f"  {base_rss:6.1f} MB")
    cpu, rss = await idle_agents(5.0)
    print(f"  agent idle (connected, on the swarm link, no mission): {cpu:5.2f} % CPU  "
          f"{rss:6.1f} MB   = x{cpu / max(base_cpu, 1e-6):.1f} CPU, x{rss / base_rss:.2f} RSS")
    _, flying = await simulate(5, sample=True)
    if flying is not None:
        cpu, rss = flying
        print(f"  agent flying (5-drone mission, mean per agent): {cpu:5.2f} % CPU  "
              f"{rss:6.1f} MB   = x{cpu / max(base_cpu, 1e-6):.1f} CPU, x{rss / base_rss:.2f} RSS")


def main() -> None:
    configure_logging("console", "ERROR")
    asyncio.run(run_all())


if __name__ == "__main__":
    main()
