"""Bad program files (`workbench replay PROGRAM.json`) and run folders given to
`workbench report`."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

from bad_input.case import Case, Setup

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


def version_2(change: Change) -> Change:
    """The valid program made a `workbench-program/2` one (joint names, velocities), then
    changed by `change`."""

    def changed(data: dict[str, Any]) -> None:
        data.update(schema="workbench-program/2", joint_names={"left": [f"j{k}" for k in range(7)]})
        for waypoint in data["operations"][0]["waypoints"]:
            waypoint["velocities"] = [0.0] * 7
        change(data)

    return changed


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
        ("field 'schema'", "'workbench-program/2'", '"workbench-program/3"'),
        write_program(lambda data: data.update(schema="workbench-program/3")),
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
        ("program.json", "expected UTF-8 text"),
        write_program_bytes(b'{"schema": "\xff\xfe"}'),
    ),
    Case(
        "program a folder",
        ("replay", PROGRAM),
        ("program.json", "expected a file, found a folder"),
        lambda root: (root / "program.json").mkdir(),
    ),
    Case(
        "program file missing",
        ("replay", "{root}/nosuch.json"),
        ("nosuch.json", "file not found"),
    ),
    Case(
        "program version 2 without joint names",
        ("replay", PROGRAM),
        ("program.json", "field 'joint_names'", "missing"),
        write_program(version_2(lambda data: data.pop("joint_names"))),
    ),
    Case(
        "program version 2 with fewer joint names than joints",
        ("replay", PROGRAM),
        ("field 'operations[0].waypoints[0].joints'", "a list of 6 values", "a list of 7"),
        write_program(version_2(lambda data: data["joint_names"]["left"].pop())),
    ),
    Case(
        "program version 2 naming other joints than its robot's",
        ("replay", PROGRAM),
        ("field 'joint_names.left'", "arm joints of panda.urdf", "panda_joint1", "a list of 7"),
        write_program(version_2(lambda data: None)),
    ),
    Case(
        "program version 2 velocity NaN",
        ("replay", PROGRAM),
        ("field 'operations[0].waypoints[1].velocities[2]'", "a finite number", "NaN"),
        write_program(version_2(waypoint_set(1, "velocities", [0.0, 0.0, math.nan, 0, 0, 0, 0]))),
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
        ("run.json", "expected UTF-8 text"),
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
