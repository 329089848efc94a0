"""Reading capture files: formats, bit depths, and clear errors for bad files."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from quality.io import ImageReadError, detect_kind, image_files, read_frame
from quality.synth import render


@pytest.fixture(scope="module")
def colour() -> np.ndarray:
    return np.asarray(render("rgb", 320, 240, seed=1), np.uint8)


@pytest.fixture(scope="module")
def counts() -> np.ndarray:
    return np.asarray(render("thermal", 160, 128, seed=1), np.uint16)


@pytest.mark.parametrize("suffix", [".png", ".tif", ".tiff"])
def test_16_bit_thermal_round_trips_exactly(tmp_path: Path, counts: np.ndarray,
                                            suffix: str) -> None:
    path = tmp_path / f"t{suffix}"
    assert cv2.imwrite(str(path), counts)
    frame = read_frame(path)
    assert frame.kind == "thermal"
    assert frame.pixels.dtype == np.uint16
    assert np.array_equal(frame.pixels, counts)


@pytest.mark.parametrize("suffix", [".jpg", ".png", ".tif"])
def test_colour_files_read_as_rgb(tmp_path: Path, colour: np.ndarray, suffix: str) -> None:
    path = tmp_path / f"c{suffix}"
    assert cv2.imwrite(str(path), colour)
    frame = read_frame(path, "auto")
    assert (frame.kind, frame.pixels.shape, frame.pixels.dtype) == ("rgb", colour.shape, np.uint8)


def test_16_bit_colour_and_alpha_are_reduced_to_8_bit_rgb(tmp_path: Path,
                                                         colour: np.ndarray) -> None:
    deep = np.dstack([colour.astype(np.uint16) * 257, np.full(colour.shape[:2], 65535, np.uint16)])
    path = tmp_path / "deep.png"
    assert cv2.imwrite(str(path), deep)
    frame = read_frame(path, "rgb")
    assert np.array_equal(frame.pixels, colour)


def test_grey_stored_as_colour_is_thermal(tmp_path: Path, counts: np.ndarray) -> None:
    grey = (counts >> 8).astype(np.uint8)
    assert detect_kind(np.dstack([grey, grey, grey])) == "thermal"
    path = tmp_path / "preview.jpg"
    assert cv2.imwrite(str(path), np.dstack([grey, grey, grey]), [cv2.IMWRITE_JPEG_QUALITY, 100])
    assert read_frame(path).pixels.ndim == 2


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"", "empty file"),
        (b"this is not an image at all", "not a readable JPEG, PNG or TIFF"),
        (b"\x89PNG\r\n\x1a\n" + b"\x00" * 64, "not a readable"),
        (b"II*\x00" + b"\x01" * 100, "not a readable"),
    ],
)
def test_corrupt_files_raise_a_clear_error(tmp_path: Path, content: bytes, message: str) -> None:
    path = tmp_path / "bad.tif"
    path.write_bytes(content)
    with pytest.raises(ImageReadError, match=message) as info:
        read_frame(path)
    assert str(path) in str(info.value)


def test_a_truncated_jpeg_is_refused(tmp_path: Path, colour: np.ndarray) -> None:
    ok, data = cv2.imencode(".jpg", colour)
    assert ok
    path = tmp_path / "cut.jpg"
    path.write_bytes(data.tobytes()[: len(data) // 2])
    with pytest.raises(ImageReadError, match="truncated JPEG"):
        read_frame(path)


def test_missing_files_and_directories_are_reported(tmp_path: Path) -> None:
    with pytest.raises(ImageReadError, match="cannot read"):
        read_frame(tmp_path / "nope.png")
    with pytest.raises(ImageReadError, match="not a directory"):
        image_files(tmp_path / "nope")


def test_a_kind_that_does_not_fit_the_file_is_an_error(tmp_path: Path, colour: np.ndarray,
                                                       counts: np.ndarray) -> None:
    cv2.imwrite(str(tmp_path / "c.png"), colour)
    cv2.imwrite(str(tmp_path / "t.png"), counts)
    with pytest.raises(ImageReadError, match="palette"):
        read_frame(tmp_path / "c.png", "thermal")
    with pytest.raises(ImageReadError, match="single-channel"):
        read_frame(tmp_path / "t.png", "rgb")
    float_path = tmp_path / "f.tif"
    cv2.imwrite(str(float_path), counts.astype(np.float32))
    with pytest.raises(ImageReadError, match="float32"):
        read_frame(float_path)


def test_image_files_lists_captures_only_sorted(tmp_path: Path, counts: np.ndarray) -> None:
    for name in ("b.TIFF", "a.png", "c.jpeg"):
        cv2.imwrite(str(tmp_path / name), counts if name != "c.jpeg" else (counts >> 8))
    (tmp_path / "notes.txt").write_text("x")
    (tmp_path / "sub.png").mkdir()
    assert [p.name for p in image_files(tmp_path)] == ["a.png", "b.TIFF", "c.jpeg"]
