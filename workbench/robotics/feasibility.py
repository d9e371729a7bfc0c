"""Can a robot follow a demonstrated object path with a top-down grasp?

Along the path (subsampled), the gripper is placed above the object's centre, its z axis
pointing down, its yaw following the object's yaw about the vertical; each such grasp must be
reached by validated inverse kinematics (position and orientation checked by FK), with no
joint near a limit and Yoshikawa's manipulability above a threshold.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType

import numpy as np
import pybullet as p
from scipy.spatial.transform import Rotation

from workbench.geometry import matrix_from_pose, transform_points
from workbench.model import PosePath
from workbench.robotics.kinematics import (
    IKSolution,
    Robot,
    limit_violation,
    load_robot,
    manipulability,
    solve_ik,
)
from workbench.robotics.limits import FeasibilityLimits
from workbench.scene.specs import PANDA_GRIPPER, GripperSpec
from workbench.trajectory.align import spaced_indices

TOP_DOWN = np.diag([1.0, -1.0, -1.0])
"""The gripper's orientation at zero yaw: x along the base's x, z pointing down."""


@dataclass(frozen=True)
class PathCheck:
    """The verdict of one robot on one path; `min_manipulability` is over the samples solved."""

    robot: str
    feasible: bool
    reason: str
    min_manipulability: float
    samples: int


def grasp_yaw_rad(quaternions_xyzw: np.ndarray, T_robot_from_ref: np.ndarray) -> np.ndarray:
    """The top-down grasp's yaw [F] in the robot's frame: the object's x axis heading, modulo
    180 degrees (the gripper is symmetric), kept continuous along the path."""
    rotations = Rotation.from_matrix(T_robot_from_ref[:3, :3]) * Rotation.from_quat(
        quaternions_xyzw
    )
    x_axes = rotations.apply([1.0, 0.0, 0.0])
    yaw = np.arctan2(x_axes[:, 1], x_axes[:, 0])
    return np.unwrap((yaw + np.pi / 2) % np.pi - np.pi / 2, period=np.pi)


def top_down_grasps(
    positions_m: np.ndarray, yaw_rad: np.ndarray, T_robot_from_ref: np.ndarray
) -> np.ndarray:
    """4x4 gripper poses [F, 4, 4] in the robot's frame: the tool point at the object's centre
    (reference frame positions [F, 3]), z pointing down, turned by `yaw_rad` [F]."""
    grasps = np.tile(np.eye(4), (len(yaw_rad), 1, 1))
    grasps[:, :3, :3] = Rotation.from_euler("z", yaw_rad[:, None]).as_matrix() @ TOP_DOWN
    grasps[:, :3, 3] = transform_points(T_robot_from_ref, positions_m)
    return grasps


class FeasibilityChecker:
    """Checks paths against robots in one PyBullet DIRECT client, open while in a `with` block.

    `robots` maps a robot name to its URDF and T_ref_from_robot; they are tried in order.
    `grippers` gives a robot's gripper and tool (absent: the Panda's).
    """

    def __init__(
        self,
        robots: Mapping[str, tuple[Path, np.ndarray]],
        limits: FeasibilityLimits,
        grippers: Mapping[str, GripperSpec] | None = None,
    ) -> None:
        self.robots = dict(robots)
        self.limits = limits
        self.grippers = dict(grippers or {})
        self._client: int | None = None
        self._loaded: dict[str, Robot] = {}

    def __enter__(self) -> FeasibilityChecker:
        self._client = p.connect(p.DIRECT)
        try:
            self._loaded = {
                name: load_robot(self._client, urdf, self.grippers.get(name, PANDA_GRIPPER))
                for name, (urdf, _) in self.robots.items()
            }
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        p.disconnect(self._client)
        self._client = None
        self._loaded = {}

    def check(self, poses: PosePath, tool_path: bool = False) -> list[PathCheck]:
        """Each robot's verdict in turn, up to and including the first that can follow `poses`:
        an object path held by a top-down grasp, or (`tool_path`) the gripper's own poses."""
        checks = []
        for name in self.robots:
            checks.append(self.check_robot(name, poses, tool_path))
            if checks[-1].feasible:
                break
        return checks

    def check_robot(self, name: str, poses: PosePath, tool_path: bool = False) -> PathCheck:
        """Whether robot `name` can follow `poses` (as in `check`); the reason names the check
        and frame."""
        valid = np.flatnonzero(
            poses.valid
            & np.all(np.isfinite(poses.positions_m), axis=1)
            & np.all(np.isfinite(poses.quaternions_xyzw), axis=1)
        )
        if len(valid) == 0:
            return PathCheck(name, False, "no valid pose", float("nan"), 0)
        T_robot_from_ref = np.linalg.inv(self.robots[name][1])
        if tool_path:
            tools = matrix_from_pose(poses.positions_m[valid], poses.quaternions_xyzw[valid])
            grasps = T_robot_from_ref @ tools
            turns = grasps[:, :3, 1:3].reshape(len(grasps), 6)  # y, z axes: chords ~ angles
        else:
            yaw = grasp_yaw_rad(poses.quaternions_xyzw[valid], T_robot_from_ref)
            grasps = top_down_grasps(poses.positions_m[valid], yaw, T_robot_from_ref)
            turns = yaw[:, None]
        taken = spaced_indices(
            [(grasps[:, :3, 3], self.limits.step_m), (turns, np.radians(self.limits.step_deg))]
        )
        return self._follow(name, grasps, poses.frames[valid], taken)

    def _follow(
        self, name: str, grasps: np.ndarray, frames: np.ndarray, taken: np.ndarray
    ) -> PathCheck:
        """Solve the grasps at indices `taken` in turn, each seeded by the last."""
        robot = self._loaded[name]
        seed = robot.rest_rad
        lowest = float("inf")
        for index in taken:
            frame = int(frames[index])
            joints, failure = self._solve(robot, grasps[index], seed, frame)
            if failure is None:
                index_value = manipulability(robot, joints)
                lowest = min(lowest, index_value)
                if index_value < self.limits.min_manipulability:
                    failure = (
                        f"manipulability at frame {frame}: {index_value:.4f} "
                        f"< {self.limits.min_manipulability:g}"
                    )
            if failure is not None:
                return PathCheck(name, False, failure, lowest, len(taken))
            seed = joints
        return PathCheck(name, True, "", lowest, len(taken))

    def _solve(
        self, robot: Robot, grasp: np.ndarray, seed: np.ndarray, frame: int
    ) -> tuple[np.ndarray, str | None]:
        """Joint angles for one grasp, from `seed`, else from the rest posture; and, when both
        fail, what failed from `seed`."""
        failures = []
        starts = [seed] if np.array_equal(seed, robot.rest_rad) else [seed, robot.rest_rad]
        for start in starts:
            solution = solve_ik(
                robot, grasp, start, self.limits.max_iterations, self.limits.residual_m
            )
            failure = self._failure(robot, solution, frame)
            if failure is None:
                return solution.joints_rad, None
            failures.append(failure)
        return seed, failures[0]

    def _failure(self, robot: Robot, solution: IKSolution, frame: int) -> str | None:
        """Why an IK solution is not acceptable (IK missed, joint limit), or None."""
        limits = self.limits
        if (
            solution.position_error_m > limits.position_tolerance_m
            or solution.angle_error_deg > limits.angle_tolerance_deg
        ):
            return (
                f"IK at frame {frame}: missed by {solution.position_error_m * 1000:.1f} mm, "
                f"{solution.angle_error_deg:.2f} deg"
            )
        joints = solution.joints_rad
        joint = limit_violation(robot, joints, limits.joint_margin_rad)
        if joint is None:
            return None
        return (
            f"joint limit at frame {frame}: {robot.joint_names[joint]} at {joints[joint]:.3f} rad, "
            f"limits [{robot.lower_rad[joint]:.3f}, {robot.upper_rad[joint]:.3f}]"
        )
