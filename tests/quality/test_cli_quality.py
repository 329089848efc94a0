"""`pvswarm quality check|calibrate`: verdicts, JSON lines, exit codes, read errors."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import cv2
import numpy as np
import pytest

from pvswarm.main import main
from quality.synth import Defects, render
from tests.quality.conftest import REAL_RGB, REAL_THERMAL_RAW


@pytest.fixture(scope="module")
def images(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("captures")
    files = {
        "good_rgb": root / "good.jpg",
        "blurred_rgb": root / "blurred.png",
        "good_thermal": root / "good.tiff",
        "flat_thermal": root / "flat.tiff",
        "corrupt": root / "corrupt.png",
    }
    cv2.imwrite(str(files["good_rgb"]), render("rgb", 800, 600, seed=2)[:, :, ::-1],
                [cv2.IMWRITE_JPEG_QUALITY, 95])
    cv2.imwrite(str(files["blurred_rgb"]),
                render("rgb", 800, 600, seed=2, defects=Defects(motion_px=14))[:, :, ::-1])
    cv2.imwrite(str(files["good_thermal"]), render("thermal", 640, 512, seed=2))
    cv2.imwrite(str(files["flat_thermal"]),
                render("thermal", 640, 512, seed=2, defects=Defects(lens_cap=True)))
    files["corrupt"].write_bytes(b"\x89PNG\r\n\x1a\nnot really")
    return files


def _lines(text: str) -> list[dict[str, object]]:
    return [json.loads(line) for line in text.splitlines() if line.strip()]


def test_all_good_images_exit_0(images: dict[str, Path],
                                capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["quality", "check", str(images["good_rgb"]), str(images["good_thermal"])]) == 0
    out = capsys.readouterr().out
    assert out.count("ok ") == 2
    assert "2 images: 2 accepted, 0 rejected, 0 unreadable" in out


def test_a_rejected_image_exits_1_and_says_why(images: dict[str, Path],
                                               capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["quality", "check", str(images["good_rgb"]), str(images["blurred_rgb"])]) == 1
    out = capsys.readouterr().out
    assert "REJECT" in out
    assert "blur" in out


def test_json_gives_one_object_per_image(images: dict[str, Path],
                                         capsys: pytest.CaptureFixture[str]) -> None:
    paths = [str(images[k]) for k in ("good_rgb", "blurred_rgb", "good_thermal", "flat_thermal")]
    assert main(["quality", "check", "--json", *paths]) == 1
    objects = _lines(capsys.readouterr().out)
    assert [o["path"] for o in objects] == paths
    assert [o["ok"] for o in objects] == [True, False, True, False]
    for o in objects:
        assert set(o) >= {"path", "ok", "scores", "reasons"}
        assert isinstance(o["scores"], dict) and "sharpness" in o["scores"]
    assert any("flat frame" in r for r in objects[3]["reasons"])  # type: ignore[union-attr]


def test_a_corrupt_file_exits_2_and_the_others_are_still_checked(
        images: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    paths = [str(images["corrupt"]), str(images["good_thermal"]), str(images["blurred_rgb"])]
    assert main(["quality", "check", "--json", *paths]) == 2
    captured = capsys.readouterr()
    objects = _lines(captured.out)
    assert [o["path"] for o in objects] == paths
    assert "error" in objects[0] and objects[0]["ok"] is False
    assert objects[1]["ok"] is True and objects[2]["ok"] is False
    assert f"{images['corrupt']}: not a readable JPEG, PNG or TIFF image" in captured.err


def test_usage_errors_exit_2(images: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as no_images:
        main(["quality", "check"])
    assert no_images.value.code == 2
    with pytest.raises(SystemExit) as bad_kind:
        main(["quality", "check", "--kind", "uv", str(images["good_rgb"])])
    assert bad_kind.value.code == 2
    # a colour image forced to thermal is an error for that image
    assert main(["quality", "check", "--kind", "thermal", str(images["good_rgb"])]) == 2
    assert "palette" in capsys.readouterr().err


def test_thresholds_file_is_applied_and_bad_keys_are_named(
        images: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    strict = tmp_path / "strict.toml"
    strict.write_text("[quality.thermal]\nmin_sharpness = 0.99\n")
    assert main(["quality", "check", "--thresholds", str(strict), str(images["good_thermal"])]) == 1
    typo = tmp_path / "typo.toml"
    typo.write_text("[quality.rgb]\nmin_sharpnes = 0.5\n")
    assert main(["quality", "check", "--thresholds", str(typo), str(images["good_rgb"])]) == 2
    assert "quality.rgb.min_sharpnes: unknown threshold" in capsys.readouterr().err


def test_the_real_frames_pass_on_the_command_line(capsys: pytest.CaptureFixture[str]) -> None:
    if not REAL_RGB.is_file():
        pytest.skip("real PV frames not available")
    assert main(["quality", "check", "--json", str(REAL_RGB), *map(str, REAL_THERMAL_RAW)]) == 0
    assert all(o["ok"] for o in _lines(capsys.readouterr().out))


def test_calibrate_prints_precision_recall_and_a_toml_table(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    good, bad = tmp_path / "good", tmp_path / "bad"
    good.mkdir()
    bad.mkdir()
    for i in range(6):
        cv2.imwrite(str(good / f"g{i}.tiff"), render("thermal", 320, 256, seed=10 + i))
        smeared = render("thermal", 320, 256, seed=20 + i, defects=Defects(motion_px=8 + i))
        cv2.imwrite(str(bad / f"b{i}.tiff"), smeared)
    (bad / "broken.tiff").write_bytes(b"II*\x00garbage")
    assert main(["quality", "calibrate", str(good), str(bad)]) == 0
    captured = capsys.readouterr()
    assert "thermal thresholds from 6 good and 6 bad images (1 skipped)" in captured.out
    assert "proposed: precision 1.000  recall 1.000" in captured.out
    table = tomllib.loads(captured.out[captured.out.index("[quality.thermal]"):])
    assert set(table["quality"]["thermal"]) == {
        "min_sharpness", "min_dynamic_range", "max_clipped_high", "max_clipped_low"}
    assert "broken.tiff" in captured.err

    assert main(["quality", "calibrate", "--json", str(good), str(bad)]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["kind"] == "thermal" and result["proposed"]["recall"] == 1.0


def test_calibrate_needs_both_kinds_of_example(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    good, empty = tmp_path / "good", tmp_path / "empty"
    good.mkdir()
    empty.mkdir()
    cv2.imwrite(str(good / "g.tiff"), np.asarray(render("thermal", 320, 256, seed=1)))
    assert main(["quality", "calibrate", str(good), str(empty)]) == 2
    assert "need readable images in both directories" in capsys.readouterr().err
    assert main(["quality", "calibrate", str(good), str(tmp_path / "missing")]) == 2
