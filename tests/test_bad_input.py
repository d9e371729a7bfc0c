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
import math
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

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

# ---- Program files (`workbench replay PROGRAM.json`) --------------------------------------

PROGRAM = "{root}/program.json"


def valid_program(root: Path) -> dict[str, Any]:
    """A program for the tiny scene that replay accepts: one transit of two waypoints."""

    def waypoint(t: float) -> dict[str, Any]:
        return {
            "t": t,
            "joints": [0.0, 0.0, 0.0, -1.5, 0.0, 1.5, 0.0],
            "gripper": 0.04,
            "phase": "transit",
            "tool": [0.4, 0.0, 0.3, 1.0, 0.0, 0.0, 0.0],
            "object": [0.4, 0.0, 0.1, 0.0, 0.0, 0.0, 1.0],
        }

    operation = {"robot": "left", "kind": "transit", "segment": None, "description": "move"}
    return {
        "schema": "workbench-program/1",
        "scene": str((root / "scene").resolve()),
        "demo": "demo1",
        "reference_robot": "left",
        "robots": ["left"],
        "operations": [operation | {"waypoints": [waypoint(0.0), waypoint(0.5)]}],
    }


Change = Callable[[dict[str, Any]], None]


def write_program(change: Change) -> Setup:
    """A setup writing {root}/program.json: the valid program, changed in place by `change`."""

    def setup(root: Path) -> None:
        data = valid_program(root)
        change(data)
        (root / "program.json").write_text(json.dumps(data), encoding="utf-8")

    return setup


def write_program_bytes(content: bytes) -> Setup:
    """A setup writing `content` as {root}/program.json."""
    return lambda root: (root / "program.json").write_bytes(content)


def waypoint_set(index: int, key: str, value: Any) -> Change:
    """Set `key` of the first operation's waypoint `index` to `value`."""
    return lambda data: data["operations"][0]["waypoints"][index].update({key: value})


def joint_set(index: int, joint: int, value: Any) -> Change:
    """Set joint `joint` of the first operation's waypoint `index` to `value`."""
    return lambda data: data["operations"][0]["waypoints"][index]["joints"].__setitem__(
        joint, value
    )


def last_value_dropped(key: str, *indices: int) -> Change:
    """Drop the last value of `key` in the first operation's waypoints `indices`."""

    def change(data: dict[str, Any]) -> None:
        for index in indices:
            data["operations"][0]["waypoints"][index][key].pop()

    return change


PROGRAM_CASES = [
    Case(
        "program an empty list",
        ("replay", PROGRAM),
        ("program.json", "expected a JSON object", "found a list of 0"),
        write_program_bytes(b"[]"),
    ),
    Case(
        "program an empty object",
        ("replay", PROGRAM),
        ("program.json", "field 'schema'", "missing"),
        write_program_bytes(b"{}"),
    ),
    Case(
        "program with only an empty operations list",
        ("replay", PROGRAM),
        ("program.json", "field 'schema'", "missing"),
        write_program_bytes(b'{"operations": []}'),
    ),
    Case(
        "program with no operation",
        ("replay", PROGRAM),
        ("program.json", "field 'operations'", "a non-empty list", "found a list of 0"),
        write_program(lambda data: data.update(operations=[])),
    ),
    Case(
        "program of another schema version",
        ("replay", PROGRAM),
        ("field 'schema'", "'workbench-program/1'", '"workbench-program/2"'),
        write_program(lambda data: data.update(schema="workbench-program/2")),
    ),
    Case(
        "program joint NaN",
        ("replay", PROGRAM),
        ("field 'operations[0].waypoints[1].joints[3]'", "a finite number", "NaN"),
        write_program(joint_set(1, 3, math.nan)),
    ),
    Case(
        "program joint a string",
        ("replay", PROGRAM),
        ("field 'operations[0].waypoints[0].joints[2]'", "a finite number", '"abc"'),
        write_program(joint_set(0, 2, "abc")),
    ),
    Case(
        "program joint 4 rad beyond its limit",
        ("replay", PROGRAM),
        (
            "field 'operations[0].waypoints[1].joints[3]'",
            "panda_joint4",
            "[-3.1416, 0.0000] rad",
            "found 4.0",
        ),
        write_program(joint_set(1, 3, 4.0)),
    ),
    Case(
        "program with too few joints for the robot",
        ("replay", PROGRAM),
        ("field 'operations[0].waypoints[0].joints'", "7 angles", "panda.urdf"),
        write_program(last_value_dropped("joints", 0, 1)),
    ),
    Case(
        "program waypoints of different joint counts",
        ("replay", PROGRAM),
        ("field 'operations[0].waypoints[1].joints'", "a list of 7 values", "found a list of 6"),
        write_program(last_value_dropped("joints", 1)),
    ),
    Case(
        "program with no waypoint",
        ("replay", PROGRAM),
        ("field 'operations[0].waypoints'", "a non-empty list"),
        write_program(lambda data: data["operations"][0].update(waypoints=[])),
    ),
    Case(
        "program time going back",
        ("replay", PROGRAM),
        ("field 'operations[0].waypoints[1].t'", "at least 0", "found -1.0"),
        write_program(waypoint_set(1, "t", -1.0)),
    ),
    Case(
        "program tool pose of six values",
        ("replay", PROGRAM),
        ("field 'operations[0].waypoints[0].tool'", "a list of 7 values"),
        write_program(last_value_dropped("tool", 0)),
    ),
    Case(
        "program gripper a boolean",
        ("replay", PROGRAM),
        ("field 'operations[0].waypoints[0].gripper'", "a finite number", "true"),
        write_program(waypoint_set(0, "gripper", True)),
    ),
    Case(
        "program robot not in the scene",
        ("replay", PROGRAM),
        ("field 'robots[1]'", "a robot of", "left", '"ghost"'),
        write_program(lambda data: data.update(robots=["left", "ghost"])),
    ),
    Case(
        "program operation of a robot not in its robots",
        ("replay", PROGRAM),
        ("field 'operations[0].robot'", "one of the robots ['left']", '"ghost"'),
        write_program(lambda data: data["operations"][0].update(robot="ghost")),
    ),
    Case(
        "program demonstration not in the scene",
        ("replay", PROGRAM),
        ("field 'demo'", "a demonstration of", "demo1", '"demo9"'),
        write_program(lambda data: data.update(demo="demo9")),
    ),
    Case(
        "program scene missing",
        ("replay", PROGRAM),
        ("field 'scene'", "holding scene.toml", "nosuch"),
        write_program(lambda data: data.update(scene=data["scene"] + "/nosuch")),
    ),
    Case(
        "program not JSON",
        ("replay", PROGRAM),
        ("program.json", "not valid JSON"),
        write_program_bytes(b'{"schema": '),
    ),
    Case(
        "program not UTF-8",
        ("replay", PROGRAM),
        ("program.json", "not UTF-8"),
        write_program_bytes(b'{"schema": "\xff\xfe"}'),
    ),
    Case(
        "program a folder",
        ("replay", PROGRAM),
        ("program.json", "is a folder"),
        lambda root: (root / "program.json").mkdir(),
    ),
    Case(
        "program file missing",
        ("replay", "{root}/nosuch.json"),
        ("nosuch.json", "file not found"),
    ),
]


# ---- Run folders (`workbench report RUN`) --------------------------------------------------


def write_run_record(content: bytes) -> Setup:
    """A setup replacing the earlier run's run.json with `content`."""
    return lambda root: (root / "run" / "run.json").write_bytes(content)


def run_record_folder(root: Path) -> None:
    """The earlier run's run.json replaced by a folder of that name."""
    (root / "run" / "run.json").unlink()
    (root / "run" / "run.json").mkdir()


REPORT_CASES = [
    Case(
        "report of a scene folder",
        ("report", "{scene}"),
        ("scene: not a run folder (no run.json)", "workbench run SCENE --out"),
    ),
    Case("report of no folder", ("report", "{root}/nosuch"), ("nosuch", "found nothing there")),
    Case("report of a file", ("report", "{scene}/scene.toml"), ("scene.toml", "found a file")),
    Case(
        "report with run.json not JSON",
        ("report", "{run}"),
        ("run.json", "not valid JSON"),
        write_run_record(b'{"scene": '),
    ),
    Case(
        "report with run.json not UTF-8",
        ("report", "{run}"),
        ("run.json", "not UTF-8"),
        write_run_record(b'{"scene": "\xff"}'),
    ),
    Case(
        "report with run.json a list",
        ("report", "{run}"),
        ("run.json", 'expected a JSON object with "scene" and "stages"'),
        write_run_record(b"[]"),
    ),
    Case(
        "report with run.json stages not an object",
        ("report", "{run}"),
        ("run.json", 'expected a JSON object with "scene" and "stages"'),
        write_run_record(b'{"scene": "x", "stages": []}'),
    ),
    Case(
        "report with a stage of run.json not an object",
        ("report", "{run}"),
        ("run.json, field 'stages.tracker'", "an object with the implementation's name"),
        write_run_record(b'{"scene": "x", "stages": {"tracker": "kalman-blob"}}'),
    ),
    Case(
        "report with run.json a folder",
        ("report", "{run}"),
        ("not a run folder (no run.json)",),
        run_record_folder,
    ),
    Case(
        "report compared with a folder that is no run",
        ("report", "{run}", "--compare", "{scene}"),
        ("scene: not a run folder (no run.json)",),
    ),
]

CASES = [*PARAMETER_CASES, *PROGRAM_CASES, *REPORT_CASES]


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
