"""The parallel gripper as the planner sees it: its span, its shape as boxes, and box grasps.

Everything is in the tool frame (the grasp point between the fingertips): z is the approach
direction (from the hand towards the fingertips), y the closing axis, x = y cross z. The
default shape is the Franka Panda hand, its collision meshes (pybullet_data, panda.urdf)
enclosed in boxes.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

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


PANDA_TOOL_OFFSET_M = 0.105
PANDA_GRIPPER = Gripper(
    palm=Box(
        (-0.032, -0.104, -0.026 - PANDA_TOOL_OFFSET_M), (0.032, 0.104, 0.066 - PANDA_TOOL_OFFSET_M)
    ),
    finger=Box(
        (-0.0105, 0.0, 0.0584 - PANDA_TOOL_OFFSET_M), (0.0105, 0.0265, 0.1123 - PANDA_TOOL_OFFSET_M)
    ),
    max_opening_m=0.08,
)


@dataclass(frozen=True)
class Grasp:
    """A way to hold a box: the tool pose in the object frame and the faces' distance."""

    name: str
    T_object_from_tool: np.ndarray
    width_m: float


def box_grasps(
    size_m: np.ndarray, gripper: Gripper, clearance_m: float, depth_m: float
) -> list[Grasp]:
    """Every grasp of a box by a pair of opposite faces the gripper can span.

    The closing axis is normal to the pair; the approach runs along another box axis, from
    either side, and the tool point sits `depth_m` inside the face the gripper comes through
    (at most half the box). Each comes twice, the fingers swapped.
    """
    grasps = []
    half = np.asarray(size_m) / 2
    for closing, approach in itertools.permutations(range(3), 2):
        if size_m[closing] + 2 * clearance_m > gripper.max_opening_m:
            continue
        for approach_sign, closing_sign in itertools.product((1.0, -1.0), repeat=2):
            z = -approach_sign * np.eye(3)[approach]
            y = closing_sign * np.eye(3)[closing]
            rotation = np.column_stack([np.cross(y, z), y, z])
            inside = min(depth_m, half[approach])
            position = approach_sign * np.eye(3)[approach] * (half[approach] - inside)
            axes = "xyz"
            name = f"close {axes[closing]}, from {'+-'[approach_sign < 0]}{axes[approach]}"
            name += "" if closing_sign > 0 else ", turned"
            grasps.append(
                Grasp(
                    name,
                    transform_from_rotation_translation(rotation, position),
                    float(size_m[closing]),
                )
            )
    return grasps
