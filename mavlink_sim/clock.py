"""The stub's clocks: link time (monotonic wall seconds since start) and simulated time.

Simulated time runs `speedup` times faster than link time; both start at zero when the
stub starts, so boot timestamps in MAVLink stay small as on a freshly booted PX4.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from mavlink_sim.telemetry import Now


class SimClock:
    def __init__(
        self,
        speedup: float = 1.0,
        monotonic: Callable[[], float] = time.monotonic,
        unix: Callable[[], float] = time.time,
    ) -> None:
        if not speedup > 0:
            raise ValueError(f"speedup must be > 0, got {speedup!r}")
        self.speedup = speedup
        self._monotonic = monotonic
        self._unix = unix
        self._start = monotonic()

    def now(self) -> Now:
        link = self._monotonic() - self._start
        return Now(sim=link * self.speedup, link=link, unix=self._unix())
