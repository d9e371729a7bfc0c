"""Exports of a program that a robot cell loads: per robot a joint-trajectory CSV, and per
robot and operation a ROS 2 `trajectory_msgs/msg/JointTrajectory`, as YAML and in a rosbag2.
Formats in docs/planning.md ("Exports")."""

from workbench.exports.program import robot_trajectories, timed_program, write_exports
from workbench.exports.ros import read_rosbag, write_rosbag, write_yaml
from workbench.model.joint_trajectory import (
    RobotTrajectory,
    read_trajectory_csv,
    trajectory_csv_name,
    write_trajectory_csv,
)

__all__ = [
    "RobotTrajectory",
    "read_rosbag",
    "read_trajectory_csv",
    "robot_trajectories",
    "timed_program",
    "trajectory_csv_name",
    "write_exports",
    "write_rosbag",
    "write_trajectory_csv",
    "write_yaml",
]
