"""Cameras from --camera NAME|FILE: presets, TOML files with the model's keys, an agent
config's [camera] table; a wrong file is refused naming the key."""

from __future__ import annotations

from pathlib import Path

import pytest

from survey.camera import PRESETS, CameraModel
from survey.files import FileProblem, read_camera

THERMAL_TOML = """
kind = "thermal"
width_px = 640
height_px = 512
pixel_pitch_um = 12.0
focal_mm = 13
exposure_ms = 8.0
"""


def test_a_preset_name_gives_the_preset() -> None:
    assert read_camera("thermal-640") is PRESETS["thermal-640"]
    assert read_camera("rgb-20mp").width_px == 5472


def test_a_toml_file_with_the_model_keys_gives_that_camera(tmp_path: Path) -> None:
    path = tmp_path / "boson.toml"
    path.write_text(THERMAL_TOML)
    camera = read_camera(str(path))
    assert camera == CameraModel("boson", "thermal", 640, 512, 12.0, 13.0, 8.0)
    assert camera.altitude_for_gsd(0.03) == pytest.approx(32.5)


def test_an_agent_config_camera_table_is_read_as_keys_or_preset(tmp_path: Path) -> None:
    keys = tmp_path / "agent.toml"
    keys.write_text('drone_id = "d1"\n[camera]\nname = "ir"\n' + THERMAL_TOML)
    assert read_camera(str(keys)).name == "ir"
    preset = tmp_path / "preset.toml"
    preset.write_text('[camera]\npreset = "rgb-20mp"\n')
    assert read_camera(str(preset)) is PRESETS["rgb-20mp"]


@pytest.mark.parametrize(("text", "reason"), [
    (THERMAL_TOML.replace("focal_mm = 13", "focal_mm = -13"), "focal_mm: -13 is not a number"),
    (THERMAL_TOML.replace('kind = "thermal"', 'kind = "lidar"'), "kind: 'lidar' is not rgb"),
    (THERMAL_TOML.replace("width_px = 640\n", ""), "width_px: required"),
    (THERMAL_TOML + "zoom = 2\n", "zoom: unknown camera key"),
    ("kind = ", "not valid TOML"),
    ('preset = "thermal-640"\nfocal_mm = 9\n', "focal_mm: a camera given by preset"),
])
def test_a_wrong_camera_file_is_refused_naming_the_key(
        tmp_path: Path, text: str, reason: str) -> None:
    path = tmp_path / "cam.toml"
    path.write_text(text)
    with pytest.raises(FileProblem, match=f"cam.toml: camera {reason}"):
        read_camera(str(path))


def test_an_unknown_name_lists_the_presets_and_a_missing_file_is_named(tmp_path: Path) -> None:
    with pytest.raises(FileProblem, match=r"'flir' is not a preset \(thermal-640, rgb-20mp\)"):
        read_camera("flir")
    with pytest.raises(FileProblem, match=r"nope\.toml: cannot read"):
        read_camera(str(tmp_path / "nope.toml"))
