"""The command line: help on every command, and clear errors for bad runs."""

from __future__ import annotations

import pytest

from workbench.framework.cli import STAGE_COMMANDS, main

COMMANDS = ["run", "plugins", "simulate", *STAGE_COMMANDS]


@pytest.mark.parametrize("command", COMMANDS)
def test_every_command_has_help(command: str, capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as exit_status:
        main([command, "--help"])
    assert exit_status.value.code == 0
    assert "usage: workbench " + command in capsys.readouterr().out


def test_a_stage_alone_on_a_folder_that_is_no_run(tmp_path, capsys) -> None:
    assert main(["segment", str(tmp_path)]) == 2
    error = capsys.readouterr().err
    assert "no scene recorded" in error and "Traceback" not in error
