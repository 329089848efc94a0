"""The clock the agent's behaviours read and wait on: the event loop's in the field, a manual
one in tests (`agent.testing.ManualClock`), so a behaviour that waits minutes of flight is
tested in milliseconds.

`monotonic()` measures intervals and deadlines; `time()` (seconds since the epoch) stamps
the facts the drone shares. Every wait with a timeout goes through `sleep`, so a clock
that jumps wakes exactly the waits that are due.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Awaitable
from typing import Any, Protocol


class Clock(Protocol):
    def monotonic(self) -> float: ...

    def time(self) -> float: ...

    async def sleep(self, seconds: float) -> None: ...


class LoopClock:
    """The real clock: the process's monotonic and wall clocks, asyncio's sleep."""

    def monotonic(self) -> float:
        return time.monotonic()

    def time(self) -> float:
        return time.time()

    async def sleep(self, seconds: float) -> None:
        await asyncio.sleep(seconds)


SYSTEM_CLOCK = LoopClock()


async def first_of(*awaitables: Awaitable[Any]) -> None:
    """Run the awaitables until the first one finishes; the others are cancelled and awaited,
    so no task outlives the call (an exception of the first one is raised)."""
    tasks = [asyncio.ensure_future(a) for a in awaitables]
    try:
        done, _ = await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
    finally:
        for task in tasks:
            task.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
    for task in done:
        if not task.cancelled():
            task.result()


async def wait_event(clock: Clock, event: asyncio.Event, timeout_s: float) -> bool:
    """Wait until `event` is set or `timeout_s` passes on `clock`; True if it was set."""
    if not event.is_set():
        await first_of(event.wait(), clock.sleep(max(0.0, timeout_s)))
    return event.is_set()
