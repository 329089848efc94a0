"""Ordered callback execution on the event loop: one lane per peer, one item at a time per lane.

A lane runs its items strictly in submission order. Plain callbacks run
inline; when a callback returns an awaitable, the lane becomes an owned task
that awaits it before running the next callback or item of that lane. So for
one peer, callback n (plain or async) has finished before callback n+1 starts,
while a slow async callback never holds up other peers' lanes.
"""

from __future__ import annotations

import asyncio
import collections
import inspect
from collections.abc import Awaitable, Callable, Sequence
from typing import Any

Callback = Callable[..., Any]
ErrorHook = Callable[[BaseException, Callback], None]
_Item = tuple[Sequence[Callback], tuple[Any, ...]]


class _Lane:
    __slots__ = ("pending", "task")

    def __init__(self) -> None:
        self.pending: collections.deque[_Item] = collections.deque()
        self.task: asyncio.Task[None] | None = None


class Lanes:
    """Runs callbacks per lane in order; exceptions go to `on_error`, never to the caller."""

    def __init__(self, on_error: ErrorHook) -> None:
        self._on_error = on_error
        self._busy: dict[str, _Lane] = {}
        self._closed = False

    def submit(self, lane_id: str, callbacks: Sequence[Callback], args: tuple[Any, ...]) -> None:
        if self._closed or not callbacks:
            return
        lane = self._busy.get(lane_id)
        if lane is not None:
            lane.pending.append((callbacks, args))
            return
        for index, callback in enumerate(callbacks):
            result = self._call(callback, args)
            if result is not None:
                lane = self._busy[lane_id] = _Lane()
                lane.task = asyncio.get_running_loop().create_task(
                    self._drain(lane_id, lane, (result, callback), (callbacks[index + 1:], args)),
                    name=f"swarmlink-lane-{lane_id}",
                )
                return

    @property
    def busy(self) -> bool:
        """Whether some lane has an async callback still running."""
        return bool(self._busy)

    def backlog(self) -> int:
        """Items waiting behind an unfinished async callback, over all lanes."""
        return sum(len(lane.pending) for lane in self._busy.values())

    async def idle(self) -> None:
        """Wait until no lane has an async callback running (test and shutdown helper)."""
        while self._busy:
            tasks = [lane.task for lane in self._busy.values() if lane.task is not None]
            await asyncio.gather(*tasks, return_exceptions=True)

    def halt(self) -> list[asyncio.Task[None]]:
        """Stop taking items, forget what is queued, cancel running lanes; return their tasks."""
        self._closed = True
        tasks = [lane.task for lane in self._busy.values() if lane.task is not None]
        for lane in self._busy.values():
            lane.pending.clear()
        for task in tasks:
            task.cancel()
        return tasks

    async def close(self) -> None:
        """Halt and wait for the cancelled lanes to finish."""
        if not self._closed:
            await asyncio.sleep(0)  # let just-created lanes reach their first await
        tasks = self.halt()
        await asyncio.gather(*tasks, return_exceptions=True)
        self._busy.clear()

    def _call(self, callback: Callback, args: tuple[Any, ...]) -> Awaitable[Any] | None:
        """Call `callback`; return its awaitable when it has one still to finish."""
        try:
            result = callback(*args)
        except Exception as exc:
            self._on_error(exc, callback)
            return None
        if result is not None and inspect.isawaitable(result):
            return result
        return None

    async def _await(self, awaitable: Awaitable[Any], callback: Callback) -> None:
        try:
            await awaitable
        except Exception as exc:
            self._on_error(exc, callback)

    async def _run(self, item: _Item) -> None:
        callbacks, args = item
        for callback in callbacks:
            result = self._call(callback, args)
            if result is not None:
                await self._await(result, callback)

    async def _drain(
        self,
        lane_id: str,
        lane: _Lane,
        first: tuple[Awaitable[Any], Callback],
        rest: _Item,
    ) -> None:
        try:
            await self._await(*first)
            await self._run(rest)
            while lane.pending:
                await self._run(lane.pending.popleft())
        finally:
            if self._busy.get(lane_id) is lane:
                del self._busy[lane_id]
