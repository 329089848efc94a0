"""Agent configuration: a valid file loads; every mistake is named by its key."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from agent.config import ConfigError, load_config

MINIMAL = """
drone_id = "1"
fleet_id = "plant-a"
fleet_secret_file = "fleet.key"
data_dir = "data"
"""


def write(tmp_path: Path, text: str, secret: bytes = b"s" * 32, mode: int = 0o600) -> Path:
    (tmp_path / "fleet.key").write_bytes(secret)
    os.chmod(tmp_path / "fleet.key", mode)
    path = tmp_path / "agent.toml"
    path.write_text(text)
    return path


def test_minimal_config_loads_with_defaults_and_resolved_paths(tmp_path: Path) -> None:
    cfg = load_config(write(tmp_path, MINIMAL))
    assert cfg.drone_id == "1" and cfg.flight.altitude_m == 20.0
    assert cfg.data_dir == str(tmp_path / "data")
    assert cfg.read_fleet_secret() == b"s" * 32


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        ('[flight]\naltitude_m = "high"', "flight.altitude_m"),
        ("[flight]\naltitude_m = 500.0", "flight.altitude_m"),
        ("[flight]\naltitud_m = 20.0", "altitud_m"),
        ('[autopilot]\nurl = "http://x"', "autopilot.url"),
        ('[swarmlink]\nlisten = ["127.0.0.1:7447"]', "swarmlink.listen"),
        ('[camera]\nsource = "dir"', "camera.path"),
        ('[camera]\nsource = "usb"', "camera.source"),
        ("[quality.infrared]\nx = 1", "quality"),
        ('[mission]\npartition_policy = "yolo"', "mission.partition_policy"),
        ('[auction]\nplugin = "cbba"', "auction.plugin"),
        ('[auction]\nobjective = "fastest"', "auction.objective"),
        ("[auction]\nround_timeout_s = 0.0", "auction.round_timeout_s"),
        ("[auction]\nround_timeout_per_member_s = -1.0", "auction.round_timeout_per_member_s"),
        ("[auction]\nround_timeout_s = 30.0\nauction_timeout_s = 20.0",
         "auction.auction_timeout_s"),
        ('[camera]\npreset = "thermal-9000"', "camera.preset"),
        ('[camera]\npreset = "thermal-640"\nfocal_mm = 13.0', "camera.focal_mm"),
        ("[camera]\nfocal_mm = 13.0\npixel_pitch_um = 12.0", "camera.width_px"),
        ("[camera]\nwidth_px = 8\nheight_px = 512\npixel_pitch_um = 12.0\nfocal_mm = 13.0\n"
         "exposure_ms = 8.0", "camera.width_px"),
        ("[camera]\ngimbal_pitch_deg = 45.0", "camera.gimbal_pitch_deg"),
    ],
)
def test_mistakes_are_named_by_key(tmp_path: Path, extra: str, message: str) -> None:
    with pytest.raises(ConfigError, match=message.replace(".", r"\.")):
        load_config(write(tmp_path, MINIMAL + extra))


def test_the_auction_timeouts_reach_the_auction_core(tmp_path: Path) -> None:
    cfg = load_config(write(tmp_path, MINIMAL + "[auction]\nround_timeout_s = 8.0\n"
                            "round_timeout_per_member_s = 0.5\nabsent_grace_s = 4.0\n"))
    core = cfg.auction.core_config()
    assert (core.round_timeout_s, core.round_timeout_per_member_s, core.absent_grace_s,
            core.auction_timeout_s) == (8.0, 0.5, 4.0, 120.0)


def test_missing_required_key_is_named(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="drone_id"):
        load_config(write(tmp_path, MINIMAL.replace('drone_id = "1"', "")))


def test_not_toml_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(write(tmp_path, "drone_id = ["))


@pytest.mark.parametrize(
    ("secret", "mode", "message"),
    [(b"short", 0o600, ">= 16"), (b"s" * 32, 0o644, "readable by everyone")],
)
def test_weak_or_exposed_fleet_secret_is_refused(
    tmp_path: Path, secret: bytes, mode: int, message: str
) -> None:
    cfg = load_config(write(tmp_path, MINIMAL, secret=secret, mode=mode))
    with pytest.raises(ConfigError, match=message):
        cfg.read_fleet_secret()


def test_data_dir_defaults_to_systemd_state_directory(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
) -> None:
    text = MINIMAL.replace('data_dir = "data"\n', "")
    monkeypatch.delenv("STATE_DIRECTORY", raising=False)
    with pytest.raises(ConfigError, match="data_dir"):
        load_config(write(tmp_path, text))
    monkeypatch.setenv("STATE_DIRECTORY", "/var/lib/pvswarm")
    assert load_config(write(tmp_path, text)).data_dir == "/var/lib/pvswarm"


@pytest.mark.parametrize("kind", ["rgb", "thermal"])
def test_quality_thresholds_of_either_kind_are_checked_whatever_the_camera(
    tmp_path: Path, kind: str
) -> None:
    with pytest.raises(ConfigError, match=rf"quality\.{kind}\.min_sharpnes"):
        load_config(write(tmp_path, MINIMAL + f"[quality.{kind}]\nmin_sharpnes = 0.5\n"))


# ---- hostile and broken files: one line naming the file and the key, exit 78 -------------

LINE_MAX = 600  # the path plus one bounded message


def refused(path: Path, *, operator: bool = False) -> str:
    from agent.config import load_operator_config

    with pytest.raises(ConfigError) as caught:
        if operator:
            load_operator_config(path).swarmlink_config()
        else:
            load_config(path)
    message = str(caught.value)
    assert str(path) in message and "\n" not in message and len(message) < LINE_MAX
    return message


@pytest.mark.parametrize(("text", "expected"), [
    ("drone_id = 'é'".encode("latin-1"), "line 1: not UTF-8 text"),
    ("x = " + "[" * 500 + "]" * 500, "nested more than 8 levels deep"),
    ("x = " + "{a = " * 500 + "1" + "}" * 500, "nested more than 8 levels deep"),
    (MINIMAL + "[autopilot]\ncommand_retries = " + "9" * 5000, "a number of more than 40"),
    (MINIMAL.replace('"fleet.key"', '"\\u0000"'), "fleet_secret_file: '\\x00' holds a NUL"),
    (MINIMAL + "[autopilot]\nconnect_timeout_s = inf", "autopilot.connect_timeout_s: not a finite"),
    (MINIMAL + "[flight]\naltitude_m = nan", "flight.altitude_m: not a finite number"),
    (MINIMAL + '[camera]\nsource = "dir"\npath = "no-such-folder"', "camera.path: '/"),
    (MINIMAL + "[mission]\nmax_attempts = 3\n" + "x" * 100 + " = 1", "unknown field"),
    ("#" * (2**20 + 1), "over the limit of 1048576"),
])
def test_each_broken_config_is_one_line_naming_file_and_key(
    tmp_path: Path, text: str | bytes, expected: str
) -> None:
    path = write(tmp_path, "")
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    assert expected in refused(path)


def test_data_dir_naming_a_file_or_under_one_is_refused(tmp_path: Path) -> None:
    (tmp_path / "plain").write_text("not a folder")
    for data_dir in ("plain", "plain/below"):
        path = write(tmp_path, MINIMAL.replace('data_dir = "data"', f'data_dir = "{data_dir}"'))
        assert "data_dir: " in refused(path) and "is a file, not a folder" in refused(path)


def test_a_secret_that_is_no_small_regular_file_is_refused(tmp_path: Path) -> None:
    cfg = load_config(write(tmp_path, MINIMAL.replace('"fleet.key"', '"/dev/zero"')))
    with pytest.raises(ConfigError, match="fleet_secret_file: /dev/zero: not a regular file"):
        cfg.read_fleet_secret()


@pytest.mark.parametrize(("text", "expected"), [
    (b"fleet_id = '\xff'", "not UTF-8 text"),
    ("fleet_id = " + "[" * 500, "nested more than 8 levels deep"),
    ('fleet_id = "f"\nfleet_secret_file = "\\u0000"', "holds a NUL byte"),
    ('fleet_id = "f"\nfleet_secret_file = "s"\n[swarmlink]\nstaleness_s = -inf', "not a finite"),
])
def test_operator_configs_are_refused_the_same_way(
    tmp_path: Path, text: str | bytes, expected: str
) -> None:
    path = tmp_path / "operator.toml"
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    assert expected in refused(path, operator=True)


def test_the_agent_and_mission_commands_exit_78_on_a_broken_config(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch,
) -> None:
    import faulthandler

    from pvswarm.main import main

    monkeypatch.setattr(faulthandler, "enable", lambda: None)  # captured stderr has no fd
    path = write(tmp_path, MINIMAL + "[autopilot]\nconnect_timeout_s = inf")
    assert main(["agent", "--config", str(path)]) == 78
    assert "autopilot.connect_timeout_s" in capsys.readouterr().err
    path.write_bytes(b"\xff\xfe")
    with pytest.raises(SystemExit) as exited:
        main(["mission", "status", "--config", str(path), "--once"])
    assert exited.value.code == 78
    assert "not UTF-8 text" in capsys.readouterr().err


def test_the_camera_model_is_a_preset_or_the_camera_keys(tmp_path: Path) -> None:
    from survey.camera import PRESETS

    assert load_config(write(tmp_path, MINIMAL)).camera_model() is None
    preset = load_config(write(tmp_path, MINIMAL + '[camera]\npreset = "thermal-640"\n'))
    assert preset.camera_model() == PRESETS["thermal-640"]
    assert (preset.camera.kind, preset.camera.width, preset.camera.height) == (
        "thermal", 640, 512)  # the frames follow the model
    keys = load_config(write(tmp_path, MINIMAL + (
        '[camera]\nkind = "thermal"\nwidth_px = 320\nheight_px = 256\n'
        "pixel_pitch_um = 17.0\nfocal_mm = 9.0\nexposure_ms = 10.0\n"
        "gimbal_pitch_deg = -80.0\n")))
    model = keys.camera_model()
    assert model is not None and (model.width_px, model.focal_mm) == (320, 9.0)
    assert keys.camera.gimbal_pitch_deg == -80.0
