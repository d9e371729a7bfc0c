"""The arm joints' limits as a robot's URDF declares them, and a program checked against the
scene it names before it is replayed: its demonstration and robots exist there, and every
joint angle is within the limits of its robot's URDF. The URDF is read by
`workbench.urdf.read_urdf`, as the scene loader reads it: no simulator is loaded."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from workbench.errors import DataFileError
from workbench.model.program import Program, field_error
from workbench.scene import Scene
from workbench.urdf import ARM_JOINT_TYPES, UrdfError, UrdfJoint, read_urdf

LIMIT_TOLERANCE_RAD = 1e-3
"""How far a program's joint angle may lie beyond its URDF limit (rounding in a file)."""


@dataclass(frozen=True)
class JointLimits:
    """The arm joints of a URDF in its order (revolute and continuous: the joints a
    program's `joints` hold) and their limits in radians (infinite where none is declared:
    a continuous joint)."""

    urdf: Path
    names: tuple[str, ...]
    lower_rad: np.ndarray
    upper_rad: np.ndarray


def _limits(joint: UrdfJoint) -> tuple[float, float]:
    if joint.type == "continuous" or joint.limit is None:
        return -np.inf, np.inf
    lower, upper = joint.limit
    if math.isnan(lower) or math.isnan(upper):
        raise ValueError(f"joint '{joint.name}' has a limit that is not a number")
    return (lower, upper) if lower <= upper else (-np.inf, np.inf)


def urdf_joint_limits(urdf: Path, fingers: Sequence[str] = ()) -> JointLimits:
    """The arm joints' names and limits of `urdf`: its revolute and continuous joints but the
    gripper's `fingers` (a linkage gripper's knuckles are revolute too); DataFileError when it
    is not a URDF."""
    try:
        joints = [
            joint
            for joint in read_urdf(urdf).joints
            if joint.type in ARM_JOINT_TYPES and joint.name not in fingers
        ]
        limits = np.array([_limits(joint) for joint in joints], float).reshape(-1, 2)
    except (UrdfError, ValueError) as error:
        raise DataFileError(f"{urdf}: not a readable URDF ({error})") from None
    names = tuple(joint.name for joint in joints)
    return JointLimits(Path(urdf), names, limits[:, 0], limits[:, 1])


def robot_joint_limits(scene: Scene, robot: str) -> JointLimits:
    """The arm joints' names and limits of one of the scene's robots."""
    spec = scene.robots[robot]
    return urdf_joint_limits(spec.urdf, spec.gripper.finger_joints)


def check_program_for_scene(
    program: Program, file: Path, scene: Scene, tolerance_rad: float = LIMIT_TOLERANCE_RAD
) -> None:
    """Raise DataFileError (naming `file` and the field) when the program's demonstration or
    one of its robots is not in `scene`, or a waypoint's joints do not fit its robot's URDF:
    one angle per arm joint, each within the joint's limits (give or take `tolerance_rad`)."""
    if program.demo not in scene.demonstrations:
        found = ", ".join(scene.demonstrations)
        raise field_error(file, "demo", f"a demonstration of {scene.root} ({found})", program.demo)
    for k, robot in enumerate(program.plan.robots):
        if robot not in scene.robots:
            expected = f"a robot of {scene.root} ({', '.join(scene.robots)})"
            raise field_error(file, f"robots[{k}]", expected, robot)
    limits = {robot: robot_joint_limits(scene, robot) for robot in program.plan.robots}
    for k, operation in enumerate(program.plan.operations):
        _check_joints(
            operation.joint_positions_rad, limits[operation.robot], file, k, tolerance_rad
        )


def _check_joints(
    joints_rad: np.ndarray, limits: JointLimits, file: Path, operation: int, tolerance_rad: float
) -> None:
    path, model = f"operations[{operation}].waypoints", limits.urdf.name
    if joints_rad.shape[1] != len(limits.names):
        expected = f"{len(limits.names)} angles, one per arm joint of {model} ({limits.names})"
        raise field_error(file, f"{path}[0].joints", expected, joints_rad[0].tolist())
    outside = (joints_rad < limits.lower_rad - tolerance_rad) | (
        joints_rad > limits.upper_rad + tolerance_rad
    )
    if outside.any():
        waypoint, joint = (int(index) for index in np.argwhere(outside)[0])
        expected = (
            f"an angle within the limits of {limits.names[joint]} in {model}, "
            f"[{limits.lower_rad[joint]:.4f}, {limits.upper_rad[joint]:.4f}] rad"
        )
        found = round(float(joints_rad[waypoint, joint]), 4)
        raise field_error(file, f"{path}[{waypoint}].joints[{joint}]", expected, found)
