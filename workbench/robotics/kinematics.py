"""Robot kinematics in PyBullet: load an arm, validated inverse kinematics, FK, manipulability.

`load_robot` loads an arm into a PyBullet client that the caller opened (DIRECT mode) and will
close; the other functions take the `Robot` it returns. Poses are 4x4 transforms in the robot's
own base frame (metres). The tool is the grasp frame the robot's gripper spec names: a link,
with an offset along its z axis.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet as p
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from workbench.geometry import transform_from_rotation_translation
from workbench.scene.specs import PANDA_GRIPPER, GripperSpec


@dataclass(frozen=True)
class Robot:
    """An arm loaded at the identity base of a PyBullet client.

    `joints` are the movable joints in PyBullet's degree-of-freedom order (the order of IK
    solutions), the gripper's finger joints among them (`fingers`: their places in `joints`,
    in the gripper spec's order); `chain` marks those that move the tool; limits and rest
    posture in radians. `fixed_links` are the links no joint moves (-1: the root).
    """

    client: int
    body: int
    tool_link: int
    T_link_from_tool: np.ndarray
    joints: tuple[int, ...]
    joint_names: tuple[str, ...]
    chain: np.ndarray
    lower_rad: np.ndarray
    upper_rad: np.ndarray
    rest_rad: np.ndarray
    gripper: GripperSpec
    fingers: np.ndarray
    fixed_links: frozenset[int]


@dataclass(frozen=True)
class IKSolution:
    """Joint angles (radians) for a tool pose, and how far FK puts the tool from the target."""

    joints_rad: np.ndarray
    position_error_m: float
    angle_error_deg: float


def _find_link(client: int, body: int, name: str) -> int:
    """The index of the link `name` of a loaded body; ValueError when it has none."""
    links = {
        p.getJointInfo(body, j, physicsClientId=client)[12].decode(): j
        for j in range(p.getNumJoints(body, physicsClientId=client))
    }
    if name not in links:
        raise ValueError(f"robot has no link {name!r} (links: {sorted(links)})")
    return links[name]


def _ancestors(client: int, body: int, link: int) -> set[int]:
    chain = set()
    while link >= 0:
        chain.add(link)
        link = p.getJointInfo(body, link, physicsClientId=client)[16]
    return chain


def load_robot(client: int, urdf: Path, gripper: GripperSpec = PANDA_GRIPPER) -> Robot:
    """Load `urdf` with a fixed base at the origin, its tool where `gripper` says; the rest
    posture is mid-range."""
    body = p.loadURDF(str(urdf), useFixedBase=True, physicsClientId=client)
    tool_link, offset_m = _find_link(client, body, gripper.tool_link), gripper.tool_offset_m
    infos = [
        p.getJointInfo(body, j, physicsClientId=client)
        for j in range(p.getNumJoints(body, physicsClientId=client))
    ]
    movable = [info for info in infos if info[2] != p.JOINT_FIXED]
    names = [info[1].decode() for info in movable]
    moving_tool = _ancestors(client, body, tool_link)
    lower = np.array([info[8] for info in movable])
    upper = np.array([info[9] for info in movable])
    return Robot(
        client=client,
        body=body,
        tool_link=tool_link,
        T_link_from_tool=transform_from_rotation_translation(np.eye(3), [0.0, 0.0, offset_m]),
        joints=tuple(info[0] for info in movable),
        joint_names=tuple(names),
        chain=np.array([info[0] in moving_tool for info in movable]),
        lower_rad=lower,
        upper_rad=upper,
        rest_rad=(lower + upper) / 2,
        gripper=gripper,
        fingers=np.array([names.index(name) for name in gripper.finger_joints], dtype=int),
        fixed_links=fixed_links(client, body),
    )


def fixed_links(client: int, body: int) -> frozenset[int]:
    """The links of a loaded body that no joint moves: the root (-1) and those fixed to it."""
    count = p.getNumJoints(body, physicsClientId=client)
    moved = {
        j
        for j in range(count)
        if p.getJointInfo(body, j, physicsClientId=client)[2] != p.JOINT_FIXED
    }
    return frozenset({-1} | {j for j in range(count) if not _ancestors(client, body, j) & moved})


def with_opening(robot: Robot, joints_rad: np.ndarray, opening_m: float) -> np.ndarray:
    """`joints_rad` with the finger joints set for a distance between the fingers (m)."""
    posture = np.array(joints_rad, dtype=float)
    posture[robot.fingers] = robot.gripper.finger_positions(opening_m)
    return posture


def set_joints(robot: Robot, joints_rad: np.ndarray) -> None:
    """Put the robot at `joints_rad` (one angle per movable joint)."""
    for joint, angle in zip(robot.joints, joints_rad, strict=True):
        p.resetJointState(robot.body, joint, float(angle), physicsClientId=robot.client)


def link_pose(robot: Robot, link: int) -> np.ndarray:
    """The 4x4 pose of a link's frame in the base frame, as the joints stand now."""
    state = p.getLinkState(
        robot.body, link, computeForwardKinematics=True, physicsClientId=robot.client
    )
    return transform_from_rotation_translation(Rotation.from_quat(state[5]).as_matrix(), state[4])


def tool_pose(robot: Robot, joints_rad: np.ndarray) -> np.ndarray:
    """Forward kinematics: the 4x4 tool pose in the robot's base frame at `joints_rad`."""
    set_joints(robot, joints_rad)
    return link_pose(robot, robot.tool_link) @ robot.T_link_from_tool


def _ik_pass(robot: Robot, T_link: np.ndarray, seed_rad: np.ndarray, settings: dict) -> np.ndarray:
    set_joints(robot, seed_rad)
    return np.array(
        p.calculateInverseKinematics(
            robot.body,
            robot.tool_link,
            T_link[:3, 3].tolist(),
            targetOrientation=Rotation.from_matrix(T_link[:3, :3]).as_quat().tolist(),
            physicsClientId=robot.client,
            **settings,
        )
    )


def solve_ik(
    robot: Robot,
    T_robot_from_tool: np.ndarray,
    seed_rad: np.ndarray,
    max_iterations: int = 200,
    residual_m: float = 1e-5,
) -> IKSolution:
    """Joint angles for the 4x4 tool pose, starting from `seed_rad`, checked by FK.

    A null-space pass (joint limits, pulled towards the rest posture) picks the posture; a plain
    damped least-squares pass from there removes the millimetres the null-space pull leaves.
    """
    T_link = T_robot_from_tool @ np.linalg.inv(robot.T_link_from_tool)
    iterations = {"maxNumIterations": max_iterations, "residualThreshold": residual_m}
    posture = _ik_pass(
        robot,
        T_link,
        seed_rad,
        {
            "lowerLimits": robot.lower_rad.tolist(),
            "upperLimits": robot.upper_rad.tolist(),
            "jointRanges": (robot.upper_rad - robot.lower_rad).tolist(),
            "restPoses": robot.rest_rad.tolist(),
            **iterations,
        },
    )
    solution = _ik_pass(robot, T_link, posture, iterations)
    reached = tool_pose(robot, solution)
    relative = reached[:3, :3].T @ T_robot_from_tool[:3, :3]
    return IKSolution(
        joints_rad=solution,
        position_error_m=float(np.linalg.norm(reached[:3, 3] - T_robot_from_tool[:3, 3])),
        angle_error_deg=float(np.degrees(Rotation.from_matrix(relative).magnitude())),
    )


def refined_ik(
    robot: Robot, T_robot_from_tool: np.ndarray, start_rad: np.ndarray, margin_rad: float
) -> IKSolution:
    """The joints near `start_rad` that put the tool at the 4x4 pose, by bounded least
    squares on the chain's joints (position in mm, orientation in degrees; the other joints
    held), each kept twice `margin_rad` inside its limits (so that a solution on that bound
    still keeps the margin): for where PyBullet's damped least squares stalls a millimetre
    short."""
    chain = np.flatnonzero(robot.chain)
    lower, upper = robot.lower_rad[chain] + 2 * margin_rad, robot.upper_rad[chain] - 2 * margin_rad
    joints = np.array(start_rad, dtype=float)

    def miss(angles: np.ndarray) -> np.ndarray:
        joints[chain] = angles
        reached = tool_pose(robot, joints)
        turn = Rotation.from_matrix(reached[:3, :3].T @ T_robot_from_tool[:3, :3]).as_rotvec()
        return np.r_[1000 * (reached[:3, 3] - T_robot_from_tool[:3, 3]), np.degrees(turn)]

    begin = np.clip(joints[chain], lower, upper)
    fitted = least_squares(miss, begin, bounds=(lower, upper), diff_step=1e-4, max_nfev=200)
    joints[chain] = fitted.x
    error = miss(fitted.x)
    return IKSolution(
        joints_rad=joints.copy(),
        position_error_m=float(np.linalg.norm(error[:3]) / 1000),
        angle_error_deg=float(np.linalg.norm(error[3:])),
    )


def limit_violation(robot: Robot, joints_rad: np.ndarray, margin_rad: float) -> int | None:
    """The index (into `robot.joints`) of the first joint within `margin_rad` of a limit."""
    outside = (joints_rad < robot.lower_rad + margin_rad) | (
        joints_rad > robot.upper_rad - margin_rad
    )
    hits = np.flatnonzero(outside & robot.chain)
    return int(hits[0]) if len(hits) else None


def jacobian(robot: Robot, joints_rad: np.ndarray) -> np.ndarray:
    """The 6 x n Jacobian (linear rows, then angular) of the tool point over the chain joints."""
    zeros = [0.0] * len(robot.joints)
    linear, angular = p.calculateJacobian(
        robot.body,
        robot.tool_link,
        robot.T_link_from_tool[:3, 3].tolist(),
        [float(angle) for angle in joints_rad],
        zeros,
        zeros,
        physicsClientId=robot.client,
    )
    return np.vstack([linear, angular])[:, robot.chain]


def manipulability(robot: Robot, joints_rad: np.ndarray) -> float:
    """Yoshikawa's index sqrt(det(J J^T)) of the 6 x n tool Jacobian at `joints_rad`."""
    matrix = jacobian(robot, joints_rad)
    return float(np.sqrt(max(np.linalg.det(matrix @ matrix.T), 0.0)))
