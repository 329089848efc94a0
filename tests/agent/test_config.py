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
    ],
)
def test_mistakes_are_named_by_key(tmp_path: Path, extra: str, message: str) -> None:
    with pytest.raises(ConfigError, match=message.replace(".", r"\.")):
        load_config(write(tmp_path, MINIMAL + extra))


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


def test_quality_thresholds_are_checked_when_the_agent_starts(tmp_path: Path) -> None:
    from agent.runtime import Agent

    cfg = load_config(write(tmp_path, MINIMAL + "[quality.rgb]\nmin_sharpnes = 0.5\n"))
    with pytest.raises(ConfigError, match=r"quality\.rgb\.min_sharpnes"):
        Agent(cfg)
