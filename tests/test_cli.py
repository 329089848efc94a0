"""The top-level command line: help, and how loud each command logs by default."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from pvswarm.main import build_parser, glue_coordinates, log_level, main


def test_pvswarm_without_a_command_prints_help_and_exits_2(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main([]) == 2
    assert "mission" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("argv", "level"),
    [
        (["sim", "--drones", "2", "--waypoints", "4"], "WARNING"),
        (["sim", "--drones", "2", "--waypoints", "4", "--verbose"], "INFO"),
        (["--log-level", "DEBUG", "sim", "--drones", "2", "--waypoints", "4"], "DEBUG"),
        (["auction", "run", "--random", "10", "--drones", "2"], "WARNING"),
        (["agent", "--config", "agent.toml"], "INFO"),
        (["--log-level", "ERROR", "agent", "--config", "agent.toml"], "ERROR"),
    ],
)
def test_commands_with_a_live_view_log_warnings_only_unless_asked(
    argv: list[str], level: str,
) -> None:
    assert log_level(build_parser().parse_args(argv)) == level


def test_a_site_south_or_west_of_zero_is_a_value_not_an_option(tmp_path: Path) -> None:
    """`--origin -27.37,-70.33` (a plant in Chile) once failed with "expected one argument"."""
    out = tmp_path / "plant.geojson"
    assert main(["plant", "example", "fixed-tilt", "--origin", "-27.37,-70.33",
                 "--out", str(out)]) == 0
    lon, lat = json.loads(out.read_text())["features"][0]["geometry"]["coordinates"][0][0]
    assert -27.5 < lat < -27.2 and -70.5 < lon < -70.2
    assert glue_coordinates(["sim", "--launch", "-27.3,-70.3", "--kill", "2@0.4"]) == [
        "sim", "--launch=-27.3,-70.3", "--kill", "2@0.4"]
    assert glue_coordinates(["--home", "-27.3,-70.3,600", "--verbose"]) == [
        "--home=-27.3,-70.3,600", "--verbose"]
    assert glue_coordinates(["--launch", "--json"]) == ["--launch", "--json"]
