"""One robot as the planner uses it: validated inverse kinematics of tool poses given in the
reference robot's frame, and the checks a gripper path must pass.

Every solution is checked, never trusted: forward kinematics must put the tool within the
position and orientation tolerances, no arm joint may come near a limit, the gripper's boxes
must stay above the table plane by a margin, and consecutive waypoints may not jump in joint
space (a jump means the arm would swing through another posture between them).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from workbench.geometry import transform_points
from workbench_plugins.bundle.kinematics import Robot, limit_violation, solve_ik, tool_pose
from workbench_plugins.planning.gripper import Gripper
from workbench_plugins.planning.settings import Limits

IK_PASSES = 4


class WaypointFailure(Exception):
    """A waypoint fails a check; `check` names it (IK residual, joint limit, ...)."""

    def __init__(self, check: str, detail: str, waypoint: int = 0) -> None:
        self.check = check
        self.detail = detail
        self.waypoint = waypoint
        self.phase = ""
        super().__init__(check, detail)

    def __str__(self) -> str:
        where = f"waypoint {self.waypoint}" + (f" ({self.phase})" if self.phase else "")
        return f"{self.check} at {where}: {self.detail}"


@dataclass
class Arm:
    """A robot loaded for planning, where calibration put it, with the table it works on.

    `table_plane` is [nx, ny, nz, d] in the reference frame, the normal pointing up.
    """

    name: str
    robot: Robot
    T_ref_from_robot: np.ndarray
    gripper: Gripper
    table_plane: np.ndarray
    limits: Limits

    @property
    def T_robot_from_ref(self) -> np.ndarray:
        return np.linalg.inv(self.T_ref_from_robot)

    @property
    def start_rad(self) -> np.ndarray:
        """The posture the robot starts from: every joint mid-range."""
        return self.robot.rest_rad

    def arm_joints(self, joints_rad: np.ndarray) -> np.ndarray:
        """The joints that move the tool, out of all movable joints."""
        return joints_rad[self.robot.chain]

    def table_clearance_m(self, T_ref_from_tool: np.ndarray, opening_m: float) -> float:
        """The gripper's least height above the table plane at a tool pose."""
        points = transform_points(T_ref_from_tool, self.gripper.points(opening_m))
        return float(np.min(points @ self.table_plane[:3] + self.table_plane[3]))

    def solve(
        self, T_ref_from_tool: np.ndarray, opening_m: float, seed_rad: np.ndarray
    ) -> np.ndarray:
        """All movable joints for a tool pose, from `seed_rad` or else from the start posture;
        raises WaypointFailure naming the check that failed."""
        clearance = self.table_clearance_m(T_ref_from_tool, opening_m)
        if clearance < self.limits.table_margin_m:
            raise WaypointFailure(
                "table collision",
                f"gripper {clearance * 1000:.1f} mm above the table "
                f"(margin {self.limits.table_margin_m * 1000:.1f} mm)",
            )
        target = self.T_robot_from_ref @ T_ref_from_tool
        if self._reaches(seed_rad, target) and self._limit_failure(seed_rad) is None:
            return seed_rad
        failure = None
        for seed in (seed_rad, self.start_rad, self._facing(target)):
            try:
                return self._solve_from(target, seed)
            except WaypointFailure as error:
                failure = failure or error
        raise failure

    def nearest_solution(
        self, T_ref_from_tool: np.ndarray, opening_m: float, seeds_rad: list[np.ndarray]
    ) -> np.ndarray:
        """Of the solutions found from each seed, the one closest to the first seed."""
        solutions, failure = [], None
        for seed in seeds_rad:
            try:
                solutions.append(self.solve(T_ref_from_tool, opening_m, seed))
            except WaypointFailure as error:
                failure = failure or error
        if not solutions:
            raise failure
        return min(solutions, key=lambda q: np.max(np.abs(self.arm_joints(q - seeds_rad[0]))))

    def _facing(self, target: np.ndarray) -> np.ndarray:
        """The start posture with the base joint turned towards the target."""
        seed = self.start_rad.copy()
        seed[0] = np.arctan2(target[1, 3], target[0, 3])
        return seed

    def _reaches(self, joints_rad: np.ndarray, target: np.ndarray) -> bool:
        """Whether FK of `joints_rad` already puts the tool at `target` (robot frame)."""
        reached = tool_pose(self.robot, joints_rad)
        angle = np.degrees(Rotation.from_matrix(reached[:3, :3].T @ target[:3, :3]).magnitude())
        return (
            np.linalg.norm(reached[:3, 3] - target[:3, 3]) <= self.limits.position_tolerance_m
            and angle <= self.limits.angle_tolerance_deg
        )

    def _solve_from(self, target: np.ndarray, seed_rad: np.ndarray) -> np.ndarray:
        """IK repeated from its own answer (a few passes) until FK agrees within tolerance."""
        limits = self.limits
        solution = None
        for _ in range(IK_PASSES):
            start = seed_rad if solution is None else solution.joints_rad
            solution = solve_ik(self.robot, target, start, limits.max_iterations, limits.residual_m)
            if (
                solution.position_error_m <= limits.position_tolerance_m
                and solution.angle_error_deg <= limits.angle_tolerance_deg
            ):
                break
        else:
            raise WaypointFailure(
                "IK residual",
                f"FK misses by {solution.position_error_m * 1000:.2f} mm and "
                f"{solution.angle_error_deg:.2f} deg at {np.round(target[:3, 3], 3).tolist()} "
                "(robot frame)",
            )
        failure = self._limit_failure(solution.joints_rad)
        if failure is not None:
            raise failure
        return solution.joints_rad

    def _limit_failure(self, joints_rad: np.ndarray) -> WaypointFailure | None:
        """A joint-limit failure when a joint is within the margin of a limit, else None."""
        joint = limit_violation(self.robot, joints_rad, self.limits.joint_margin_rad)
        if joint is None:
            return None
        return WaypointFailure(
            "joint limit",
            f"{self.robot.joint_names[joint]} at {joints_rad[joint]:.3f} rad, limits "
            f"[{self.robot.lower_rad[joint]:.3f}, {self.robot.upper_rad[joint]:.3f}]",
        )

    def follow(
        self,
        T_ref_from_tool: np.ndarray,
        openings_m: np.ndarray,
        seed_rad: np.ndarray,
        hints_rad: list[np.ndarray | None] | None = None,
    ) -> np.ndarray:
        """Joints [K, n] for tool poses [K, 4, 4], each seeded from its hint where there is
        one, else from the previous; raises WaypointFailure with the index of the first
        waypoint that fails."""
        joints = []
        previous = seed_rad
        hints = hints_rad or [None] * len(T_ref_from_tool)
        for index, (pose, opening) in enumerate(zip(T_ref_from_tool, openings_m, strict=True)):
            seed = previous if hints[index] is None else hints[index]
            try:
                solution = self.solve(pose, float(opening), seed)
            except WaypointFailure as error:
                error.waypoint = index
                raise
            step = np.max(np.abs(self.arm_joints(solution - previous)))
            if joints and step > self.limits.max_joint_step_rad:
                raise WaypointFailure(
                    "joint jump",
                    f"a joint moves {step:.2f} rad from the previous waypoint "
                    f"(at most {self.limits.max_joint_step_rad} rad)",
                    index,
                )
            joints.append(solution)
            previous = solution
        return np.array(joints)
