"""A camera writing its own files to a folder: each trigger takes the file taken at its time
(EXIF with a zone, else the file's time), the file kept as written (a JPEG gains only the
EXIF or XMP it lacks, read back by exiftool); a file fitting no trigger is logged."""

from __future__ import annotations

import asyncio
import os
import shutil
import time
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import cv2
import numpy as np
import pytest
import structlog
from PIL import ExifTags, Image

import quality
from agent.capture.file_match import CameraFile, FileMatcher
from agent.capture.folder_camera import DirectoryCamera, exif_taken_at
from agent.capture.jpeg_segments import SOI, XMP_HEADER, add_segments, app1, leading_segments
from agent.capture.pipeline import CapturePipeline
from agent.capture.sources import CameraError, Shot
from agent.capture.store import CaptureStore
from tests.exiftool import read_tags
from tests.support import REPO_ROOT

REAL_RGB = REPO_ROOT / "data" / "pv-images" / "rgb" / "quadcropper_rgb_000000.jpg"


@pytest.fixture
def executor() -> Iterator[ThreadPoolExecutor]:
    with ThreadPoolExecutor(2) as pool:
        yield pool


def shot(at: float) -> Shot:
    return Shot("B1-R1", 37.44, -5.98, 20.0, at)


def written(folder: Path, name: str, taken_at: float) -> Path:
    path = folder / name
    shutil.copy(REAL_RGB, path)
    os.utime(path, (taken_at, taken_at))
    return path


def test_the_file_nearest_the_trigger_within_the_window_is_its_own() -> None:
    matcher = FileMatcher(2.0, known=["old.jpg"])
    matcher.add_trigger(100.0)
    files = [CameraFile("old.jpg", 100.0), CameraFile("a.jpg", 98.5),
             CameraFile("b.jpg", 100.4), CameraFile("later.jpg", 103.5)]
    assert matcher.offer(files, now=101.0) == []
    assert matcher.claim(100.0) == CameraFile("b.jpg", 100.4)
    matcher.remove_trigger(100.0)
    # a.jpg fits no trigger left (before now and every waiting one, beyond the window)
    assert matcher.offer(files, now=101.0) == [CameraFile("a.jpg", 98.5)]
    assert matcher.claim(100.0) is None  # a.jpg is never used, old.jpg was there before
    matcher.add_trigger(103.0)
    assert matcher.claim(103.0) == CameraFile("later.jpg", 103.5)
    assert matcher.offer(files, now=200.0) == []  # each file is reported once at most


async def test_a_trigger_takes_its_file_by_time_and_a_stray_one_is_logged_not_used(
    executor: ThreadPoolExecutor, tmp_path: Path
) -> None:
    folder = tmp_path / "camera"
    folder.mkdir()
    now = time.time()
    written(folder, "DSC_0001.JPG", now - 60)  # there before: never used
    camera = DirectoryCamera("rgb", folder, executor, timeout_s=10.0, window_s=2.0)
    written(folder, "DSC_0002.JPG", now - 30)  # taken long before the trigger: a stray
    image = Image.open(REAL_RGB)
    small = folder / ".tmp"
    image.resize((320, 240)).save(small, "JPEG", quality=80)

    async def camera_writes() -> None:
        await asyncio.sleep(0.3)
        os.replace(small, folder / "DSC_0003.JPG")

    writer = asyncio.create_task(camera_writes())
    with structlog.testing.capture_logs() as logs:
        exposure = await camera.grab(shot(now))
    await writer
    assert exposure.original == folder / "DSC_0003.JPG"
    assert exposure.pixels.shape == (240, 320, 3)
    strays = [e for e in logs if e["event"] == "camera_file_unmatched"]
    assert [e["file"] for e in strays] == ["DSC_0002.JPG"]
    with pytest.raises(CameraError, match="taken within 2 s of the trigger"):
        await DirectoryCamera("rgb", folder, executor, timeout_s=0.3).grab(shot(now))


def test_exif_time_with_a_zone_is_when_the_file_was_taken(tmp_path: Path) -> None:
    path = tmp_path / "zoned.jpg"
    exif = Image.Exif()
    ifd = exif.get_ifd(ExifTags.IFD.Exif)
    ifd[ExifTags.Base.DateTimeOriginal] = "2026:06:01 12:00:05"
    ifd[ExifTags.Base.SubsecTimeOriginal] = "25"
    ifd[ExifTags.Base.OffsetTimeOriginal] = "+02:00"
    Image.open(REAL_RGB).save(path, "JPEG", exif=exif)
    assert exif_taken_at(path) == pytest.approx(1780308005.25)  # 10:00:05.25 UTC
    assert exif_taken_at(REAL_RGB) is None  # no zone: the file's own time is used


async def test_the_camera_file_is_kept_as_written_gaining_only_the_tags_it_lacks(
    executor: ThreadPoolExecutor, tmp_path: Path
) -> None:
    folder = tmp_path / "camera"
    folder.mkdir()
    camera = DirectoryCamera("rgb", folder, executor, timeout_s=5.0)
    now = time.time()
    written(folder, "IMG_7.jpg", now)  # a JPEG with neither EXIF nor XMP
    tagged = folder / ".tagged"
    exif = Image.Exif()
    exif[ExifTags.Base.Model] = "CamX"
    own_xmp = b"<x:xmpmeta xmlns:x='adobe:ns:meta/'/>"
    Image.open(REAL_RGB).save(tagged, "JPEG", exif=exif, xmp=own_xmp)
    pipeline = CapturePipeline("1", camera, CaptureStore(tmp_path / "captures"),
                               quality.defaults("rgb"), executor)
    bare = await pipeline.capture("m1", shot(now))
    os.replace(tagged, folder / "IMG_8.jpg")
    os.utime(folder / "IMG_8.jpg", (now + 5, now + 5))
    own = await pipeline.capture("m1", shot(now + 5))
    stored, stored_own = (tmp_path / "captures" / "m1" / f"{o.capture_id}.jpg"
                          for o in (bare, own))
    original = REAL_RGB.read_bytes()
    data = stored.read_bytes()
    assert data[leading_segments(data).end:] == original[leading_segments(original).end:]
    assert np.array_equal(cv2.imread(str(stored)), cv2.imread(str(REAL_RGB)))
    assert stored_own.read_bytes() == (folder / "IMG_8.jpg").read_bytes()  # nothing added
    tags = read_tags([stored, stored_own])
    added = tags[stored.name]
    assert added["Composite:GPSLatitude"] == pytest.approx(37.44, abs=1e-6)
    assert added["Composite:GPSLongitude"] == pytest.approx(-5.98, abs=1e-6)
    assert float(added["XMP-drone-dji:GimbalPitchDegree"]) == -90.0
    assert float(added["XMP-drone-dji:RelativeAltitude"]) == 20.0
    assert tags[stored_own.name]["IFD0:Model"] == "CamX"
    assert "Composite:GPSLatitude" not in tags[stored_own.name]  # its EXIF is the camera's


async def test_a_corrupt_file_and_a_missing_folder_are_reported(
    executor: ThreadPoolExecutor, tmp_path: Path
) -> None:
    camera = DirectoryCamera("rgb", tmp_path, executor, timeout_s=5.0)
    (tmp_path / "broken.jpg").write_bytes(b"\xff\xd8 not a jpeg")
    with pytest.raises(CameraError, match=r"broken\.jpg"):
        await camera.grab(shot(time.time()))
    with pytest.raises(CameraError, match="camera folder"):
        DirectoryCamera("rgb", tmp_path / "absent", executor, timeout_s=1.0)


def test_segments_go_after_the_camera_ones_and_bad_jpegs_are_refused() -> None:
    jfif = b"\xff\xe0\x00\x04ab"
    rest = b"\xff\xdb\x00\x03q\xff\xd9"
    data = SOI + jfif + rest
    assert add_segments(data, [b"Exif\x00\x00MM"]) == SOI + jfif + app1(b"Exif\x00\x00MM") + rest
    assert leading_segments(add_segments(data, [XMP_HEADER + b"<x/>"])).has_xmp
    with pytest.raises(ValueError, match="not a JPEG"):
        leading_segments(b"II*\x00")
    with pytest.raises(ValueError, match="runs past the end"):
        leading_segments(SOI + b"\xff\xe1\x40\x00short")
    with pytest.raises(ValueError, match="does not fit"):
        app1(b"x" * 70_000)
