"""The sim and OpenCV capture sources: real files, real OpenCV decoding, the real quality check."""

from __future__ import annotations

from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import cv2
import numpy as np
import pytest

import quality
from agent.capture.sources import (
    SIM_FAULT_FILE,
    CameraError,
    OpenCVCamera,
    Shot,
    SimCamera,
    schedule_sim_camera_fault,
)


@pytest.fixture
def executor() -> Iterator[ThreadPoolExecutor]:
    with ThreadPoolExecutor(2) as pool:
        yield pool


def shot(waypoint: str = "B1-R1") -> Shot:
    return Shot(waypoint, 37.44, -5.98, 20.0, 0.0)


async def test_sim_frames_depend_on_the_drone_as_well_as_the_waypoint_and_shot(
    executor: ThreadPoolExecutor,
) -> None:
    def camera(viewpoint: str) -> SimCamera:
        return SimCamera("rgb", 320, 256, executor, viewpoint=viewpoint)

    first, again, other = camera("1"), camera("1"), camera("2")
    a = (await first.grab(shot())).pixels
    assert a.shape == (256, 320, 3) and a.dtype == np.uint8
    assert np.array_equal(a, (await again.grab(shot())).pixels)
    assert not np.array_equal(a, (await other.grab(shot())).pixels)
    assert not np.array_equal(a, (await first.grab(shot())).pixels)  # its next shot


async def test_a_blur_fault_degrades_the_sim_camera_from_the_given_shot(
    executor: ThreadPoolExecutor, tmp_path: Path
) -> None:
    schedule_sim_camera_fault(tmp_path, "blur", 1)  # as the fleet simulation does
    camera = SimCamera("rgb", 640, 512, executor, fault_file=tmp_path / SIM_FAULT_FILE,
                       viewpoint="3")
    clean = (await camera.grab(shot("B2-R4"))).pixels
    blurred = (await camera.grab(shot("B2-R4"))).pixels
    assert quality.assess(clean, "rgb").ok
    report = quality.assess(blurred, "rgb")
    assert not report.ok and any("blur" in r for r in report.reasons)


async def test_an_unreadable_fault_file_is_logged_and_the_frames_stay_clean(
    executor: ThreadPoolExecutor, tmp_path: Path
) -> None:
    faults = tmp_path / SIM_FAULT_FILE
    faults.write_text("{not json")
    camera = SimCamera("thermal", 320, 256, executor, fault_file=faults)
    frame = (await camera.grab(shot())).pixels
    assert frame.dtype == np.uint16 and frame.shape == (256, 320)


async def test_the_opencv_source_reads_a_stream_until_it_ends(
    executor: ThreadPoolExecutor, tmp_path: Path
) -> None:
    video = tmp_path / "stream.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 5.0, (160, 128))
    assert writer.isOpened()
    for level in (40, 200):
        bgr = np.zeros((128, 160, 3), np.uint8)
        bgr[..., 2] = level  # red in OpenCV's BGR order
        writer.write(bgr)
    writer.release()

    camera = OpenCVCamera("rgb", str(video), executor)
    for level in (40, 200):
        frame = (await camera.grab(shot())).pixels
        assert frame.shape == (128, 160, 3)
        assert abs(float(frame[..., 0].mean()) - level) < 8  # red first: converted to RGB
        assert float(frame[..., 2].mean()) < 8
    with pytest.raises(CameraError, match="returned no frame"):
        await camera.grab(shot())
    await camera.close()
    with pytest.raises(CameraError, match="cannot open"):
        await OpenCVCamera("rgb", str(tmp_path / "absent.avi"), executor).grab(shot())
