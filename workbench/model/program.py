"""The robot-agnostic program: a plan as plain JSON any controller adapter can read, and its
human-readable listing. Schema in docs/run-format.md ("program.json")."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from workbench.errors import DataFileError
from workbench.io import read_json, write_json, write_text
from workbench.model.plan import Operation, Plan

SCHEMA = "workbench-program/1"
UNITS = {"time": "s", "length": "m", "angle": "rad", "quaternion": "x, y, z, w"}


def _waypoints(op: Operation) -> list[dict[str, Any]]:
    return [
        {
            "t": float(op.times_s[k]),
            "joints": op.joint_positions_rad[k].tolist(),
            "gripper": float(op.gripper_opening_m[k]),
            "phase": op.phases[k],
            "tool": [*op.positions_m[k].tolist(), *op.quaternions_xyzw[k].tolist()],
            "object": [*op.object_positions_m[k].tolist(), *op.object_quaternions_xyzw[k].tolist()],
        }
        for k in range(len(op.times_s))
    ]


@dataclass
class Program:
    """A plan bound to the scene folder and demonstration it was made from (program.json)."""

    scene_root: Path
    demo: str
    plan: Plan

    def data(self) -> dict[str, Any]:
        """The program as JSON data: per operation, the robot, kind and timed waypoints."""
        return {
            "schema": SCHEMA,
            "units": UNITS,
            "scene": str(Path(self.scene_root).resolve()),
            "demo": self.demo,
            "reference_robot": self.plan.reference_robot,
            "robots": self.plan.robots,
            "operations": [
                {
                    "robot": op.robot,
                    "kind": op.kind,
                    "segment": op.segment,
                    "description": op.description,
                    "waypoints": _waypoints(op),
                }
                for op in self.plan.operations
            ],
        }

    def save(self, path: Path) -> None:
        """Write program.json and, beside it, the listing program.txt."""
        write_json(path, self.data())
        write_text(path.with_suffix(".txt"), listing(self.plan))

    @classmethod
    def load(cls, path: Path) -> Program:
        """Read a program.json written by `save`."""
        data = read_json(path)
        if data.get("schema") != SCHEMA:
            raise DataFileError(f"{path}: expected schema '{SCHEMA}', found {data.get('schema')!r}")
        try:
            operations = [_operation(entry, data["demo"]) for entry in data["operations"]]
            plan = Plan(data["reference_robot"], list(data["robots"]), operations)
            return cls(Path(data["scene"]), data["demo"], plan)
        except (KeyError, TypeError, ValueError, IndexError) as error:
            raise DataFileError(f"{path}: malformed program ({error!r})") from None


def listing(plan: Plan) -> str:
    """One line per operation: start and end time, robot, kind, what it does."""
    lines = [f"{'start s':>8} {'end s':>8}  {'robot':<8} {'operation':<11} description"]
    for op in plan.operations:
        lines.append(
            f"{op.times_s[0]:8.2f} {op.times_s[-1]:8.2f}  {op.robot:<8} {op.kind:<11} "
            f"{op.description} ({len(op.times_s)} waypoints)"
        )
    return "\n".join(lines) + "\n"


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
