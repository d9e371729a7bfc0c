"""The catalogue of bad input: each case is one command a user could type on a broken scene,
recording, robot.csv, parameter, output folder, plugin output, program file or run folder.

Every case must exit with status 2 and one message naming the file, the field or the stage,
with no traceback; a fresh output folder must stay empty (or not exist), and an earlier run
folder must stay byte for byte as it was.

A case's command is a list of words in which `{scene}` (a copy of the tiny scene, changed by
the case's `setup`), `{out}` (the output folder), `{run}` (an earlier run folder) and `{root}`
(the case's folder) are replaced. A command holding `{out}` runs twice: into a fresh folder,
then into a copy of the earlier run.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest
from scenes import write_scene

from workbench.framework.cli import main

Setup = Callable[[Path], None]


def no_setup(root: Path) -> None:
    """Leave the case's folder as made: the tiny scene and the earlier run."""


@dataclass(frozen=True)
class Case:
    """One bad input: `command` (placeholders as in the module docstring), the fragments its
    message must hold, and the change `setup` makes to the case's folder first."""

    name: str
    command: tuple[str, ...]
    expected: tuple[str, ...]
    setup: Setup = no_setup

    def words(self, root: Path, out: Path) -> list[str]:
        places = {"scene": root / "scene", "out": out, "run": root / "run", "root": root}
        return [word.format(**{k: str(v) for k, v in places.items()}) for word in self.command]


def edit_scene_toml(change: Callable[[str], str]) -> Setup:
    """A setup that rewrites the tiny scene's scene.toml text with `change`."""

    def setup(root: Path) -> None:
        file = root / "scene" / "scene.toml"
        file.write_text(change(file.read_text(encoding="utf-8")), encoding="utf-8")

    return setup


def write_earlier_run(root: Path) -> Path:
    """An earlier, finished run of the tiny scene: the folder a bad run must leave alone."""
    run = root / "run"
    (run / "demo1").mkdir(parents=True)
    record = {"scene": str((root / "scene").resolve()), "stages": {"tracker": {"name": "x"}}}
    (run / "run.json").write_text(json.dumps(record), encoding="utf-8")
    (run / "summary.json").write_text('{"scene": "tiny"}', encoding="utf-8")
    (run / "demo1" / "poses.csv").write_text("frame,t,x,y,z,qx,qy,qz,qw,valid\n")
    return run


def snapshot(folder: Path) -> dict[str, bytes | None]:
    """Every file's bytes and every folder (None) under `folder`, by relative path."""
    if not folder.exists():
        return {}
    return {
        str(path.relative_to(folder)): path.read_bytes() if path.is_file() else None
        for path in sorted(folder.rglob("*"))
    }


def run_command(words: list[str], capsys: pytest.CaptureFixture) -> tuple[int, str]:
    status = main(words)
    return status, capsys.readouterr().err


def assert_one_clear_error(status: int, message: str, case: Case) -> None:
    assert status == 2, message
    assert "Traceback" not in message, message
    assert message.count("workbench: error:") == 1, message
    for fragment in case.expected:
        assert fragment in message, f"{fragment!r} not in {message!r}"


# ---- Parameters and stage choices ----------------------------------------------------------

PARAMETER_CASES = [
    Case(
        "unknown executor parameter",
        ("run", "{scene}", "--out", "{out}", "--set", "executor.nosuch=1"),
        ("executor 'pybullet'", "unknown parameter ['nosuch']"),
    ),
    Case(
        "parameter of the wrong type",
        ("run", "{scene}", "--out", "{out}", "--set", "tracker.gate_sigma=abc"),
        ("gate_sigma", "expects a float, found 'abc'"),
    ),
    Case(
        "set without a stage",
        ("run", "{scene}", "--out", "{out}", "--set", "gate_sigma=4"),
        ("--set expects STAGE.PARAM=VALUE", "gate_sigma=4"),
    ),
    Case(
        "unknown stage implementation",
        ("run", "{scene}", "--out", "{out}", "--tracker", "nosuch"),
        ("unknown tracker 'nosuch'", "kalman-blob"),
    ),
]

# ---- Plugin outputs and what a stage finds in the run folder ---------------------------------
# A stage's failure on its input or its implementation's output is a case here once the stage
# leaves the run folder as it was when it fails; until then tests/test_contracts.py checks
# each message.

PLUGIN_OUTPUT_CASES: list[Case] = []

CASES = [*PARAMETER_CASES, *PLUGIN_OUTPUT_CASES]


@pytest.mark.parametrize("case", CASES, ids=[case.name for case in CASES])
def test_bad_input_is_one_clear_error_and_writes_nothing(
    case: Case, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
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
