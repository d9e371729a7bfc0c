"""The robot-agnostic program: a plan as plain JSON any controller adapter can read, and its
human-readable listing. Schema in docs/planning.md ("The program file").

A `workbench-program/2` file names each robot's arm joints and gives every waypoint its
joint velocities; its times are time-parameterised (workbench.robotics.timing). A
`workbench-program/1` file (no joint names, no velocities) still loads: its program has no
`joint_names` and no `joint_velocities_rad_s`, and saves as `/1` again.

`Program.load` checks every field before it builds the plan (`check_program_data`): a
program file written by hand or by another tool gives one `DataFileError` naming the file,
the field's path (`operations[2].waypoints[14].joints[3]`), what was expected and what was
found. What needs the scene (its robots, their joint limits) is checked by the replay.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from workbench.errors import DataFileError
from workbench.io import read_json, write_json, write_text
from workbench.model.plan import Operation, Plan

SCHEMA = "workbench-program/2"
SCHEMA_1 = "workbench-program/1"
SCHEMAS = (SCHEMA, SCHEMA_1)
UNITS = {"time": "s", "length": "m", "angle": "rad", "quaternion": "x, y, z, w"}
POSE_VALUES = 7  # x, y, z, qx, qy, qz, qw
_MISSING = object()


def _waypoints(op: Operation, velocities: np.ndarray | None) -> list[dict[str, Any]]:
    return [
        {
            "t": float(op.times_s[k]),
            "joints": op.joint_positions_rad[k].tolist(),
            **({} if velocities is None else {"velocities": velocities[k].tolist()}),
            "gripper": float(op.gripper_opening_m[k]),
            "phase": op.phases[k],
            "tool": [*op.positions_m[k].tolist(), *op.quaternions_xyzw[k].tolist()],
            "object": [*op.object_positions_m[k].tolist(), *op.object_quaternions_xyzw[k].tolist()],
        }
        for k in range(len(op.times_s))
    ]


@dataclass
class Program:
    """A plan bound to the scene folder and demonstration it was made from (program.json):
    with `joint_names` (by robot, the arm joints in the order of `joints`) and
    `joint_velocities_rad_s` (per operation, [waypoint, joint]) a `/2` program, without them
    one loaded from a `/1` file."""

    scene_root: Path
    demo: str
    plan: Plan
    joint_names: dict[str, list[str]] = field(default_factory=dict)
    joint_velocities_rad_s: list[np.ndarray] | None = None

    def data(self) -> dict[str, Any]:
        """The program as JSON data: per operation, the robot, kind and timed waypoints."""
        velocities = self.joint_velocities_rad_s
        header = {"schema": SCHEMA_1} if velocities is None else {"schema": SCHEMA}
        return {
            **header,
            "units": UNITS,
            "scene": str(Path(self.scene_root).resolve()),
            "demo": self.demo,
            "reference_robot": self.plan.reference_robot,
            "robots": self.plan.robots,
            **({} if velocities is None else {"joint_names": self.joint_names}),
            "operations": [
                {
                    "robot": op.robot,
                    "kind": op.kind,
                    "segment": op.segment,
                    "description": op.description,
                    "waypoints": _waypoints(op, None if velocities is None else velocities[k]),
                }
                for k, op in enumerate(self.plan.operations)
            ],
        }

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Program) and self.data() == other.data()

    def save(self, path: Path) -> None:
        """Write program.json and, beside it, the listing program.txt."""
        write_json(path, self.data())
        write_text(path.with_suffix(".txt"), listing(self.plan))

    def check_scene_folder(self, file: Path) -> None:
        """Raise DataFileError (naming `file`, field `scene`) when the scene folder the
        program names holds no scene.toml."""
        if not (Path(self.scene_root) / "scene.toml").is_file():
            expected = "the folder of the scene the program was made from, holding scene.toml"
            raise field_error(file, "scene", expected, str(self.scene_root))

    @classmethod
    def load(cls, path: Path) -> Program:
        """Read a program.json, every field checked first (`check_program_data`)."""
        data = read_json(Path(path))
        check_program_data(data, path)
        operations = [_operation(entry, data["demo"]) for entry in data["operations"]]
        plan = Plan(data["reference_robot"], list(data["robots"]), operations)
        if data["schema"] == SCHEMA_1:
            return cls(Path(data["scene"]), data["demo"], plan)
        velocities = [
            np.array([w["velocities"] for w in entry["waypoints"]], float)
            for entry in data["operations"]
        ]
        names = {robot: list(joints) for robot, joints in data["joint_names"].items()}
        return cls(Path(data["scene"]), data["demo"], plan, names, velocities)


def listing(plan: Plan) -> str:
    """One line per operation: start and end time, robot, kind, what it does."""
    lines = [f"{'start s':>8} {'end s':>8}  {'robot':<8} {'operation':<11} description"]
    for op in plan.operations:
        lines.append(
            f"{op.times_s[0]:8.2f} {op.times_s[-1]:8.2f}  {op.robot:<8} {op.kind:<11} "
            f"{op.description} ({len(op.times_s)} waypoints)"
        )
    return "\n".join(lines) + "\n"


def field_error(file: Path, field: str, expected: str, found: Any = _MISSING) -> DataFileError:
    """One problem of a program file: the file, the field's path, what was expected and
    (unless `found` is left out) what was found."""
    shown = "" if found is _MISSING else f", found {_shown(found)}"
    return DataFileError(f"{file}, field '{field}': expected {expected}{shown}")


def _shown(value: Any) -> str:
    if isinstance(value, dict):
        return "an object"
    if isinstance(value, list):
        return f"a list of {len(value)}"
    text = json.dumps(value)
    return text if len(text) <= 200 else text[:197] + "..."


class _Fields:
    """Reads a program's JSON data field by field, naming the field's path in each error:
    `at` finds a field (its value and path), the others check a value at a path."""

    def __init__(self, file: Path) -> None:
        self.file = file

    def at(self, table: Mapping[str, Any], parent: str, key: str) -> tuple[Any, str]:
        path = f"{parent}.{key}" if parent else key
        if key not in table:
            raise field_error(self.file, path, "a value; the field is missing")
        return table[key], path

    def table(self, value: Any, path: str) -> Mapping[str, Any]:
        if not isinstance(value, dict):
            raise field_error(self.file, path, "an object", value)
        return value

    def text(self, value: Any, path: str, empty: bool = False) -> str:
        if not isinstance(value, str) or not (value or empty):
            raise field_error(self.file, path, "a string" if empty else "a non-empty string", value)
        return value

    def number(self, value: Any, path: str, at_least: float = -math.inf) -> float:
        finite = isinstance(value, int | float) and not isinstance(value, bool)
        if not finite or not math.isfinite(value):
            raise field_error(self.file, path, "a finite number", value)
        if value < at_least:
            raise field_error(self.file, path, f"a number of at least {at_least:g}", value)
        return float(value)

    def items(self, value: Any, path: str, length: int | None = None) -> list[Any]:
        if not isinstance(value, list) or not value:
            raise field_error(self.file, path, "a non-empty list", value)
        if length is not None and len(value) != length:
            raise field_error(self.file, path, f"a list of {length} values", value)
        return value

    def numbers(self, value: Any, path: str, length: int | None = None) -> list[float]:
        values = self.items(value, path, length)
        return [self.number(item, f"{path}[{k}]") for k, item in enumerate(values)]


def check_program_data(data: Any, file: Path) -> None:
    """Check a program's JSON data against the schema (docs/planning.md): the schema name,
    units, the scene, the demonstration, the robots (with `/2`, each robot's joint names),
    and per operation its robot, kind, segment, description and at least one waypoint with
    finite numbers of the right count (with `/2`, a velocity per joint), times not
    decreasing. Raises DataFileError on the first problem."""
    fields = _Fields(file)
    if not isinstance(data, dict):
        raise DataFileError(
            f'{file}: expected a JSON object with "schema": "{SCHEMA}" (a program.json), '
            f"found {_shown(data)}"
        )
    schema, _ = fields.at(data, "", "schema")
    if schema not in SCHEMAS:
        raise field_error(file, "schema", f"schema '{SCHEMA_1}' or '{SCHEMA}'", schema)
    if data.get("units", UNITS) != UNITS:
        raise field_error(file, "units", json.dumps(UNITS), data["units"])
    for key in ("scene", "demo", "reference_robot"):
        fields.text(*fields.at(data, "", key))
    robots = fields.items(*fields.at(data, "", "robots"))
    for k, robot in enumerate(robots):
        fields.text(robot, f"robots[{k}]")
    names = _check_joint_names(fields, data, robots) if schema == SCHEMA else None
    for k, operation in enumerate(fields.items(*fields.at(data, "", "operations"))):
        _check_operation(fields, operation, f"operations[{k}]", robots, names)


def _check_joint_names(
    fields: _Fields, data: Mapping[str, Any], robots: list[str]
) -> dict[str, int]:
    """Each robot's joint names (a `/2` program's `joint_names`): how many each robot has."""
    table = fields.table(*fields.at(data, "", "joint_names"))
    counts = {}
    for robot in robots:
        names = fields.items(*fields.at(table, "joint_names", robot))
        for k, name in enumerate(names):
            fields.text(name, f"joint_names.{robot}[{k}]")
        counts[robot] = len(names)
    return counts


def _check_operation(
    fields: _Fields, value: Any, path: str, robots: list[str], names: dict[str, int] | None
) -> None:
    operation = fields.table(value, path)
    robot = fields.text(*fields.at(operation, path, "robot"))
    if robot not in robots:
        raise field_error(fields.file, f"{path}.robot", f"one of the robots {robots}", robot)
    fields.text(*fields.at(operation, path, "kind"))
    fields.text(*fields.at(operation, path, "description"), empty=True)
    segment, where = fields.at(operation, path, "segment")
    if segment is not None and (not isinstance(segment, int) or isinstance(segment, bool)):
        raise field_error(fields.file, where, "a segment index or null", segment)
    previous_t, joints = -math.inf, None if names is None else names[robot]
    for k, value in enumerate(fields.items(*fields.at(operation, path, "waypoints"))):
        where = f"{path}.waypoints[{k}]"
        waypoint = fields.table(value, where)
        previous_t = fields.number(*fields.at(waypoint, where, "t"), at_least=previous_t)
        joints = len(fields.numbers(*fields.at(waypoint, where, "joints"), length=joints))
        if names is not None:
            fields.numbers(*fields.at(waypoint, where, "velocities"), length=joints)
        fields.number(*fields.at(waypoint, where, "gripper"), at_least=0)
        fields.text(*fields.at(waypoint, where, "phase"))
        for key in ("tool", "object"):
            fields.numbers(*fields.at(waypoint, where, key), length=POSE_VALUES)


def _operation(entry: dict[str, Any], demo: str) -> Operation:
    points = entry["waypoints"]
    tool = np.array([w["tool"] for w in points], float).reshape(-1, 7)
    held = np.array([w["object"] for w in points], float).reshape(-1, 7)
    return Operation(
        kind=entry["kind"],
        robot=entry["robot"],
        demo=demo,
        segment=entry["segment"],
        description=entry["description"],
        times_s=np.array([w["t"] for w in points], float),
        positions_m=tool[:, :3],
        quaternions_xyzw=tool[:, 3:],
        joint_positions_rad=np.array([w["joints"] for w in points], float),
        gripper_opening_m=np.array([w["gripper"] for w in points], float),
        object_positions_m=held[:, :3],
        object_quaternions_xyzw=held[:, 3:],
        phases=[w["phase"] for w in points],
    )
