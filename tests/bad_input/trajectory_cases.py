"""Bad trajectory CSVs (`workbench replay RUN/DEMO/trajectory_<robot>.csv`): each is written
into the earlier run's demonstration folder (the earlier run must stay as it was)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from bad_input.case import Case, Setup

CSV = "{run}/demo1/trajectory_left.csv"
HEADER = "time_s," + ",".join(f"panda_joint{k}" for k in range(1, 8)) + ",gripper_m"
ROW = "{t},0.0,0.0,0.0,-1.5,0.0,1.5,0.0,0.04"


def valid_rows() -> list[str]:
    """A trajectory the tiny scene's robot accepts: a header and two waypoints, 0.5 s apart."""
    return [HEADER, ROW.format(t=0.0), ROW.format(t=0.5)]


def write_csv(
    change: Callable[[list[str]], list[str]], name: str = "demo1/trajectory_left.csv"
) -> Setup:
    """A setup writing the valid rows, changed by `change`, as the run's file `name`."""

    def setup(root: Path) -> None:
        path = root / "run" / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text("\n".join(change(valid_rows())) + "\n", encoding="utf-8")

    return setup


def row_replaced(index: int, text: str) -> Callable[[list[str]], list[str]]:
    """Line `index` (0: the header) replaced by `text`."""
    return lambda rows: [text if k == index else row for k, row in enumerate(rows)]


def unchanged(rows: list[str]) -> list[str]:
    return rows


TRAJECTORY_CASES = [
    Case(
        "trajectory CSV without the time column",
        ("replay", CSV),
        ("trajectory_left.csv", "line 1", "time_s,<joint names...>,gripper_m", "found 't,"),
        write_csv(row_replaced(0, HEADER.replace("time_s", "t"))),
    ),
    Case(
        "trajectory CSV with no waypoint",
        ("replay", CSV),
        ("trajectory_left.csv", "at least one waypoint row"),
        write_csv(lambda rows: rows[:1]),
    ),
    Case(
        "trajectory CSV row short of a value",
        ("replay", CSV),
        ("trajectory_left.csv", "line 3", "expected 9 values", "found 8"),
        write_csv(row_replaced(2, ROW.format(t=0.5).rpartition(",")[0])),
    ),
    Case(
        "trajectory CSV value not a number",
        ("replay", CSV),
        ("trajectory_left.csv", "line 2", "column 'panda_joint3'", "finite number", "'abc'"),
        write_csv(row_replaced(1, "0.0,0.0,0.0,abc,-1.5,0.0,1.5,0.0,0.04")),
    ),
    Case(
        "trajectory CSV value NaN",
        ("replay", CSV),
        ("trajectory_left.csv", "line 3", "column 'gripper_m'", "finite number", "'nan'"),
        write_csv(row_replaced(2, ROW.format(t=0.5).replace("0.04", "nan"))),
    ),
    Case(
        "trajectory CSV time going back",
        ("replay", CSV),
        ("trajectory_left.csv", "line 3", "column 'time_s'", "not before", "found -0.5"),
        write_csv(row_replaced(2, ROW.format(t=-0.5))),
    ),
    Case(
        "trajectory CSV negative opening",
        ("replay", CSV),
        ("trajectory_left.csv", "line 2", "column 'gripper_m'", "at least 0 m", "-0.01"),
        write_csv(row_replaced(1, ROW.format(t=0.0).replace("0.04", "-0.01"))),
    ),
    Case(
        "trajectory CSV of other joints",
        ("replay", CSV),
        ("trajectory_left.csv", "line 1", "arm joints of panda.urdf", "found j1,"),
        write_csv(row_replaced(0, HEADER.replace("panda_joint", "j"))),
    ),
    Case(
        "trajectory CSV angle beyond its limit",
        ("replay", CSV),
        (
            "trajectory_left.csv",
            "line 3",
            "column 'panda_joint4'",
            "[-3.1416, 0.0000]",
            "found 1.0000",
        ),
        write_csv(row_replaced(2, ROW.format(t=0.5).replace("-1.5", "1.0"))),
    ),
    Case(
        "trajectory CSV of a robot the scene lacks",
        ("replay", "{run}/demo1/trajectory_right.csv"),
        ("trajectory_right.csv", "a robot of", "(left)", "robot 'right'"),
        write_csv(unchanged, "demo1/trajectory_right.csv"),
    ),
    Case(
        "replay's commands CSV of a robot the scene lacks",
        ("replay", "{run}/demo1/replay_trajectory_right.csv"),
        ("replay_trajectory_right.csv", "a robot of", "(left)", "robot 'right'"),
        write_csv(unchanged, "demo1/replay_trajectory_right.csv"),
    ),
    Case(
        "trajectory CSV named trajectory_ inside a word",
        ("replay", "{run}/demo1/mytrajectory_left.csv"),
        ("mytrajectory_left.csv", "trajectory_<robot>.csv", "found the name"),
        write_csv(unchanged, "demo1/mytrajectory_left.csv"),
    ),
    Case(
        "trajectory CSV not named for a robot",
        ("replay", "{run}/demo1/left.csv"),
        ("left.csv", "trajectory_<robot>.csv", "found the name 'left.csv'"),
        write_csv(unchanged, "demo1/left.csv"),
    ),
    Case(
        "trajectory CSV given twice",
        ("replay", CSV, CSV),
        ("trajectory_left.csv", "robot 'left' has more than one trajectory CSV"),
        write_csv(unchanged),
    ),
    Case(
        "trajectory CSV outside a demonstration's folder",
        ("replay", "{run}/elsewhere/trajectory_left.csv"),
        (
            "trajectory_left.csv",
            "a demonstration's folder",
            "demo1",
            "found the folder 'elsewhere'",
        ),
        write_csv(unchanged, "elsewhere/trajectory_left.csv"),
    ),
    Case(
        "trajectory CSV missing",
        ("replay", "{run}/demo1/trajectory_left.csv"),
        ("trajectory_left.csv",),
    ),
    Case(
        "run folder given more files",
        ("replay", "{run}", CSV),
        ("replay takes one run folder or program.json", "trajectory_left.csv"),
        write_csv(unchanged),
    ),
]
