"""Hostile image files: refused from their header before decoding, damaged data refused with
the decoder's own words, nothing printed by the codecs, a batch that goes on, bounded memory."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

import quality
from quality.headers import read_header
from quality.io import MAX_PIXELS, ImageReadError, decode_frame, read_frame
from tests.quality.hostile_images import (
    damaged_jpegs,
    jpeg_claiming,
    png_claiming,
    seed_images,
    tiff_claiming,
)
from tests.support import REPO_ROOT

FUZZ_INPUTS = 5000
PEAK_RSS_MIB = 500


@pytest.mark.parametrize(("name", "data", "announced"), [
    ("bomb.png", png_claiming(65535, 65535), "65535×65535"),
    ("bomb.tif", tiff_claiming(65535, 65535), "65535×65535"),
    ("bomb.jpg", jpeg_claiming(65535, 65535), "65535×65535"),
    ("claims-30000.jpg", jpeg_claiming(30000, 30000), "30000×30000"),
    ("big.png", png_claiming(20000, 20000, rows=64), "20000×20000"),
    ("just-over.png", png_claiming(10000, MAX_PIXELS // 10000 + 1, colour=0), "10000×5001"),
])
def test_a_header_announcing_too_many_pixels_is_refused_before_decoding(
    tmp_path: Path, capfd: pytest.CaptureFixture[str], name: str, data: bytes, announced: str,
) -> None:
    path = tmp_path / name
    path.write_bytes(data)
    assert len(data) < 64 * 1024
    with pytest.raises(ImageReadError, match=f"header announces {announced} pixels"):
        read_frame(path)
    assert capfd.readouterr().err == ""


def test_a_header_within_the_pixels_but_over_the_bytes_is_refused() -> None:
    sixteen_bit_rgba = tiff_claiming(6000, 6000, samples=4, bits=16)  # 36 MP, 275 MiB
    with pytest.raises(ImageReadError, match=r"MiB decoded, over 160 MiB"):
        decode_frame(sixteen_bit_rgba)


def test_headers_are_read_for_every_format() -> None:
    seeds = seed_images()
    for name in ("rgb.jpg", "rgb.png", "rgb.tif"):
        header = read_header(seeds[name])
        assert (header.width, header.height, header.channels) == (64, 48, 3), name
    counts = read_header(seeds["counts.png"])
    assert (counts.channels, counts.bytes_per_sample) == (1, 2)


def _jpeg_with_garbage_before_its_end() -> bytes:
    data = seed_images()["rgb.jpg"]
    return data[:-2] + bytes(range(1, 100)) + data[-2:]


def _jpeg_cut_inside_its_scan() -> bytes:
    data = seed_images()["rgb.jpg"]
    scan = data.index(b"\xff\xda")
    return data[: scan + (len(data) - scan) // 2] + b"\xff\xd9"


@pytest.mark.parametrize(("make", "said"), [
    (_jpeg_with_garbage_before_its_end, r"Corrupt JPEG data: \d+ extraneous bytes"),
    (_jpeg_cut_inside_its_scan, "Corrupt JPEG data: premature end of data segment"),
])
def test_damaged_entropy_data_is_refused_in_the_decoders_words_and_not_printed(
    capfd: pytest.CaptureFixture[str], make: object, said: str,
) -> None:
    with pytest.raises(ImageReadError, match=f"damaged image data \\(decoder: {said}"):
        decode_frame(make())  # type: ignore[operator]
    assert capfd.readouterr().err == ""


def test_bit_flipped_jpegs_the_decoder_reports_are_all_refused(
    capfd: pytest.CaptureFixture[str],
) -> None:
    """Flipped bits the decoder notices refuse the file; those it decodes without a word
    (mostly damage to a block or two) cannot be told from a good file by any decoder."""
    refused = [str(exc) for exc in map(_refusal, damaged_jpegs(40, seed=12)) if exc]
    assert capfd.readouterr().err == ""  # no libjpeg line leaked
    assert refused and all("damaged image data (decoder: Corrupt JPEG data" in r
                           for r in refused)


def _refusal(data: bytes) -> ImageReadError | None:
    try:
        decode_frame(data, "auto", "flipped.jpg")
    except ImageReadError as exc:
        return exc
    return None


def test_a_check_batch_goes_on_past_every_bad_file(
    tmp_path: Path, capfd: pytest.CaptureFixture[str],
) -> None:
    from pvswarm.main import main

    files = {"bomb.png": png_claiming(65535, 65535), "good.jpg": seed_images()["rgb.jpg"],
             "flipped.jpg": _jpeg_with_garbage_before_its_end(),
             "cut.tif": seed_images()["counts.tif"][:100], "good.tif": seed_images()["counts.tif"]}
    paths = []
    for name, data in files.items():
        paths.append(str(tmp_path / name))
        Path(paths[-1]).write_bytes(data)
    assert main(["quality", "check", "--json", *paths]) == 2
    out, err = capfd.readouterr()
    verdicts = [json.loads(line) for line in out.splitlines()]
    assert [v["path"] for v in verdicts] == paths
    assert ["error" in v for v in verdicts] == [True, False, True, True, False]
    assert verdicts[1]["scores"] and verdicts[4]["scores"]  # the good ones were judged
    assert "Corrupt JPEG data" in verdicts[2]["error"]
    assert all(line.startswith("pvswarm quality check: ") for line in err.splitlines())


def test_every_seed_image_decodes_and_scores() -> None:
    for name, data in seed_images().items():
        frame = decode_frame(data, "auto", name)
        assert frame.warnings == ()
        quality.assess(frame.pixels, frame.kind)


@pytest.mark.slow
def test_thousands_of_mutated_images_never_crash_and_stay_in_bounded_memory(
    tmp_path: Path,
) -> None:
    """The fuzz run is its own process, so its peak RSS is the image checker's alone."""
    proc = subprocess.run(
        [sys.executable, "-m", "tests.quality.fuzz_images", "--count", str(FUZZ_INPUTS),
         "--seed", "7", "--keep", str(tmp_path / "crashes")],
        cwd=REPO_ROOT, capture_output=True, timeout=300, check=True,
    )
    result = json.loads(proc.stdout)
    assert result["crashed"] == 0, result["crashes"]
    assert result["scored"] + result["refused"] == FUZZ_INPUTS
    assert result["scored"] > 100 and result["refused"] > 100  # both paths were exercised
    assert result["peak_rss_mib"] < PEAK_RSS_MIB
    assert proc.stderr == b""  # the codecs printed nothing
