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
from dataclasses import dataclass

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
