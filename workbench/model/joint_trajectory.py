"""A robot's joint trajectory in time, and its CSV file (`time_s,<joint names...>,gripper_m`,
one row per waypoint): a program's, and the commands a replay sent (`commanded`)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from workbench.errors import DataFileError
from workbench.io import read_text, write_text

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

    @classmethod
    def commanded(
        cls, robot: str, joint_names: tuple[str, ...], times_s: np.ndarray, rows: np.ndarray
    ) -> RobotTrajectory:
        """The trajectory of commands [sample, joints + opening] sent at `times_s`, a sample
        that repeats both its neighbours left out: linear interpolation between the samples
        kept gives back every command exactly, bit for bit."""
        same = np.all(rows[1:] == rows[:-1], axis=1)
        keep = np.concatenate([[True], ~(same[1:] & same[:-1]), [True]])[: len(rows)]
        rows, times_s = rows[keep], np.asarray(times_s)[keep]
        return cls(robot, joint_names, times_s, rows[:, :-1], rows[:, -1])


def trajectory_csv_name(robot: str) -> str:
    """The file name of a robot's trajectory CSV."""
    return f"{CSV_PREFIX}{robot}.csv"


def csv_robot(path: Path, robots: Sequence[str] = ()) -> str | None:
    """The robot a trajectory CSV's name names: `trajectory_<robot>.csv`, or
    `<stem>_trajectory_<robot>.csv` beside a replay's `<stem>.json`. The longest of `robots`
    the name ends with, else the text after its last `trajectory_`; None when it has none."""
    stem = Path(path).stem
    named = [
        robot
        for robot in robots
        if stem == CSV_PREFIX + robot or stem.endswith(f"_{CSV_PREFIX}{robot}")
    ]
    if named:
        return max(named, key=len)
    head, prefix, robot = stem.rpartition(CSV_PREFIX)
    if not prefix or not robot or (head and not head.endswith("_")):
        return None
    return robot


def write_trajectory_csv(trajectory: RobotTrajectory, path: Path) -> None:
    """Write the CSV: a header, then one row per waypoint, numbers in full precision."""
    header = ",".join([TIME_COLUMN, *trajectory.joint_names, GRIPPER_COLUMN])
    rows = np.column_stack([trajectory.times_s, trajectory.positions_rad, trajectory.gripper_m])
    lines = [header, *(",".join(repr(float(value)) for value in row) for row in rows)]
    write_text(path, "\n".join(lines) + "\n")


def read_trajectory_csv(path: Path, robots: Sequence[str] = ()) -> RobotTrajectory:
    """Read a trajectory CSV, its robot named by its name (`csv_robot`, one of `robots` if it
    names one); DataFileError naming the file, the line and the column on the first problem:
    the name, the header, a row of another length, a value that is not a finite number, a time
    before the one above it, a negative opening."""
    path = Path(path)
    robot = csv_robot(path, robots)
    if robot is None or path.suffix != ".csv":
        raise DataFileError(
            f"{path}: expected a trajectory CSV named {trajectory_csv_name('<robot>')} (or "
            f"<replay>_{trajectory_csv_name('<robot>')}), found the name '{path.name}'"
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
