"""When each fault of the simulation's plan is due, sans-IO: fed each drone's progress at every
poll, it says which faults to inject now and which to skip, and why.

A drone fault is due when the drone has done its fraction of its work (inspected / (inspected
+ assigned)); a camera fault is scheduled at once, from the capture at that fraction on. A
fault aimed at a drone that is dead (killed by an earlier fault, possibly in the same poll)
is skipped with the reason, never injected. A drone whose agent is down for a restart (from
the poll that restarts it on) is waited for. What never falls due is reported by `never_applied()`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from fleetsim.faults import DroneFault

CAMERA_FAULTS = ("blur", "glare")
FRACTION_TOLERANCE = 1e-9


@dataclass(frozen=True)
class DroneProgress:
    """What the launcher last heard from a drone: is its agent up (not killed, not restarting),
    is it on the current mission, and its counts."""

    up: bool
    on_mission: bool
    inspected: int
    assigned: int


@dataclass(frozen=True)
class Inject:
    """Inject `fault` now; camera faults degrade captures from `from_shot` (0-based) on."""

    fault: DroneFault
    from_shot: int | None = None


@dataclass(frozen=True)
class Skip:
    """`fault` will not be injected: `why`."""

    fault: DroneFault
    why: str


class FaultSchedule:
    """The plan's drone faults, consumed as they fall due (each exactly once)."""

    def __init__(self, faults: tuple[DroneFault, ...] | list[DroneFault]) -> None:
        self.pending = list(faults)
        self.dead: set[str] = set()

    def due(self, progress: Mapping[str, DroneProgress]) -> list[Inject | Skip]:
        """The faults to act on now, in plan order."""
        out: list[Inject | Skip] = []
        going_down: set[str] = set()  # restarted in this very poll: wait until it is back
        for fault in list(self.pending):
            if fault.drone_id in self.dead:
                self.pending.remove(fault)
                out.append(Skip(fault, f"drone {fault.drone_id} is already dead"))
                continue
            p = progress.get(fault.drone_id)
            if p is None or not p.up or not p.on_mission or fault.drone_id in going_down:
                continue
            work = p.inspected + p.assigned
            if not work:
                continue
            if fault.kind in CAMERA_FAULTS:
                self.pending.remove(fault)
                out.append(Inject(fault, math.ceil(fault.fraction * work - FRACTION_TOLERANCE)))
            elif p.inspected / work >= fault.fraction - FRACTION_TOLERANCE:
                self.pending.remove(fault)
                out.append(Inject(fault))
                if fault.kind == "kill":
                    self.dead.add(fault.drone_id)
                elif fault.kind == "restart":
                    going_down.add(fault.drone_id)
        return out

    def never_applied(self) -> list[str]:
        return [f.describe() for f in self.pending]
