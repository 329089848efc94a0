"""Injecting a due fault into the running fleet: kill, restart, battery drop, camera defect.

An injection that cannot be carried out (the drone's vehicle is gone, its control socket
refuses) is logged and recorded as not applied; it never stops the run.
"""

from __future__ import annotations

import asyncio
import time
from dataclasses import dataclass

import structlog

from fleetsim.fleet import SimFleet
from fleetsim.schedule import Inject, Skip

log = structlog.get_logger(__name__)

RESTART_DELAY_S = 1.0


@dataclass
class FaultEvent:
    description: str
    drone_id: str | None
    at: float  # wall clock (time.time())
    mission_s: float  # simulated seconds since the mission started


@dataclass(frozen=True)
class FaultSkipped:
    fault: str
    why: str


class FaultInjector:
    """Carries out the schedule's decisions on `fleet`; `restarts` are the agents coming back."""

    def __init__(self, fleet: SimFleet, *, vehicles_die: bool) -> None:
        self.fleet = fleet
        self.vehicles_die = vehicles_die
        self.events: list[FaultEvent] = []
        self.skipped: list[FaultSkipped] = []
        self.restarts: set[asyncio.Task[None]] = set()

    async def act(self, decision: Inject | Skip, mission_s: float) -> None:
        fault = decision.fault
        if isinstance(decision, Skip):
            log.warning("fault_skipped", fault=fault.describe(), why=decision.why)
            self.skipped.append(FaultSkipped(fault.describe(), decision.why))
            return
        try:
            await self._inject(decision, mission_s)
        except Exception as exc:  # the run goes on: a fault plan must not end it
            why = f"{type(exc).__name__}: {exc}"
            log.error("fault_not_applied", fault=fault.describe(), error=why)
            self.skipped.append(FaultSkipped(fault.describe(), f"could not be applied: {why}"))

    async def _inject(self, decision: Inject, mission_s: float) -> None:
        fault, fleet = decision.fault, self.fleet
        drone = fleet.drones[fault.drone_id]
        if decision.from_shot is not None:
            from agent.capture.sources import schedule_sim_camera_fault  # OpenCV only if needed

            schedule_sim_camera_fault(drone.folder, fault.kind, decision.from_shot)
            log.warning("fault_scheduled", fault=fault.describe(), from_shot=decision.from_shot)
            self._note(f"{fault.describe()} (from capture {decision.from_shot + 1})",
                       fault.drone_id, mission_s)
            return
        log.warning("fault_injected", fault=fault.describe(), mission_s=round(mission_s, 1))
        if fault.kind == "kill":
            fleet.kill(fault.drone_id, vehicle=self.vehicles_die)
        elif fault.kind == "restart":
            fleet.kill(fault.drone_id, vehicle=False)
            # Comes back after a pause without holding up the launcher's loop meanwhile.
            task = asyncio.create_task(self._restart_later(fault.drone_id))
            self.restarts.add(task)
        elif fault.kind == "battery":
            from mavlink_sim.control import send

            reply = await asyncio.to_thread(
                send, drone.control_path, {"cmd": "fault", "spec": f"battery:{fault.battery_pct:g}"}
            )
            if not reply.get("ok"):
                raise RuntimeError(f"the stub refused it: {reply}")
        self._note(fault.describe(), fault.drone_id, mission_s)

    def _note(self, description: str, drone_id: str | None, mission_s: float) -> None:
        self.events.append(FaultEvent(description, drone_id, time.time(), mission_s))

    async def _restart_later(self, drone_id: str) -> None:
        await asyncio.sleep(RESTART_DELAY_S)
        await self.fleet.restart_agent(drone_id)

    def reap_restarts(self) -> None:
        """Forget restarts that are done; one that failed fails the run."""
        for task in [t for t in self.restarts if t.done()]:
            self.restarts.discard(task)
            task.result()

    async def cancel_restarts(self) -> None:
        for task in self.restarts:
            task.cancel()
        await asyncio.gather(*self.restarts, return_exceptions=True)
