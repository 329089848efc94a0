"""Fixtures: in-process stubs on free loopback ports and MAVSDK instances, all torn down."""

from __future__ import annotations

from collections.abc import AsyncIterator, Awaitable, Callable
from typing import Any

import pytest

from tests.mavlink_sim.support import Drone, StubFactory, connect, destroy_all, stub_factory


@pytest.fixture
async def start_stub() -> AsyncIterator[StubFactory]:
    """`await start_stub(**StubConfig fields)` -> Stub; every stub is closed at the end."""
    async with stub_factory() as start:
        yield start


@pytest.fixture
async def mavsdk_to() -> AsyncIterator[Callable[..., Awaitable[Drone]]]:
    """`await mavsdk_to(port)` -> Drone connected over UDP; every MAVSDK is destroyed."""
    instances: list[Any] = []

    async def open_(port: int, **kwargs: int) -> Drone:
        return await connect(port, cleanup=instances, **kwargs)

    yield open_
    destroy_all(instances)
