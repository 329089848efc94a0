"""The `fleet` fixture: each behaviour test runs once in-process and once over real Zenoh."""

from __future__ import annotations

from collections.abc import AsyncIterator
from pathlib import Path

import pytest

from tests.support import ProcessGroup
from tests.swarmlink.fleet import Fleet, InProcFleet, ZenohFleet


@pytest.fixture(params=["inproc", pytest.param("zenoh", marks=pytest.mark.slow)])
async def fleet(
    request: pytest.FixtureRequest, procs: ProcessGroup, tmp_path: Path
) -> AsyncIterator[Fleet]:
    harness: Fleet = InProcFleet() if request.param == "inproc" else ZenohFleet(procs, tmp_path)
    try:
        yield harness
    finally:
        await harness.close()
