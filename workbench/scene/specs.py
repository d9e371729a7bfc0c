"""The spec types of a cell and what is shown in it: one per concept, shared by the scene loader
(scene.toml, `workbench.scene.load`) and the simulator (recipes, `workbench.simulation`).

Every spec is validated where it is read; the defaults here are the documented defaults of the
optional fields (docs/scene-format.md), which are the simulated cell's.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

Vector3 = tuple[float, float, float]
Color = tuple[int, int, int]

TABLE_CENTER_XY_M = (0.5, 0.0)
"""Where the simulated cell's table stands (world x, y; m) unless a scene or recipe says."""


@dataclass(frozen=True)
class MarkerSpec:
    """A coloured sphere marker; `position_m` is its centre in its carrier's frame (the object
    frame for the object's markers; None for the markers on the demonstrator's hand)."""

    name: str
    color_rgb: Color
    position_m: Vector3 | None = None


@dataclass(frozen=True)
class RobotMarkerSpec(MarkerSpec):
    """The calibration marker every robot's hand carries: `position_m` is its centre in the
    hand link's frame (0.15 m along its z axis by default), `radius_m` its radius, `link` the
    hand link's name in the robots' URDFs (None: not given)."""

    radius_m: float = 0.01
    link: str | None = None


@dataclass(frozen=True)
class ObjectSpec:
    """The demonstrated object: a box of `size_m` extents centred on its frame's origin, its
    colour and the radius of its markers."""

    shape: str
    size_m: Vector3
    mass_kg: float
    markers: tuple[MarkerSpec, ...]
    color_rgb: Color = (190, 150, 100)
    marker_radius_m: float = 0.007


@dataclass(frozen=True)
class HandGeometry:
    """Where the hand markers sit, in the hand frame (m).

    `tip_marker_out_m` and `tip_marker_up_m`: each fingertip marker's centre from its
    fingertip's centre, outwards along the closing axis and up along z; `wrist_marker_m`: the
    wrist marker's (x, z); `finger_radius_m`: the fingertips' radius. The defaults are the
    simulated hand's.
    """

    tip_marker_out_m: float = 0.016
    tip_marker_up_m: float = 0.012
    wrist_marker_m: tuple[float, float] = (-0.105, 0.079)
    finger_radius_m: float = 0.009


@dataclass(frozen=True)
class HandSpec:
    """The demonstrator's hand: its markers (names among wrist, thumb, index), where they sit,
    their radius, and for the simulated hand its skin colour and how much wider than the grip
    its fingers open while reaching and leaving (m)."""

    markers: tuple[MarkerSpec, ...]
    geometry: HandGeometry = field(default_factory=HandGeometry)
    marker_radius_m: float = 0.007
    skin_color_rgb: Color = (225, 180, 150)
    approach_opening_m: float = 0.0


@dataclass(frozen=True)
class GripperSpec:
    """A robot's parallel gripper and tool, by the names of its URDF (docs/scene-format.md).

    `hand_link`: the palm, whose collision shape is the gripper's back and which carries the
    calibration marker; `finger_link`: the finger that opens towards the tool's +y (the other
    is its mirror image); `finger_joints`: every joint that moves the fingers, each at
    `finger_closed[i]` when they touch and `finger_open[i]` at `max_opening_m` (in between:
    linear in the opening; metres or radians, as the joint), geared together in the
    simulator; `tool_link` and `tool_offset_m` (along that link's z): the grasp point between
    the fingertips; `home_deg`: the arm's rest posture out of the way (one angle per arm
    joint); `finger_driven`: the finger joints the simulator's motors drive (empty: all; the
    others follow through the gears, as a linkage's passive joints do); `finger_effort_per_n`:
    a finger motor's effort per newton of grip (1 for a prismatic joint, the lever arm in m
    for a revolute one). `preset` names the preset it came from (None: given field by field).
    """

    hand_link: str
    finger_link: str
    finger_joints: tuple[str, ...]
    finger_open: tuple[float, ...]
    finger_closed: tuple[float, ...]
    max_opening_m: float
    tool_link: str
    tool_offset_m: float
    home_deg: tuple[float, ...]
    finger_driven: tuple[str, ...] = ()
    finger_effort_per_n: float = 1.0
    preset: str | None = None

    @property
    def driven(self) -> tuple[bool, ...]:
        """For each finger joint, whether a motor drives it."""
        return tuple(not self.finger_driven or j in self.finger_driven for j in self.finger_joints)

    def finger_positions(self, opening_m: float) -> list[float]:
        """Each finger joint's position for a distance between the fingers (m)."""
        return [
            closed + opening_m * ((opened - closed) / self.max_opening_m)
            for opened, closed in zip(self.finger_open, self.finger_closed, strict=True)
        ]


PANDA_GRIPPER = GripperSpec(
    hand_link="panda_hand",
    finger_link="panda_leftfinger",
    finger_joints=("panda_finger_joint1", "panda_finger_joint2"),
    finger_open=(0.04, 0.04),
    finger_closed=(0.0, 0.0),
    max_opening_m=0.08,
    tool_link="panda_grasptarget",
    tool_offset_m=0.0,
    home_deg=(0.0, -60.0, 0.0, -150.0, 0.0, 95.0, 45.0),
    preset="panda",
)
"""The Franka Panda's hand (pybullet_data's franka_panda/panda.urdf)."""
XARM6_GRIPPER = GripperSpec(
    hand_link="xarm_gripper_base_link",
    finger_link="left_finger",
    finger_joints=(
        "drive_joint",
        "left_finger_joint",
        "left_inner_knuckle_joint",
        "right_outer_knuckle_joint",
        "right_finger_joint",
        "right_inner_knuckle_joint",
    ),
    finger_open=(0.0,) * 6,
    finger_closed=(0.85,) * 6,
    max_opening_m=0.088,
    tool_link="xarm_gripper_base_link",
    tool_offset_m=0.16,
    home_deg=(0.0, -60.0, -30.0, 0.0, 90.0, 0.0),
    finger_driven=("drive_joint", "right_outer_knuckle_joint"),
    finger_effort_per_n=0.05,
    preset="xarm6",
)
"""The UFactory xArm 6's gripper (pybullet_data's xarm/xarm6_with_gripper.urdf): a linkage whose
six joints turn together (0 rad open, 0.85 rad closed; the opening is close to linear in the
angle), its two outer knuckles driven (0.05 m from knuckle to finger pad), the others following;
the tool point 0.16 m out from the gripper's base, 15 mm inside the fingertips."""
GRIPPER_PRESETS = {"panda": PANDA_GRIPPER, "xarm6": XARM6_GRIPPER}
"""The grippers a scene or recipe names by `gripper = "<preset>"`."""
PANDA_HOME_DEG = PANDA_GRIPPER.home_deg
"""The joint angles a Franka Panda rests at out of the way, deg."""


@dataclass(frozen=True)
class RobotSpec:
    """A robot of the cell: `urdf` is the model's absolute path, `urdf_name` the name the file
    gave (relative to it or to a model folder), `gripper` its gripper and tool."""

    name: str
    urdf: Path
    urdf_name: str
    gripper: GripperSpec = PANDA_GRIPPER


@dataclass(frozen=True)
class RobotPlacement:
    """Where the simulated cell puts a robot (world frame), its joint zero offsets (deg; none:
    no offsets) and the joint angles it rests at when the plan does not move it (deg)."""

    base_position_m: Vector3
    base_rpy_deg: Vector3 = (0.0, 0.0, 0.0)
    joint_offsets_deg: tuple[float, ...] = ()
    home_deg: tuple[float, ...] = PANDA_HOME_DEG


@dataclass(frozen=True)
class CellSpec:
    """The simulated world: the table (top height, size, centre in the world's x, y) and each
    robot's placement. Only the executor and the simulator read it, never perception or
    planning."""

    table_height_m: float
    table_size_m: tuple[float, float]
    robots: dict[str, RobotPlacement]
    table_center_xy_m: tuple[float, float] = TABLE_CENTER_XY_M
