"""Thousands of mutated agent and operator config files: each loads or is refused with one
bounded ConfigError line naming the file; never another exception."""

from __future__ import annotations

import os
import random
from pathlib import Path

from agent.config import ConfigError, load_config, load_operator_config
from tests.fuzz_text import mutate_text

INPUTS = 5000
MESSAGE_MAX = 700  # the path plus one bounded message

AGENT = """drone_id = "d1"
fleet_id = "plant-a"
fleet_secret_file = "fleet.key"
data_dir = "data"
time_scale = 1.0

[autopilot]
url = "udpin://127.0.0.1:14540"
connect_timeout_s = 30.0
command_retries = 2

[swarmlink]
listen = ["tcp/127.0.0.1:7447"]
connect = []
lease_ms = 1000

[flight]
altitude_m = 20.0
battery_reserve_pct = 25.0

[camera]
source = "sim"
kind = "rgb"

[quality.rgb]
min_sharpness = 0.5

[mission]
max_attempts = 3
partition_policy = "conservative"
"""
OPERATOR = """fleet_id = "plant-a"
fleet_secret_file = "fleet.key"
operator_id = "laptop"

[swarmlink]
connect = ["tcp/127.0.0.1:7447"]
"""
PIECES = ["[", "]", "{", "}", '"', "'", "=", ".", "#", "\n", "inf", "nan", "-inf", "9" * 60,
          '"\\u0000"', "[[x]]", "x = " + "[" * 30, "{a = {b = 1}}", "1979-05-27T07:32:00Z",
          '"""', "'''", "0x" + "f" * 30, "1_000", "true", '"dir"', '"no-such"', "\u00e9",
          "\\", " = ", "[camera]\nsource = \"dir\"\npath = \"x\"\n"]


def mutate(rng: random.Random, text: str) -> bytes:
    data = mutate_text(rng, text, PIECES, "0123456789.-=[]\"' \n").encode()
    if rng.random() < 0.03:
        data += b"\xff\xfe"  # not UTF-8
    return data


def test_mutated_configs_load_or_are_one_bounded_line(tmp_path: Path) -> None:
    (tmp_path / "fleet.key").write_bytes(b"s" * 32)
    os.chmod(tmp_path / "fleet.key", 0o600)
    path = tmp_path / "config.toml"  # as if read from there; the bytes stay in memory
    rng = random.Random(78)
    outcomes = {"loaded": 0, "refused": 0}
    for index in range(INPUTS):
        operator = index % 2 == 1
        content = mutate(rng, OPERATOR if operator else AGENT)
        try:
            if operator:
                load_operator_config(path, content=content).swarmlink_config()
            else:
                load_config(path, content)
        except ConfigError as exc:
            message = str(exc)
            assert message.startswith(str(path)), message[:300]
            assert "\n" not in message and len(message) <= MESSAGE_MAX, message[:800]
            outcomes["refused"] += 1
        else:
            outcomes["loaded"] += 1
    assert outcomes["loaded"] > INPUTS // 50 and outcomes["refused"] > INPUTS // 4, outcomes
