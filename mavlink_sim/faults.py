"""Fault plans: the `--fault` syntax, its validation, and when each fault fires.

Syntax of one fault (repeat `--fault` for several):

    [iN:]KIND[:ARG][@t=S | @airborne=S]

    crash            all output stops at once and for good (input is ignored too)
    link-loss:T      no MAVLink either way for T seconds of *wall* time, then the link is back
    battery:P        the battery drops to P % (0-100) at once; PX4's warnings and
                     COM_LOW_BAT_ACT failsafe follow from the new level
    gps-loss[:T]     GPS fix lost, for T simulated seconds (default: for good); arming is
                     refused and, in the air, PX4's failsafe lands where it is
    reject:N         the next N action commands get MAV_RESULT_DENIED (the requests MAVSDK
                     sends by itself, REQUEST_MESSAGE, SET_MESSAGE_INTERVAL..., are not counted)
    motor-failure    a motor fails: the vehicle sinks at 3 m/s in LAND, refuses every other
                     mode, disarms on the ground and cannot be armed again

    iN:              only the vehicle with instance number N (default: every vehicle)
    @t=S             at S simulated seconds after start (default: at once)
    @airborne=S      S simulated seconds after the vehicle first leaves the ground

Link loss is in wall seconds because the link is judged in wall time (MAVSDK declares a
vehicle lost after ~2 s without heartbeats, whatever the speedup); everything the vehicle
itself does, and when faults happen, is simulated time.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from mavlink_sim.commander import Commander
    from mavlink_sim.events import Event
    from mavlink_sim.vehicle import Vehicle

KINDS = ("crash", "link-loss", "battery", "gps-loss", "reject", "motor-failure")
USAGE = "crash | link-loss:T | battery:P | gps-loss[:T] | reject:N | motor-failure"

_SPEC = re.compile(
    r"^(?:i(?P<instance>\d+):)?(?P<kind>[a-z-]+)(?::(?P<arg>[^@]*))?"
    r"(?:@(?P<trigger>t|airborne)=(?P<when>[^@]*))?$"
)


@dataclass(frozen=True)
class FaultSpec:
    """One parsed fault."""

    kind: str
    arg: float | None = None
    trigger: str | None = None  # None (now), "t" or "airborne"
    when: float = 0.0
    instance: int | None = None

    def describe(self) -> str:
        text = self.kind if self.arg is None else f"{self.kind}:{self.arg:g}"
        if self.trigger:
            text += f"@{self.trigger}={self.when:g}"
        return text if self.instance is None else f"i{self.instance}:{text}"


def parse_fault(text: str) -> FaultSpec:
    """Parse one fault; raises ValueError naming what is wrong and the accepted forms."""
    raw = text.strip()
    match = _SPEC.match(raw)
    if not match:
        raise ValueError(
            f"bad fault {text!r}: expected [iN:]KIND[:ARG][@t=S|@airborne=S], KIND one of {USAGE}"
        )
    kind = match["kind"]
    if kind not in KINDS:
        raise ValueError(f"bad fault {text!r}: unknown kind {kind!r}; known: {USAGE}")
    arg = _parse_arg(text, kind, match["arg"])
    trigger, when = match["trigger"], 0.0
    if trigger is not None:
        when = _number(text, f"@{trigger}", match["when"])
        if when < 0:
            raise ValueError(f"bad fault {text!r}: @{trigger} must be >= 0 seconds")
    instance = int(match["instance"]) if match["instance"] is not None else None
    return FaultSpec(kind, arg, trigger, when, instance)


def _parse_arg(text: str, kind: str, raw: str | None) -> float | None:
    if kind in ("crash", "motor-failure"):
        if raw is not None:
            raise ValueError(f"bad fault {text!r}: {kind} takes no argument")
        return None
    if raw is None:
        if kind == "gps-loss":
            return None
        raise ValueError(f"bad fault {text!r}: {kind} needs an argument ({USAGE})")
    value = _number(text, kind, raw)
    if kind == "battery" and not 0.0 <= value <= 100.0:
        raise ValueError(f"bad fault {text!r}: battery level must be 0-100 %")
    if kind in ("link-loss", "gps-loss") and value <= 0.0:
        raise ValueError(f"bad fault {text!r}: {kind} duration must be > 0 seconds")
    if kind == "reject" and (value < 1 or value != int(value)):
        raise ValueError(f"bad fault {text!r}: reject needs a whole number of commands >= 1")
    return value


def _number(text: str, what: str, raw: str) -> float:
    try:
        value = float(raw)
    except ValueError:
        raise ValueError(f"bad fault {text!r}: {what} needs a number, got {raw!r}") from None
    if not math.isfinite(value):
        raise ValueError(f"bad fault {text!r}: {what} needs a finite number")
    return value


class FaultSchedule:
    """Faults waiting for their trigger time; `due` hands back those that fire."""

    def __init__(self, specs: list[FaultSpec] | None = None) -> None:
        self.pending: list[FaultSpec] = list(specs or [])

    def add(self, spec: FaultSpec) -> None:
        self.pending.append(spec)

    def due(self, sim_time: float, airborne_since: float | None) -> list[FaultSpec]:
        fired, waiting = [], []
        for spec in self.pending:
            if (
                spec.trigger is None
                or (spec.trigger == "t" and sim_time >= spec.when)
                or (
                    spec.trigger == "airborne"
                    and airborne_since is not None
                    and sim_time - airborne_since >= spec.when
                )
            ):
                fired.append(spec)
            else:
                waiting.append(spec)
        self.pending = waiting
        return fired


class ActiveFaults:
    """The lasting effects of injected faults on one vehicle, and how they are applied."""

    def __init__(self) -> None:
        self.crashed = False
        self.link_down_until = -math.inf  # link time
        self.reject_remaining = 0
        self.gps_restore_at: float | None = None  # simulated time

    def link_up(self, link_now: float) -> bool:
        return not self.crashed and link_now >= self.link_down_until

    def apply(
        self, spec: FaultSpec, sim_now: float, link_now: float, vehicle: Vehicle,
        commander: Commander,
    ) -> Iterable[Event]:
        kind, arg = spec.kind, spec.arg
        if kind == "crash":
            self.crashed = True
        elif kind == "link-loss":
            self.link_down_until = link_now + float(arg or 0.0)
        elif kind == "battery":
            vehicle.battery.set_remaining(float(arg or 0.0) / 100.0)
        elif kind == "gps-loss":
            self.gps_restore_at = None if arg is None else sim_now + arg
            return commander.gps_lost()
        elif kind == "reject":
            self.reject_remaining += int(arg or 0)
        elif kind == "motor-failure":
            return commander.motor_failure()
        else:
            raise ValueError(f"unknown fault kind {kind!r}")
        return []

    def clear(self, kind: str, commander: Commander) -> Iterable[Event]:
        """End a lasting fault early: link-loss, gps-loss, reject, or all of them."""
        if kind not in ("link-loss", "gps-loss", "reject", "all"):
            raise ValueError(f"{kind!r} cannot be cleared (only link-loss, gps-loss, reject, all)")
        events: list[Event] = []
        if kind in ("link-loss", "all"):
            self.link_down_until = -math.inf
        if kind in ("gps-loss", "all"):
            self.gps_restore_at = None
            events.extend(commander.gps_restored())
        if kind in ("reject", "all"):
            self.reject_remaining = 0
        return events

