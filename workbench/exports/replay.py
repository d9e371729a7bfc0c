"""A plan made of trajectory CSVs, for the replay to check an export as a cell runs it: each
robot follows its joint trajectory and gripper openings in time, one operation per robot
(kind `trajectory`, no segment), with nothing of the program's operations, so the replay
corrects nothing by what it sees of the carton."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from workbench.errors import DataFileError
from workbench.model import Operation, Plan, Program
from workbench.model.joint_trajectory import RobotTrajectory, read_trajectory_csv
from workbench.model.program import field_error
from workbench.robotics.joint_limits import LIMIT_TOLERANCE_RAD, robot_joint_limits
from workbench.scene import Scene

KIND = "trajectory"


def trajectory_plan(scene: Scene, demo: str, files: Sequence[Path]) -> Plan:
    """The plan of the trajectory CSVs `files` of one demonstration, each checked against the
    scene: its robot (from the file name) is one of the scene's, given once, its columns name
    that robot's arm joints in order, and its angles are within their URDF limits."""
    trajectories = [_checked(scene, Path(file)) for file in files]
    robots = [trajectory.robot for trajectory in trajectories]
    twice = sorted({robot for robot in robots if robots.count(robot) > 1})
    if twice:
        raise DataFileError(f"{files[0]}: robot '{twice[0]}' has more than one trajectory CSV")
    operations = [
        _operation(trajectory, demo, file)
        for trajectory, file in zip(trajectories, files, strict=True)
    ]
    order = [robot for robot in scene.robots if robot in robots]
    return Plan(scene.reference_robot, order, operations, demo)


def check_joint_names(program: Program, file: Path, scene: Scene) -> None:
    """Raise DataFileError when a `/2` program's joint names of a robot are not the arm
    joints of that robot's URDF in order (a `/1` program names none)."""
    for robot, names in program.joint_names.items():
        expected = robot_joint_limits(scene, robot)
        if tuple(names) != expected.names:
            raise field_error(
                file,
                f"joint_names.{robot}",
                f"the arm joints of {expected.urdf.name} in order ({', '.join(expected.names)})",
                names,
            )


def _checked(scene: Scene, file: Path) -> RobotTrajectory:
    trajectory = read_trajectory_csv(file, list(scene.robots))
    if trajectory.robot not in scene.robots:
        raise DataFileError(
            f"{file}: expected the trajectory of a robot of {scene.root} "
            f"({', '.join(scene.robots)}), found robot '{trajectory.robot}' in its name"
        )
    limits = robot_joint_limits(scene, trajectory.robot)
    if trajectory.joint_names != limits.names:
        raise DataFileError(
            f"{file}, line 1: expected the arm joints of {limits.urdf.name} in order "
            f"({', '.join(limits.names)}), found {', '.join(trajectory.joint_names)}"
        )
    angles = trajectory.positions_rad
    outside = (angles < limits.lower_rad - LIMIT_TOLERANCE_RAD) | (
        angles > limits.upper_rad + LIMIT_TOLERANCE_RAD
    )
    if outside.any():
        row, joint = (int(index) for index in np.argwhere(outside)[0])
        raise DataFileError(
            f"{file}, line {row + 2}, column '{limits.names[joint]}': expected an angle within "
            f"[{limits.lower_rad[joint]:.4f}, {limits.upper_rad[joint]:.4f}] rad, found "
            f"{angles[row, joint]:.4f}"
        )
    return trajectory


def _operation(trajectory: RobotTrajectory, demo: str, file: Path) -> Operation:
    samples = len(trajectory.times_s)
    unknown = np.full((samples, 3), np.nan)
    unknown_turn = np.full((samples, 4), np.nan)
    return Operation(
        kind=KIND,
        robot=trajectory.robot,
        demo=demo,
        segment=None,
        description=f"the joint trajectory of {Path(file).name}",
        times_s=trajectory.times_s,
        positions_m=unknown,
        quaternions_xyzw=unknown_turn,
        joint_positions_rad=trajectory.positions_rad,
        gripper_opening_m=trajectory.gripper_m,
        object_positions_m=unknown,
        object_quaternions_xyzw=unknown_turn,
        phases=[KIND] * samples,
    )
