"""One robot as the planner uses it: validated inverse kinematics of tool poses given in the
reference robot's frame, and the checks a gripper path must pass.

Every solution is checked, never trusted: forward kinematics must put the tool within the
position and orientation tolerances, no arm joint may come near a limit, the gripper's boxes
must stay above the table plane by a margin, and consecutive waypoints may not jump in joint
space (a jump means the arm would swing through another posture between them).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np
import pybullet as p
from scipy.spatial.transform import Rotation

from workbench.geometry import transform_points
from workbench.robotics.gripper import Gripper
from workbench.robotics.kinematics import (
    IKSolution,
    Robot,
    limit_violation,
    refined_ik,
    set_joints,
    solve_ik,
    tool_pose,
    with_opening,
)
from workbench.robotics.settings import Limits

IK_PASSES = 4
HOPELESS_MISS_M = 0.02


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
    table_body: int = field(init=False)
    shoulder_m: np.ndarray = field(init=False)
    reach_m: float = field(init=False)

    def __post_init__(self) -> None:
        self.table_body = _table_body(self.robot.client, self.T_robot_from_ref, self.table_plane)
        self.shoulder_m, self.reach_m = _shoulder_and_reach(self.robot)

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

    def check_gripper_clear(self, T_ref_from_tool: np.ndarray, opening_m: float) -> None:
        """Raise WaypointFailure unless the gripper at the tool pose keeps the table margin: a
        test of the pose alone, before any joint is solved."""
        clearance = self.table_clearance_m(T_ref_from_tool, opening_m)
        if clearance < self.limits.table_margin_m:
            raise WaypointFailure(
                "table collision",
                f"gripper {clearance * 1000:.1f} mm above the table "
                f"(margin {self.limits.table_margin_m * 1000:.1f} mm)",
            )

    def solve(
        self, T_ref_from_tool: np.ndarray, opening_m: float, seed_rad: np.ndarray
    ) -> np.ndarray:
        """All movable joints for a tool pose, from `seed_rad` or else from the start posture;
        raises WaypointFailure naming the check that failed."""
        target = self.T_robot_from_ref @ T_ref_from_tool
        distance = np.linalg.norm(target[:3, 3] - self.shoulder_m)
        if distance > self.reach_m:
            raise WaypointFailure(
                "out of reach",
                f"the tool point is {distance:.3f} m from the shoulder, the arm reaches "
                f"{self.reach_m:.3f} m",
            )
        self.check_gripper_clear(T_ref_from_tool, opening_m)
        if self._reaches(seed_rad, target) and self._limit_failure(seed_rad) is None:
            return self.clear_of_table(seed_rad, opening_m)
        failure = None
        for seed in (seed_rad, self.start_rad, self._facing(target)):
            try:
                return self.clear_of_table(self._solve_from(target, seed), opening_m)
            except WaypointFailure as error:
                failure = failure or error
        raise failure

    def clear_of_table(self, joints_rad: np.ndarray, opening_m: float) -> np.ndarray:
        """`joints_rad` if every link but the fixed ones (the base) keeps the margin from the
        table, else raise WaypointFailure naming the link."""
        set_joints(self.robot, with_opening(self.robot, joints_rad, opening_m))
        near = [
            point
            for point in p.getClosestPoints(
                self.robot.body,
                self.table_body,
                self.limits.table_margin_m,
                physicsClientId=self.robot.client,
            )
            if point[3] not in self.robot.fixed_links
        ]
        if near:
            link = p.getJointInfo(self.robot.body, near[0][3], physicsClientId=self.robot.client)
            raise WaypointFailure(
                "table collision",
                f"{link[12].decode()} {near[0][8] * 1000:.1f} mm from the table "
                f"(margin {self.limits.table_margin_m * 1000:.1f} mm)",
            )
        return joints_rad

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
        distance = float(np.linalg.norm(reached[:3, 3] - target[:3, 3]))
        return self._converged(IKSolution(joints_rad, distance, float(angle)))

    def _converged(self, solution: IKSolution) -> bool:
        """Whether the solution's tool is within the position and angle tolerances."""
        return (
            solution.position_error_m <= self.limits.position_tolerance_m
            and solution.angle_error_deg <= self.limits.angle_tolerance_deg
        )

    def _solve_from(self, target: np.ndarray, seed_rad: np.ndarray) -> np.ndarray:
        """IK repeated from its own answer (a few passes) until FK agrees within tolerance;
        a pass that still misses by centimetres ends the repeats (more will not help), one
        that misses by less is refined by bounded least squares."""
        limits = self.limits
        solution = None
        for _ in range(IK_PASSES):
            start = seed_rad if solution is None else solution.joints_rad
            solution = solve_ik(self.robot, target, start, limits.max_iterations, limits.residual_m)
            if self._converged(solution) or solution.position_error_m > HOPELESS_MISS_M:
                break
        if not self._converged(solution) and solution.position_error_m <= HOPELESS_MISS_M:
            solution = refined_ik(self.robot, target, solution.joints_rad, limits.joint_margin_rad)
        if not self._converged(solution):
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


def _table_body(client: int, T_robot_from_ref: np.ndarray, plane: np.ndarray) -> int:
    """A static slab in `client` whose top face is the table plane, in the robot's frame."""
    normal = T_robot_from_ref[:3, :3] @ plane[:3]
    on_plane = T_robot_from_ref[:3, :3] @ (-plane[3] * plane[:3]) + T_robot_from_ref[:3, 3]
    turn, _ = Rotation.align_vectors([normal], [[0.0, 0.0, 1.0]])
    half_thickness_m = 0.01
    shape = p.createCollisionShape(
        p.GEOM_BOX, halfExtents=[3.0, 3.0, half_thickness_m], physicsClientId=client
    )
    return p.createMultiBody(
        0,
        shape,
        basePosition=(on_plane - normal * half_thickness_m).tolist(),
        baseOrientation=turn.as_quat().tolist(),
        physicsClientId=client,
    )


def _shoulder_and_reach(robot: Robot) -> tuple[np.ndarray, float]:
    """Where the second joint of the chain sits (the shoulder), and an upper bound of how far
    the tool point can be from it: the sum of the distances from joint to joint to the tool
    (each is the same in every posture), plus 1 cm."""
    tool = tool_pose(robot, robot.rest_rad)[:3, 3]
    chain = [robot.joints[i] for i in np.flatnonzero(robot.chain)][1:]
    points = [
        np.array(
            p.getLinkState(
                robot.body, joint, computeForwardKinematics=True, physicsClientId=robot.client
            )[4]
        )
        for joint in chain
    ]
    points.append(tool)
    reach = sum(float(np.linalg.norm(b - a)) for a, b in itertools.pairwise(points))
    return points[0], reach + 0.01
