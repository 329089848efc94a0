"""Waiting for the machine to come out of the fleet's start-up before the mission starts.

Forty processes starting on two cores (imports, autopilot connections, gimbals, meshing)
keep both cores busy for tens of seconds after the last agent says it is ready. A mission
sent then meets agents whose loops are that far behind: a 20-drone fleet's first auction
had not closed round 0 after 29 s and shed its members one by one as silent. In the field
every drone has its own computer and the crew starts the mission once the fleet is up; the
sim does the same by waiting until some CPU is free again (`QuietMeter`), for a bounded time.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

PROC_STAT = Path("/proc/stat")
QUIET_IDLE = 0.25  # the machine counts as quiet with this share of its CPU time idle ...
QUIET_WINDOW_S = 3.0  # ... over a window this long
QUIET_MAX_WAIT_S = 60.0  # and the mission starts after this at the latest


@dataclass(frozen=True)
class CpuTimes:
    """Cumulative CPU time of the whole machine (any unit): all of it, and the idle part."""

    total: float
    idle: float


def read_cpu_times(path: Path = PROC_STAT) -> CpuTimes | None:
    """The machine's CPU times from Linux's /proc/stat (None where there is none)."""
    try:
        fields = path.read_text().split("\n", 1)[0].split()
    except OSError:
        return None
    if len(fields) < 6 or fields[0] != "cpu":
        return None
    try:
        values = [float(v) for v in fields[1:9]]
    except ValueError:
        return None
    return CpuTimes(total=sum(values), idle=values[3] + values[4])  # idle + iowait


def idle_share(before: CpuTimes, after: CpuTimes) -> float | None:
    """The idle share of the CPU time between two readings (None: no time passed)."""
    spent = after.total - before.total
    if spent <= 0:
        return None
    return max(0.0, min(1.0, (after.idle - before.idle) / spent))


class QuietMeter:
    """Sans-IO: feed it CPU readings; it says when a window was quiet enough."""

    def __init__(self, *, idle: float = QUIET_IDLE) -> None:
        self.idle = idle
        self.last_share: float | None = None
        self._previous: CpuTimes | None = None

    def observe(self, reading: CpuTimes | None) -> bool:
        """Whether the window since the previous reading was quiet (True with no readings:
        a machine that cannot be measured is not waited for)."""
        if reading is None:
            return True
        previous, self._previous = self._previous, reading
        if previous is None:
            return False
        self.last_share = idle_share(previous, reading)
        return self.last_share is not None and self.last_share >= self.idle


def quiet_windows(read: Callable[[], CpuTimes | None] = read_cpu_times) -> QuietMeter:
    """A meter primed with a first reading, so the next `observe` judges a whole window."""
    meter = QuietMeter()
    meter.observe(read())
    return meter
