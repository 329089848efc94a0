"""The agent's MAVSDK adapter flies the stub autopilot: connect, take off, goto, land, failures."""

from __future__ import annotations

import asyncio
import json
import random
import sys
import time
from collections.abc import AsyncIterator
from pathlib import Path

import pytest

from agent.autopilot import Autopilot, AutopilotError
from agent.clock import first_of
from mavlink_sim.control import send as control_send
from tests.support import ProcessGroup, free_port


@pytest.fixture
async def vehicle(procs: ProcessGroup, tmp_path: Path) -> AsyncIterator[tuple[Autopilot, Path]]:
    port = free_port()
    control = tmp_path / "stub.sock"
    stub = procs.start([
        sys.executable, "-m", "pvswarm", "--log-format", "json", "stub-autopilot",
        "--mavlink-port", str(port), "--local-port", "0", "--speedup", "10",
        "--control", str(control),
    ])
    assert stub.stdout is not None
    json.loads(stub.stdout.readline())  # the stub's ready line
    autopilot = Autopilot(f"udpin://127.0.0.1:{port}", drone_id="1", command_retries=1)
    await autopilot.connect(timeout_s=15)
    await autopilot.wait_healthy(timeout_s=20)
    try:
        yield autopilot, control
    finally:
        await autopilot.close()


async def test_takeoff_goto_and_land_move_the_vehicle(vehicle: tuple[Autopilot, Path]) -> None:
    autopilot, _ = vehicle
    t = autopilot.telemetry
    assert t.connected and t.has_home and t.battery_pct > 90
    await autopilot.arm()
    await autopilot.takeoff(12.0)
    assert await autopilot.wait_for(lambda t: t.in_air and t.rel_alt_m > 11, 30)
    target = (t.lat + 0.0004, t.lon + 0.0003)
    await autopilot.goto(*target, rel_alt_m=12.0)
    assert await autopilot.wait_for(lambda t: t.distance_to(*target) < 1.5, 30)
    await autopilot.land()
    assert await autopilot.wait_for(lambda t: not t.in_air, 60)
    assert abs(t.distance_to(*target)) < 3


async def test_rejected_commands_raise_a_clear_error_after_retries(
    vehicle: tuple[Autopilot, Path],
) -> None:
    autopilot, control = vehicle
    reply = await asyncio.to_thread(control_send, control, {"cmd": "fault", "spec": "reject:3"})
    assert reply.get("ok"), reply
    with pytest.raises(AutopilotError, match="arm"):
        await autopilot.arm()


async def test_a_crashed_vehicle_is_seen_disconnected(vehicle: tuple[Autopilot, Path]) -> None:
    autopilot, control = vehicle
    await asyncio.to_thread(control_send, control, {"cmd": "fault", "spec": "crash"})
    assert await autopilot.wait_for(lambda t: not t.connected, 10)


async def test_no_autopilot_is_a_clear_error() -> None:
    autopilot = Autopilot(f"udpin://127.0.0.1:{free_port()}")
    with pytest.raises(AutopilotError, match="no autopilot answered"):
        await autopilot.connect(timeout_s=1)
    await autopilot.close()


async def test_telemetry_keeps_flowing_while_waiters_are_cancelled(
        vehicle: tuple[Autopilot, Path]) -> None:
    """A pass flight waits on telemetry inside `first_of`, which cancels the wait when a
    frame is scored first; on a busy loop, thousands of such cancellations must never stop
    the vehicle's streams (they once froze every stream of a drone in mid-pass)."""
    autopilot, _ = vehicle
    rng = random.Random(3)

    async def impatient() -> None:
        while True:
            await first_of(autopilot.wait_for(lambda _t: False, rng.uniform(0.0, 0.003)),
                           asyncio.sleep(rng.uniform(0.0, 0.002)))

    async with asyncio.timeout(15):  # a frozen stream (or a stuck waiter) fails, not hangs
        waiters = [asyncio.ensure_future(impatient()) for _ in range(8)]
        try:
            for _ in range(12):
                await asyncio.sleep(0.25)
                time.sleep(0.01)  # noqa: ASYNC251 - the loop is busy elsewhere for a moment
        finally:
            for task in waiters:
                task.cancel()
            await asyncio.gather(*waiters, return_exceptions=True)
        mark = autopilot.telemetry.updated_at
        assert await autopilot.wait_for(lambda t: t.updated_at > mark, 2.0), "telemetry stopped"
