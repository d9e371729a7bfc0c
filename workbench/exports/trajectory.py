"""A robot's joint trajectory over the whole program, and its CSV file
(`time_s,<joint names...>,gripper_m`, one row per waypoint)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from workbench.errors import DataFileError
from workbench.io import read_text, write_text
from workbench.model import Program

TIME_COLUMN = "time_s"
GRIPPER_COLUMN = "gripper_m"
CSV_PREFIX = "trajectory_"


@dataclass(frozen=True)
class RobotTrajectory:
    """One robot's waypoints in time order: times (s), arm joint angles [waypoint, joint]
    (rad) named `joint_names`, and the gripper opening (m)."""

    robot: str
    joint_names: tuple[str, ...]
    times_s: np.ndarray
    positions_rad: np.ndarray
    gripper_m: np.ndarray


def trajectory_csv_name(robot: str) -> str:
    """The file name of a robot's trajectory CSV."""
    return f"{CSV_PREFIX}{robot}.csv"


def robot_trajectories(program: Program) -> dict[str, RobotTrajectory]:
    """Each robot's operations joined in time order; a waypoint that repeats the one before
    it (same time, joints and opening: where one operation hands on to the next) is left out."""
    trajectories = {}
    for robot in program.plan.robots:
        ops = [op for op in program.plan.operations if op.robot == robot]
        if not ops:
            continue
        rows = np.column_stack(
            [
                np.concatenate([op.times_s for op in ops]),
                np.concatenate([op.joint_positions_rad for op in ops]),
                np.concatenate([op.gripper_opening_m for op in ops]),
            ]
        )
        keep = np.concatenate([[True], np.any(rows[1:] != rows[:-1], axis=1)])
        rows = rows[keep]
        names = tuple(program.joint_names[robot])
        trajectories[robot] = RobotTrajectory(robot, names, rows[:, 0], rows[:, 1:-1], rows[:, -1])
    return trajectories


def write_trajectory_csv(trajectory: RobotTrajectory, path: Path) -> None:
    """Write the CSV: a header, then one row per waypoint, numbers in full precision."""
    header = ",".join([TIME_COLUMN, *trajectory.joint_names, GRIPPER_COLUMN])
    rows = np.column_stack([trajectory.times_s, trajectory.positions_rad, trajectory.gripper_m])
    lines = [header, *(",".join(repr(float(value)) for value in row) for row in rows)]
    write_text(path, "\n".join(lines) + "\n")


def read_trajectory_csv(path: Path) -> RobotTrajectory:
    """Read a trajectory CSV named `trajectory_<robot>.csv`; DataFileError naming the file,
    the line and the column on the first problem: the header, a row of another length, a value
    that is not a finite number, a time before the one above it, a negative opening."""
    path = Path(path)
    robot = path.stem.removeprefix(CSV_PREFIX)
    if not path.stem.startswith(CSV_PREFIX) or not robot or path.suffix != ".csv":
        raise DataFileError(
            f"{path}: expected a trajectory CSV named {trajectory_csv_name('<robot>')}, "
            f"found the name '{path.name}'"
        )
    lines = read_text(path).splitlines()
    header = lines[0].split(",") if lines else []
    if len(header) < 3 or header[0] != TIME_COLUMN or header[-1] != GRIPPER_COLUMN:
        raise DataFileError(
            f"{path}, line 1: expected the header '{TIME_COLUMN},<joint names...>,"
            f"{GRIPPER_COLUMN}', found '{lines[0] if lines else ''}'"
        )
    if len(lines) < 2:
        raise DataFileError(f"{path}: expected at least one waypoint row, found none")
    rows = np.array([_row(path, number, line, header) for number, line in enumerate(lines[1:], 2)])
    _check_rows(path, rows)
    return RobotTrajectory(robot, tuple(header[1:-1]), rows[:, 0], rows[:, 1:-1], rows[:, -1])


def _row(path: Path, number: int, line: str, header: list[str]) -> list[float]:
    """The numbers of line `number`, one per column of `header`."""
    values = line.split(",")
    if len(values) != len(header):
        raise DataFileError(
            f"{path}, line {number}: expected {len(header)} values (as the header), "
            f"found {len(values)}"
        )
    numbers = []
    for column, text in zip(header, values, strict=True):
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not math.isfinite(value):
            raise DataFileError(
                f"{path}, line {number}, column '{column}': expected a finite number, "
                f"found '{text}'"
            )
        numbers.append(value)
    return numbers


def _check_rows(path: Path, rows: np.ndarray) -> None:
    earlier = np.flatnonzero(np.diff(rows[:, 0]) < 0)
    if len(earlier):
        line = int(earlier[0]) + 3
        raise DataFileError(
            f"{path}, line {line}, column '{TIME_COLUMN}': expected a time not before the "
            f"line above's ({float(rows[line - 3, 0])!r} s), found {float(rows[line - 2, 0])!r}"
        )
    negative = np.flatnonzero(rows[:, -1] < 0)
    if len(negative):
        line = int(negative[0]) + 2
        raise DataFileError(
            f"{path}, line {line}, column '{GRIPPER_COLUMN}': expected an opening of at "
            f"least 0 m, found {float(rows[line - 2, -1])!r}"
        )
