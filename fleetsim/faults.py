"""The simulation's fault plan: what happens to which drone when it has done a fraction of its work.

Syntax (one flag per fault, repeatable):
  --kill ID@F            agent and vehicle die together (SIGKILL) at fraction F of ID's work
  --restart ID@F         ID's agent is SIGKILLed and started again; its vehicle keeps flying
  --blur ID@F            ID's captures are motion-blurred from then on
  --glare ID@F           ID's captures show sun glare from then on
  --battery ID@F:PCT     ID's battery drops to PCT % at that point
  --partition A,B|C,D@F[:SECONDS]
                         the fleet splits into the groups at fraction F of the whole mission,
                         for SECONDS of simulated time (or until the end)
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Literal

FaultKind = Literal["kill", "restart", "blur", "glare", "battery"]
DRONE_FAULTS: tuple[FaultKind, ...] = ("kill", "restart", "blur", "glare", "battery")

_DRONE_FAULT = re.compile(r"^(?P<id>[A-Za-z0-9_.-]+)@(?P<f>[0-9.]+)(?::(?P<pct>[0-9.]+))?$")
_PARTITION = re.compile(r"^(?P<groups>[A-Za-z0-9_.,|-]+)@(?P<f>[0-9.]+)(?::(?P<secs>[0-9.]+))?$")


class FaultSpecError(ValueError):
    """A fault flag that cannot be parsed; the message quotes it and says what is expected."""


@dataclass(frozen=True)
class DroneFault:
    kind: FaultKind
    drone_id: str
    fraction: float
    battery_pct: float | None = None

    def describe(self) -> str:
        extra = f":{self.battery_pct:g}" if self.battery_pct is not None else ""
        return f"{self.kind} {self.drone_id}@{self.fraction:g}{extra}"


@dataclass(frozen=True)
class PartitionFault:
    groups: tuple[frozenset[str], ...]
    fraction: float
    duration_s: float | None

    def describe(self) -> str:
        groups = "|".join(",".join(sorted(g)) for g in self.groups)
        until = f":{self.duration_s:g}" if self.duration_s is not None else ""
        return f"partition {groups}@{self.fraction:g}{until}"


def _fraction(text: str, flag: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise FaultSpecError(f"{flag}: fraction {text!r} is not a number") from None
    if not 0.0 <= value <= 1.0:
        raise FaultSpecError(f"{flag}: fraction {value:g} must be within 0..1")
    return value


def parse_drone_fault(kind: FaultKind, text: str, drones: set[str]) -> DroneFault:
    flag = f"--{kind} {text}"
    match = _DRONE_FAULT.match(text.strip())
    if match is None:
        form = "ID@F:PCT" if kind == "battery" else "ID@F"
        raise FaultSpecError(f"{flag}: expected {form}, e.g. 2@0.4")
    drone_id = match["id"]
    if drone_id not in drones:
        raise FaultSpecError(f"{flag}: no drone {drone_id!r} (drones: {', '.join(sorted(drones))})")
    pct: float | None = None
    if kind == "battery":
        if match["pct"] is None:
            raise FaultSpecError(f"{flag}: expected ID@F:PCT, e.g. 3@0.5:15")
        pct = float(match["pct"])
        if not 0.0 <= pct <= 100.0:
            raise FaultSpecError(f"{flag}: battery {pct:g} % must be within 0..100")
    elif match["pct"] is not None:
        raise FaultSpecError(f"{flag}: unexpected ':{match['pct']}' (only --battery takes one)")
    return DroneFault(kind, drone_id, _fraction(match["f"], flag), pct)


def parse_partition(text: str, drones: set[str]) -> PartitionFault:
    flag = f"--partition {text}"
    match = _PARTITION.match(text.strip())
    if match is None:
        raise FaultSpecError(f"{flag}: expected A,B|C,D@F[:SECONDS], e.g. 1,2,3|4,5@0.3:60")
    groups = tuple(frozenset(g.split(",")) for g in match["groups"].split("|"))
    if len(groups) < 2 or any("" in g for g in groups):
        raise FaultSpecError(f"{flag}: needs at least two non-empty groups separated by |")
    seen: set[str] = set()
    for group in groups:
        unknown = group - drones
        if unknown:
            raise FaultSpecError(f"{flag}: no drone(s) {', '.join(sorted(unknown))}")
        twice = group & seen
        if twice:
            raise FaultSpecError(f"{flag}: drone(s) {', '.join(sorted(twice))} in two groups")
        seen |= group
    rest = drones - seen
    if rest:  # drones not named stay with the first group
        groups = (groups[0] | rest, *groups[1:])
    secs = float(match["secs"]) if match["secs"] is not None else None
    if secs is not None and secs <= 0:
        raise FaultSpecError(f"{flag}: duration must be > 0 s")
    return PartitionFault(groups, _fraction(match["f"], flag), secs)
