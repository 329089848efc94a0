"""The top-level command line: help, and how loud each command logs by default."""

from __future__ import annotations

import pytest

from pvswarm.main import build_parser, log_level, main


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
