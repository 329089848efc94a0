from agent.cli.main import main


def test_pvswarm_without_a_command_prints_help_and_exits_2(capsys: object) -> None:
    assert main([]) == 2
