"""The parallel gripper as the planner sees it: its span, its shape as boxes, and box grasps.

Everything is in the tool frame (the grasp point between the fingertips): z is the approach
direction (from the hand towards the fingertips), y the closing axis, x = y cross z. The
shape comes from the robot's URDF and its gripper spec (the scene's `[[robots]] gripper`):
the palm and finger collision meshes enclosed in boxes.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pybullet as p
import trimesh

from workbench.geometry import transform_from_rotation_translation, transform_points
from workbench.robotics.kinematics import Robot, link_pose, load_robot, tool_pose, with_opening
from workbench.scene.specs import PANDA_GRIPPER, GripperSpec


@dataclass(frozen=True)
class Box:
    """An axis-aligned box in the tool frame, by its lower and upper corners (m)."""

    lower_m: tuple[float, float, float]
    upper_m: tuple[float, float, float]

    def corners(self) -> np.ndarray:
        """Its 8 corners [8, 3]."""
        return np.array(list(itertools.product(*zip(self.lower_m, self.upper_m, strict=True))))


@dataclass(frozen=True)
class Gripper:
    """A two-finger parallel gripper: the palm box, one finger box (the +y finger, fully
    closed; the other is its mirror image), and the largest distance between the fingers."""

    palm: Box
    finger: Box
    max_opening_m: float

    def points(self, opening_m: float) -> np.ndarray:
        """Corners [N, 3] of the palm and both fingers at an opening, tool frame."""
        finger = self.finger.corners() + np.array([0.0, opening_m / 2, 0.0])
        mirrored = finger * [1.0, -1.0, 1.0]
        return np.vstack([self.palm.corners(), finger, mirrored])

    @property
    def finger_half_thickness_m(self) -> float:
        """Half the fingers' thickness along the tool x axis (the pushing face's offset)."""
        return (self.finger.upper_m[0] - self.finger.lower_m[0]) / 2

    @property
    def fingertip_m(self) -> float:
        """How far the fingertips reach past the tool point along the approach axis."""
        return self.finger.upper_m[2]


@cache
def gripper_from_urdf(urdf: Path, spec: GripperSpec = PANDA_GRIPPER) -> Gripper:
    """The gripper of a robot URDF as `spec` names its parts: the palm's and finger's
    collision meshes (read with trimesh) enclosed in boxes in the tool frame, the fingers
    closed (forward kinematics in a private PyBullet client); the span is the spec's."""
    client = p.connect(p.DIRECT)
    try:
        robot = load_robot(client, urdf, spec)
        links = {name: index for index, name in enumerate(_link_names(robot))}
        T_base_from_tool = tool_pose(robot, with_opening(robot, np.zeros(len(robot.joints)), 0.0))
        T_tool_from_base = np.linalg.inv(T_base_from_tool)
        palm, finger = (
            _box(_mesh_corners(urdf, link), T_tool_from_base @ link_pose(robot, links[link]))
            for link in (spec.hand_link, spec.finger_link)
        )
    finally:
        p.disconnect(client)
    return Gripper(palm=palm, finger=finger, max_opening_m=spec.max_opening_m)


def _link_names(robot: Robot) -> list[str]:
    count = p.getNumJoints(robot.body, physicsClientId=robot.client)
    return [
        p.getJointInfo(robot.body, j, physicsClientId=robot.client)[12].decode()
        for j in range(count)
    ]


def _box(corners: np.ndarray, T_tool_from_link: np.ndarray) -> Box:
    """The axis-aligned box (tool frame) enclosing link-frame corners [8, 3]."""
    points = transform_points(T_tool_from_link, corners)
    return Box(tuple(points.min(axis=0)), tuple(points.max(axis=0)))


def _mesh_corners(urdf: Path, link: str) -> np.ndarray:
    """The corners [8, 3] of the box enclosing a link's collision mesh, in the link frame."""
    root = ElementTree.parse(urdf).getroot()
    for element in root.iter("link"):
        if element.get("name") == link:
            collision = element.find("collision")
            mesh = collision.find("geometry/mesh")
            path = urdf.parent / mesh.get("filename").removeprefix("package://")
            bounds = trimesh.load(path, force="mesh").bounds + _origin(collision)
            return Box(tuple(bounds[0]), tuple(bounds[1])).corners()
    raise ValueError(f"the URDF has no link {link!r}")


def _origin(element: ElementTree.Element) -> np.ndarray:
    origin = element.find("origin")
    return np.zeros(3) if origin is None else np.array(origin.get("xyz", "0 0 0").split(), float)


@dataclass(frozen=True)
class Grasp:
    """A way to hold a box: the tool pose in the object frame and the faces' distance."""

    name: str
    T_object_from_tool: np.ndarray
    width_m: float
    through_edge: bool = False


def box_grasps(
    size_m: np.ndarray, gripper: Gripper, clearance_m: float, depth_m: float
) -> list[Grasp]:
    """Every grasp of a box by a pair of opposite faces the gripper can span.

    The closing axis is normal to the pair. The gripper comes from one of eight directions
    across it: through one of the four other faces, or through one of the four edges between
    them, at 45 degrees to both. The tool point sits `depth_m` inside the box from where the
    approach line through the centre leaves it (never past the centre). Each grasp comes
    twice, the fingers swapped.
    """
    half = np.asarray(size_m) / 2
    grasps = []
    for closing in range(3):
        if size_m[closing] + 2 * clearance_m > gripper.max_opening_m:
            continue
        first, second = (axis for axis in range(3) if axis != closing)
        for step in range(8):
            angle = step * np.pi / 4
            outward = np.cos(angle) * np.eye(3)[first] + np.sin(angle) * np.eye(3)[second]
            outward = np.round(outward, 12)
            exit_m = min(half[a] / abs(outward[a]) for a in (first, second) if outward[a] != 0)
            position = outward * max(exit_m - depth_m, 0.0)
            for swapped in (False, True):
                y = np.eye(3)[closing] * (-1.0 if swapped else 1.0)
                z = -outward / np.linalg.norm(outward)
                rotation = np.column_stack([np.cross(y, z), y, z])
                name = f"close {'xyz'[closing]}, from {_direction_name(outward)}"
                grasps.append(
                    Grasp(
                        name + (", turned" if swapped else ""),
                        transform_from_rotation_translation(rotation, position),
                        float(size_m[closing]),
                        through_edge=step % 2 == 1,
                    )
                )
    return grasps


def _direction_name(direction: np.ndarray) -> str:
    """E.g. '+z' for a face normal, '+z-y' for the edge between two faces."""
    return "".join(
        f"{'+' if direction[axis] > 0 else '-'}{'xyz'[axis]}"
        for axis in np.argsort(-np.abs(direction), kind="stable")
        if abs(direction[axis]) > 1e-9
    )
