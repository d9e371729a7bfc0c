"""The program the planning stage writes: the plan time-parameterised against its robots'
joint limits, with their joint names and velocities, and the exports beside it."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from workbench.exports.ros import write_rosbag, write_yaml
from workbench.model import Plan, Program
from workbench.model.joint_trajectory import (
    RobotTrajectory,
    trajectory_csv_name,
    write_trajectory_csv,
)
from workbench.robotics.timing import joint_velocities, robot_motion_limits, time_parameterised
from workbench.scene import Scene

ROSBAG_FOLDER = "rosbag2"


def yaml_name(robot: str) -> str:
    """The file name of a robot's JointTrajectory messages as YAML."""
    return f"joint_trajectory_{robot}.yaml"


def timed_program(scene: Scene, demo: str, plan: Plan) -> Program:
    """The program of `plan`: its times stretched to keep every joint within the velocity and
    acceleration limits of its robot (workbench.robotics.timing), its robots' joint names,
    and per waypoint the joint velocities along each robot's whole trajectory."""
    robots = [robot for robot in plan.robots if any(op.robot == robot for op in plan.operations)]
    limits = {robot: robot_motion_limits(scene, robot) for robot in robots}
    timed = time_parameterised(plan, limits)
    velocities = [np.zeros_like(op.joint_positions_rad) for op in timed.operations]
    for robot in robots:
        indices = [k for k, op in enumerate(timed.operations) if op.robot == robot]
        ops = [timed.operations[k] for k in indices]
        times = np.concatenate([op.times_s for op in ops])
        along = joint_velocities(times, np.concatenate([op.joint_positions_rad for op in ops]))
        splits = np.cumsum([len(op.times_s) for op in ops])[:-1]
        for k, part in zip(indices, np.split(along, splits), strict=True):
            velocities[k] = part
    names = {robot: list(limits[robot].names) for robot in robots}
    return Program(scene.root, demo, timed, names, velocities)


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


def write_exports(program: Program, folder: Path) -> None:
    """Write program.json (and program.txt) into a demonstration's folder and, beside it, per
    robot the trajectory CSV and the YAML messages, and the rosbag2 of every robot's."""
    program.save(folder / "program.json")
    for robot, trajectory in robot_trajectories(program).items():
        write_trajectory_csv(trajectory, folder / trajectory_csv_name(robot))
        write_yaml(program, robot, folder / yaml_name(robot))
    write_rosbag(program, folder / ROSBAG_FOLDER)
