"""A MAVLink camera: each shot is one capture command and its pose the camera's own
CAMERA_IMAGE_CAPTURED (sans-IO pairing, a fake link's failures, then real MAVSDK against
the stub's camera and gimbal)."""

from __future__ import annotations

import asyncio
import math
from collections.abc import AsyncIterator, Callable

import numpy as np
import pytest

from agent.autopilot import Autopilot
from agent.capture.mavlink_camera import (
    CameraReport,
    MavlinkCamera,
    ReportMatcher,
    shot_from_report,
)
from agent.capture.sources import CameraError, Exposure, Shot
from agent.payload import MavsdkPayload
from mavlink_sim import geo
from survey.camera import camera_preset
from tests.mavlink_sim.support import stub_factory
from tests.survey.test_attitude import quaternion

NADIR_97 = quaternion(97.0, -90.0)


def report(index: int, compid: int = 100, ok: bool = True) -> CameraReport:
    return CameraReport(compid, index, ok, 1.8e9 + index, 37.44, -5.98, 70.0, 20.0, NADIR_97)


def test_the_camera_answers_triggers_in_order_and_the_autopilot_copy_is_ignored() -> None:
    matcher = ReportMatcher(late_s=10.0)
    a, b, c = matcher.trigger(), matcher.trigger(), matcher.trigger()
    assert matcher.report(report(0, compid=1), now=0.0) is None  # PX4's own copy
    assert matcher.report(report(0), now=0.0) == a
    assert matcher.report(report(0), now=0.0) is None  # the same image asked for again
    matcher.give_up(b, now=1.0)
    assert matcher.report(report(1), now=5.0) == b  # late, but still b's: not c's
    assert matcher.report(report(2), now=5.0) == c
    d, e = matcher.trigger(), matcher.trigger()
    matcher.give_up(d, now=6.0)
    matcher.cancel(e)
    assert matcher.report(report(3), now=20.0) is None  # d given up too long ago, e unsent


def test_the_frame_pose_is_the_report_and_the_flight_attitude_the_telemetry() -> None:
    telemetry_shot = Shot("P1", 37.0, -5.0, 19.0, 1.7e9, 69.0, 96.0, 1.0, -0.5, shot=4)
    posed = shot_from_report(telemetry_shot, report(7))
    assert (posed.lat, posed.lon, posed.rel_alt_m, posed.abs_alt_m) == (37.44, -5.98, 20.0, 70.0)
    assert posed.at == 1.8e9 + 7 and posed.pose_source == "camera"
    assert posed.gimbal_pitch_deg == pytest.approx(-90.0)
    assert posed.gimbal_yaw_deg == pytest.approx(97.0) and posed.gimbal_roll_deg == 0.0
    assert (posed.yaw_deg, posed.pitch_deg, posed.roll_deg, posed.shot) == (96.0, 1.0, -0.5, 4)
    unknown = CameraReport(100, 8, True, 0.0, math.nan, math.nan, math.nan, math.nan,
                           (0.0, 0.0, 0.0, 0.0))
    kept = shot_from_report(telemetry_shot, unknown)  # what the camera does not know stays
    assert (kept.lat, kept.rel_alt_m, kept.at, kept.gimbal_pitch_deg) == (37.0, 19.0, 1.7e9, -90.0)
    absurd = CameraReport(100, 9, True, math.inf, 91.0, -5.98, 1e9, -1e9, NADIR_97)
    kept = shot_from_report(telemetry_shot, absurd)
    assert (kept.lat, kept.lon, kept.rel_alt_m, kept.abs_alt_m, kept.at) == (
        37.0, -5.0, 19.0, 69.0, 1.7e9)


class FakeLink:
    """Answers each capture command with `answers` (a report, or None for silence)."""

    def __init__(self, answers: list[CameraReport | None]) -> None:
        self.answers = answers
        self.listeners: list[Callable[[CameraReport], None]] = []

    def on_capture(self, listener: Callable[[CameraReport], None]) -> None:
        self.listeners.append(listener)

    async def take_photo(self, component_id: int) -> None:
        answer = self.answers.pop(0)
        if isinstance(answer, CameraReport):
            loop = asyncio.get_running_loop()
            for listener in self.listeners:
                loop.call_soon(listener, answer)


class Images:
    kind = "rgb"

    def __init__(self) -> None:
        self.shots: list[Shot] = []

    async def grab(self, shot: Shot) -> Exposure:
        self.shots.append(shot)
        return Exposure(np.zeros((4, 4, 3), np.uint8), shot)

    async def close(self) -> None:
        return None


async def test_silence_and_a_failed_exposure_are_camera_errors_and_do_not_shift_the_pairing(
) -> None:
    late = report(0)
    link = FakeLink([None, report(1, ok=False), report(2)])
    images = Images()
    camera = MavlinkCamera(link, images, timeout_s=0.2)
    with pytest.raises(CameraError, match="no CAMERA_IMAGE_CAPTURED"):
        await camera.grab(Shot("P1", 0.0, 0.0, 20.0, 1.0))
    for listener in link.listeners:
        listener(late)  # the first trigger's report, late: not the next one's
    with pytest.raises(CameraError, match="image 1 failed"):
        await camera.grab(Shot("P1", 0.0, 0.0, 20.0, 2.0))
    exposure = await camera.grab(Shot("P1", 0.0, 0.0, 20.0, 3.0))
    assert exposure.shot.at == late.at + 2 and images.shots == [exposure.shot]


# --- real MAVSDK, the stub's camera and gimbal ---------------------------------------------


@pytest.fixture
async def payload() -> AsyncIterator[tuple[Autopilot, MavsdkPayload]]:
    async with stub_factory() as start:
        stub = await start(camera=camera_preset("thermal-640"), speedup=20.0)
        autopilot = Autopilot(f"udpin://127.0.0.1:{stub.port}", drone_id="1")
        payload = MavsdkPayload(autopilot, drone_id="1")
        try:
            await autopilot.connect(timeout_s=15)
            await autopilot.wait_healthy(timeout_s=20)
            await payload.start()
            yield autopilot, payload
        finally:
            await payload.close()
            await autopilot.close()


async def test_shots_carry_the_camera_pose_of_each_exposure_with_the_gimbal_held_at_nadir(
    payload: tuple[Autopilot, MavsdkPayload],
) -> None:
    autopilot, link = payload
    assert not await link.hold_gimbal(45.0)  # beyond the gimbal's +30 deg: refused
    assert await link.hold_gimbal(-90.0)
    t = autopilot.telemetry
    assert t.gimbal_pitch_deg == pytest.approx(-90.0, abs=1.0)
    await autopilot.arm()
    await autopilot.takeoff(12.0)
    assert await autopilot.wait_for(lambda t: t.rel_alt_m > 11.5, 20)
    lat, lon = geo.offset(t.home_lat, t.home_lon, 20.0, 5.0)
    await autopilot.goto(lat, lon, 12.0, heading_deg=97.0)
    assert await autopilot.wait_for(lambda t: abs(t.heading_deg - 97.0) < 0.5, 20)
    images = Images()
    camera = MavlinkCamera(link, images, timeout_s=10.0, drone_id="1")
    shots = []
    for k in range(3):
        shot = Shot.of("P1", t, 0.0, shot=k)
        exposure = await camera.grab(shot)
        shots.append((shot, exposure.shot))
        await asyncio.sleep(0.05)  # the camera's 0.5 s between exposures, at 20x
    for at_trigger, posed in shots:
        assert posed.pose_source == "camera" and posed.at > 1e9
        assert geo.distance_m(posed.lat, posed.lon, at_trigger.lat, at_trigger.lon) < 3.0
        assert posed.rel_alt_m == pytest.approx(12.0, abs=0.5)
        assert posed.gimbal_pitch_deg == pytest.approx(-90.0, abs=1.0)
        assert posed.gimbal_yaw_deg == pytest.approx(97.0, abs=1.0)
        assert posed.yaw_deg == at_trigger.yaw_deg  # the flight's yaw: the telemetry's
    assert [s.shot for _, s in shots] == [0, 1, 2] and images.shots == [s for _, s in shots]


async def test_without_a_gimbal_the_captures_record_the_configured_pitch(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr("agent.payload.GIMBAL_FOUND_S", 1.0)
    async with stub_factory() as start:
        stub = await start(gimbal=False, speedup=20.0)
        autopilot = Autopilot(f"udpin://127.0.0.1:{stub.port}", drone_id="1")
        link = MavsdkPayload(autopilot, drone_id="1")
        try:
            await autopilot.connect(timeout_s=15)
            await autopilot.wait_healthy(timeout_s=20)
            await link.start()
            assert not await link.hold_gimbal(-80.0)
            shot = Shot.of("P1", autopilot.telemetry, 0.0, gimbal_pitch_deg=-80.0)
            assert shot.gimbal_pitch_deg == -80.0 and math.isnan(shot.gimbal_yaw_deg)
        finally:
            await link.close()
            await autopilot.close()
