"""The parallel gripper as the planner sees it: its span, its shape as boxes, and box grasps.

Everything is in the tool frame (the grasp point between the fingertips): z is the approach
direction (from the hand towards the fingertips), y the closing axis, x = y cross z. The
shape comes from the robot's URDF: its palm and finger collision meshes enclosed in boxes.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import trimesh

from workbench.geometry import transform_from_rotation_translation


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


@dataclass(frozen=True)
class GripperLinks:
    """Which URDF links make the gripper: the palm, the finger that opens towards +y, and the
    tool (grasp) frame, all children of the palm link."""

    palm: str = "panda_hand"
    finger: str = "panda_leftfinger"
    tool: str = "panda_grasptarget"


@cache
def gripper_from_urdf(urdf: Path, links: GripperLinks = GripperLinks()) -> Gripper:
    """The gripper of a robot URDF: its palm's and finger's collision meshes (read with trimesh)
    enclosed in boxes, placed in the tool frame; the span from the finger joint's limit."""
    root = ElementTree.parse(urdf).getroot()
    tool_joint = _joint_to(root, links.tool)
    finger_joint = _joint_to(root, links.finger)
    tool_offset = _origin(tool_joint)
    palm_lower, palm_upper = _mesh_bounds(root, links.palm, urdf.parent)
    finger_lower, finger_upper = _mesh_bounds(root, links.finger, urdf.parent)
    finger_offset = _origin(finger_joint)
    return Gripper(
        palm=Box(tuple(palm_lower - tool_offset), tuple(palm_upper - tool_offset)),
        finger=Box(
            tuple(finger_lower + finger_offset - tool_offset),
            tuple(finger_upper + finger_offset - tool_offset),
        ),
        max_opening_m=2 * float(finger_joint.find("limit").get("upper")),
    )


def _joint_to(root: ElementTree.Element, child: str) -> ElementTree.Element:
    for joint in root.iter("joint"):
        if joint.find("child").get("link") == child:
            return joint
    raise ValueError(f"the URDF has no joint to the link {child!r}")


def _origin(element: ElementTree.Element) -> np.ndarray:
    origin = element.find("origin")
    return np.zeros(3) if origin is None else np.array(origin.get("xyz", "0 0 0").split(), float)


def _mesh_bounds(
    root: ElementTree.Element, link: str, folder: Path
) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper corners of a link's collision mesh, in the link frame."""
    for element in root.iter("link"):
        if element.get("name") == link:
            mesh = element.find("collision/geometry/mesh")
            path = folder / mesh.get("filename").removeprefix("package://")
            bounds = trimesh.load(path, force="mesh").bounds + _origin(element.find("collision"))
            return bounds[0], bounds[1]
    raise ValueError(f"the URDF has no link {link!r}")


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
