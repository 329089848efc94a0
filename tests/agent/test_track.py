"""The flown track records each touchdown, so a track tells where every flight took off and
where it landed (the simulation's landing offsets from each drone's own site come from it)."""

from __future__ import annotations

import asyncio
import contextlib
from pathlib import Path
from typing import cast

from agent.track import TrackRecorder, read_flights, read_track
from agent.vehicle import Telemetry, Vehicle
from tests.support import eventually

ROW_WAIT_S = 10.0
PAD_A, PAD_B = (37.0, -6.0), (37.0, -5.998)


class Standing:
    """A vehicle whose telemetry the test sets."""

    def __init__(self) -> None:
        self.telemetry = Telemetry(connected=True)

    def at(self, where: tuple[float, float], in_air: bool) -> None:
        self.telemetry.lat, self.telemetry.lon = where
        self.telemetry.rel_alt_m = 10.0 if in_air else 0.0
        self.telemetry.in_air = in_air


async def rows_reach(path: Path, count: int) -> None:
    """Until the track file holds `count` rows besides its header."""
    def written() -> bool:
        return path.exists() and len(path.read_text().splitlines()) - 1 >= count

    assert await eventually(written, ROW_WAIT_S), f"no row {count} in {path}"


async def test_each_flight_is_its_take_off_and_its_landing(tmp_path: Path) -> None:
    vehicle = Standing()
    recorder = TrackRecorder(tmp_path, cast(Vehicle, vehicle), time_scale=100.0)
    task = asyncio.create_task(recorder.run())
    try:
        vehicle.at(PAD_A, in_air=True)  # climbing over pad A
        await rows_reach(recorder.path, 1)
        vehicle.at((37.0005, -6.0), in_air=True)
        await rows_reach(recorder.path, 2)
        vehicle.at((37.00001, -6.0), in_air=False)  # down beside pad A
        await rows_reach(recorder.path, 3)
        vehicle.at(PAD_B, in_air=True)  # carried to pad B, then flown from there
        await rows_reach(recorder.path, 4)
        vehicle.at((37.0005, -5.998), in_air=True)
        await rows_reach(recorder.path, 5)
    finally:
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task
    flights = read_flights(recorder.path)
    assert flights == [(PAD_A, (37.00001, -6.0)), (PAD_B, None)]  # the second not landed yet
    assert len(read_track(recorder.path)) == 5
    assert read_flights(tmp_path / "absent.csv") == []
