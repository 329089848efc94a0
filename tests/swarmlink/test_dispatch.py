"""Per-peer callback lanes: order within a peer, independence across peers, error isolation."""

from __future__ import annotations

import asyncio

from swarmlink.dispatch import Callback, Lanes


def lanes(errors: list[BaseException] | None = None) -> Lanes:
    sink = errors if errors is not None else []
    return Lanes(lambda exc, _cb: sink.append(exc))


async def test_an_async_callback_finishes_before_the_next_item_of_its_lane() -> None:
    log: list[str] = []

    async def slow(tag: str) -> None:
        log.append(f"begin {tag}")
        await asyncio.sleep(0.01)
        log.append(f"end {tag}")

    def fast(tag: str) -> None:
        log.append(f"fast {tag}")

    lane = lanes()
    lane.submit("a", [slow, fast], ("1",))
    lane.submit("a", [fast], ("2",))
    assert log == []  # the coroutine only starts in its lane task
    await lane.idle()
    assert log == ["begin 1", "end 1", "fast 1", "fast 2"]


async def test_a_slow_lane_does_not_hold_up_other_lanes() -> None:
    log: list[str] = []
    gate = asyncio.Event()

    async def blocked(tag: str) -> None:
        await gate.wait()
        log.append(tag)

    lane = lanes()
    lane.submit("a", [blocked], ("a1",))
    lane.submit("a", [log.append], ("a2",))
    lane.submit("b", [log.append], ("b1",))
    assert log == ["b1"]
    gate.set()
    await lane.idle()
    assert log == ["b1", "a1", "a2"]


async def test_exceptions_are_reported_and_the_lane_goes_on() -> None:
    errors: list[BaseException] = []
    log: list[str] = []

    def broken(_tag: str) -> None:
        raise RuntimeError("boom")

    async def broken_async(_tag: str) -> None:
        await asyncio.sleep(0)
        raise ValueError("late boom")

    callbacks: list[Callback] = [broken, broken_async, log.append]
    lane = lanes(errors)
    lane.submit("a", callbacks, ("x",))
    lane.submit("a", [log.append], ("y",))
    await lane.idle()
    assert log == ["x", "y"]
    assert [type(e) for e in errors] == [RuntimeError, ValueError]


async def test_close_cancels_running_callbacks_and_drops_queued_ones() -> None:
    started = asyncio.Event()
    cancelled: list[bool] = []

    async def forever(_tag: str) -> None:
        started.set()
        try:
            await asyncio.sleep(3600)
        except asyncio.CancelledError:
            cancelled.append(True)
            raise

    log: list[str] = []
    lane = lanes()
    lane.submit("a", [forever], ("x",))
    lane.submit("a", [log.append], ("never",))
    await started.wait()
    await lane.close()
    lane.submit("b", [log.append], ("after close",))
    assert cancelled == [True] and log == [] and not lane.busy
