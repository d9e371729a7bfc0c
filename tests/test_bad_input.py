"""The catalogue of bad input: each case is one command a user could type on a broken scene,
recording, robot.csv, parameter, output folder, plugin output, program file or run folder.

Every case must exit with status 2 and one message naming the file, the field or the stage,
with no traceback; a fresh output folder must stay empty (or not exist), and an earlier run
folder must stay byte for byte as it was.

A case's command is a list of words in which `{scene}` (a copy of the tiny scene, changed by
the case's `setup`), `{out}` (the output folder), `{run}` (an earlier run folder) and `{root}`
(the case's folder) are replaced. A command holding `{out}` runs twice: into a fresh folder,
then into a copy of the earlier run. The cases are in tests/bad_input/, one module per topic.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from types import ModuleType

import pytest
from bad_input.batch_cases import BATCH_CASES
from bad_input.board_cases import BOARD_CASES, LENS_CASES
from bad_input.case import Case, snapshot, write_earlier_run
from bad_input.plugin_cases import PLUGIN_OUTPUT_CASES
from bad_input.program_cases import PROGRAM_CASES, REPORT_CASES
from bad_input.run_cases import (
    OUTPUT_FOLDER_CASES,
    PARAMETER_CASES,
    RUN_FOLDER_CASES,
    STAGE_FAILURE_CASES,
)
from bad_input.scene_cases import RECORDING_CASES, ROBOT_CSV_CASES, SCENE_CASES
from bad_input.trajectory_cases import TRAJECTORY_CASES
from scenes import write_scene

from workbench.framework import cli
from workbench.framework.cli import main
from workbench.framework.plugins import PluginManager


def run_command(words: list[str], capsys: pytest.CaptureFixture) -> tuple[int, str]:
    status = main(words)
    return status, capsys.readouterr().err


def assert_one_clear_error(status: int, message: str, case: Case) -> None:
    assert status == 2, message
    assert "Traceback" not in message, message
    assert message.count("workbench: error:") == 1, message
    for fragment in case.expected:
        assert fragment in message, f"{fragment!r} not in {message!r}"


CASES = [
    *PARAMETER_CASES,
    *OUTPUT_FOLDER_CASES,
    *RUN_FOLDER_CASES,
    *STAGE_FAILURE_CASES,
    *PLUGIN_OUTPUT_CASES,
    *SCENE_CASES,
    *RECORDING_CASES,
    *ROBOT_CSV_CASES,
    *PROGRAM_CASES,
    *REPORT_CASES,
    *TRAJECTORY_CASES,
    *BATCH_CASES,
    *LENS_CASES,
    *BOARD_CASES,
]


def install(plugin: ModuleType, monkeypatch: pytest.MonkeyPatch) -> None:
    """Have the command line find `plugin` beside the installed plugins."""
    manager = PluginManager.discover()
    manager.register(plugin, plugin.__name__, "workbench-test-plugins", "1.0")
    monkeypatch.setattr(cli, "_discover", lambda: manager)


@pytest.mark.parametrize("case", CASES, ids=[case.name for case in CASES])
def test_bad_input_is_one_clear_error_and_writes_nothing(
    case: Case, tmp_path: Path, capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch
) -> None:
    if case.plugin is not None:
        install(case.plugin, monkeypatch)
    write_scene(tmp_path / "scene")
    earlier = write_earlier_run(tmp_path)
    case.setup(tmp_path)
    before = snapshot(earlier)
    fresh = tmp_path / "fresh"
    status, message = run_command(case.words(tmp_path, fresh), capsys)
    assert_one_clear_error(status, message, case)
    assert snapshot(fresh) == {}, "a fresh output folder must stay empty"
    assert snapshot(earlier) == before, "the earlier run must stay byte for byte as it was"
    if "{out}" in case.command:
        into_earlier = tmp_path / "again"
        shutil.copytree(earlier, into_earlier)
        status, message = run_command(case.words(tmp_path, into_earlier), capsys)
        assert_one_clear_error(status, message, case)
        assert snapshot(into_earlier) == before, "an earlier run must stay as it was"
