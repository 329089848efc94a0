"""Before the mission: every agent up and meshed with every other, and, for a large fleet,
the machine out of the fleet's start-up (`fleetsim.quiet`)."""

from __future__ import annotations

import asyncio
import time

import structlog

from agent.link_stats import read_link_records
from fleetsim.fleet import SimDrone, SimFleet
from fleetsim.quiet import QUIET_MAX_WAIT_S, QUIET_WINDOW_S, quiet_windows, read_cpu_times
from ground.operator_link import OperatorLink

log = structlog.get_logger(__name__)

FLEET_UP_S = 90.0  # every agent connected and on the swarm link within this


async def wait_for_fleet(op: OperatorLink, fleet: SimFleet) -> None:
    """Every agent connected to its autopilot and on the swarm link, or a clear error."""
    ids = set(fleet.drones)

    def meshed(drone: SimDrone) -> bool:
        records = list(read_link_records(drone.folder))
        latest = max(records, key=lambda r: float(r.get("written_at", 0.0)), default=None)
        return latest is not None and int(latest.get("peers", 0)) >= len(ids) - 1

    def ready() -> bool:
        # Every drone sees every other before the mission, so the first auction has them all
        # (a 20-drone fleet still meeting re-auctioned at each join while it took off).
        return (ids <= set(op.statuses) and ids <= op.drones
                and all(meshed(d) for d in fleet.drones.values()))

    deadline = time.monotonic() + FLEET_UP_S
    while not ready():
        exited = fleet.exited()
        if exited:
            drone, code = next(iter(exited.items()))
            raise RuntimeError(f"agent of drone {drone} exited with {code} before the mission; "
                               f"see {fleet.drones[drone].agent_log}")
        if time.monotonic() > deadline:
            missing = sorted(ids - set(op.statuses)) or sorted(
                d.drone_id for d in fleet.drones.values() if not meshed(d))
            raise RuntimeError(f"drones {', '.join(missing)} did not come up (or meet every "
                               f"other drone) within {FLEET_UP_S:g} s")
        await op.wait_until(ready, 1.0)
    if fleet.options.large:
        await _wait_for_quiet()


async def _wait_for_quiet() -> None:
    """A large fleet's start-up keeps the machine's cores busy after every agent is ready:
    the mission waits for some idle CPU (`fleetsim.quiet`), bounded."""
    meter = quiet_windows()
    began = time.monotonic()
    while time.monotonic() - began < QUIET_MAX_WAIT_S:
        await asyncio.sleep(QUIET_WINDOW_S)
        if meter.observe(read_cpu_times()):
            log.info("fleet_quiet", waited_s=round(time.monotonic() - began, 1),
                     idle=meter.last_share)
            return
    log.warning("fleet_not_quiet", waited_s=round(time.monotonic() - began, 1),
                idle=meter.last_share)
