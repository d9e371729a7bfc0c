"""The simulated robot cell: table, robot arms with hand markers, the marked carton, a hand.

`build_cell` puts everything into a PyBullet client the caller owns, so the renderer and a
physics executor use the very same cell. Robot joint angles are always *commanded* angles:
the cell moves a robot to commanded + joint offsets (its absolute-positioning error) while
`CellRobot.reported_marker_m` gives the forward kinematics of the commanded angles, as the
real controller would report them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pybullet as p
import pybullet_data
from scipy.spatial.transform import Rotation

from workbench.errors import SceneError
from workbench.geometry import matrix_from_pose, pose_from_matrix
from workbench.robotics.kinematics import fixed_links
from workbench.scene import (
    CellSpec,
    HandGeometry,
    HandSpec,
    ObjectSpec,
    RobotMarkerSpec,
    RobotPlacement,
    RobotSpec,
    Scene,
)
from workbench.scene.specs import PANDA_GRIPPER, GripperSpec
from workbench.simulation.recipe import (
    FINGER_RADIUS_M,
    PALM_CENTRE_M,
    PALM_HALF_M,
    STOCK_TABLE_HEIGHT_M,
    STOCK_TABLE_SIZE_M,
    Recipe,
)

IK_ITERATIONS = 200
IK_RESIDUAL_M = 1e-5
IK_TOLERANCE_M = 1e-4
HIDDEN_POSITION_M = (0.0, 0.0, -20.0)
PUSH_GAP_M = 0.03
PASSIVE_FINGER_STRENGTH = 5.0
"""How many times the driven finger joints' effort holds a linkage's passive finger joints to
their lead: a linkage is rigid, and gears alone let its finger pads twist off the carton."""


class UnreachableError(ValueError):
    """Inverse kinematics found no joint angles for a pose."""


@dataclass(frozen=True)
class CellConfig:
    """What the cell is built from, all validated specs: the table and robot placements, the
    robots, the carton, the robots' hand marker and the demonstrator's hand (None: no hand)."""

    cell: CellSpec
    robots: tuple[RobotSpec, ...]
    object: ObjectSpec
    robot_marker: RobotMarkerSpec
    hand: HandSpec | None

    @classmethod
    def from_recipe(cls, recipe: Recipe) -> CellConfig:
        """The cell a recipe describes."""
        return cls(
            recipe.cell, recipe.robots, recipe.object, recipe.calibration.marker, recipe.hand
        )

    @classmethod
    def from_scene(cls, scene: Scene) -> CellConfig:
        """The cell of a loaded scene (its `[cell]`, robots, object and calibration marker);
        without a hand, which only the renderer shows. Raises SceneError without a `[cell]`
        or when its table is not the stock table the cell stands on."""
        file = scene.root / "scene.toml"
        if scene.cell is None:
            expected = "a [cell] section (table and robot placements of the simulated cell)"
            raise SceneError(file, f"expected {expected}", field="cell")
        stock = (STOCK_TABLE_HEIGHT_M, STOCK_TABLE_SIZE_M)
        if not np.allclose(scene.cell.table_height_m, stock[0]) or not np.allclose(
            scene.cell.table_size_m, stock[1]
        ):
            raise SceneError(
                file,
                f"expected the simulated cell's table (pybullet_data's, height {stock[0]}, "
                f"size {list(stock[1])}), found height {scene.cell.table_height_m}, "
                f"size {list(scene.cell.table_size_m)}",
                field="cell.table",
            )
        return cls(
            scene.cell, tuple(scene.robots.values()), scene.object, scene.calibration_marker, None
        )


def T_world_from_base(placement: RobotPlacement) -> np.ndarray:
    """The robot's base transform in the world from its base position and rpy (deg)."""
    quat = Rotation.from_euler("xyz", placement.base_rpy_deg, degrees=True).as_quat()
    return matrix_from_pose(np.array(placement.base_position_m), quat)


def _rgba(color: tuple[int, int, int]) -> list[float]:
    return [c / 255 for c in color] + [1.0]


def _joint_indices(
    body: int, client: int, gripper: GripperSpec
) -> tuple[list[int], list[int], int]:
    """The arm joints (movable, not the fingers'), the finger joints in the gripper spec's
    order and the hand link of a loaded robot."""
    count = p.getNumJoints(body, physicsClientId=client)
    infos = [p.getJointInfo(body, j, physicsClientId=client) for j in range(count)]
    joints = {info[1].decode(): info[0] for info in infos}
    links = {info[12].decode(): info[0] for info in infos}
    missing = [name for name in gripper.finger_joints if name not in joints]
    if missing or gripper.hand_link not in links:
        raise ValueError(
            f"robot URDF lacks the gripper's finger joints {missing} or hand link "
            f"{gripper.hand_link!r}"
        )
    fingers = [joints[name] for name in gripper.finger_joints]
    arm = [info[0] for info in infos if info[2] != p.JOINT_FIXED and info[0] not in fingers]
    return arm, fingers, links[gripper.hand_link]


class Kinematics:
    """Forward and inverse kinematics of one robot in its own base frame (private client)."""

    def __init__(self, urdf_path: str, gripper: GripperSpec = PANDA_GRIPPER) -> None:
        self.client = p.connect(p.DIRECT)
        self.body = p.loadURDF(urdf_path, useFixedBase=True, physicsClientId=self.client)
        self.gripper = gripper
        self.arm_joints, self.finger_joints, self.hand_link = _joint_indices(
            self.body, self.client, gripper
        )
        self.fixed_links = fixed_links(self.client, self.body)

    def _reset(self, angles_rad: np.ndarray) -> None:
        for joint, angle in zip(self.arm_joints, angles_rad, strict=True):
            p.resetJointState(self.body, joint, float(angle), physicsClientId=self.client)

    def T_robot_from_hand(self, angles_rad: np.ndarray) -> np.ndarray:
        """Pose of the hand link in the robot base frame for the given joint angles (rad)."""
        self._reset(angles_rad)
        state = p.getLinkState(
            self.body, self.hand_link, computeForwardKinematics=True, physicsClientId=self.client
        )
        return matrix_from_pose(np.array(state[4]), np.array(state[5]))

    def angles_for_hand(self, T_robot_from_hand: np.ndarray, seed_rad: np.ndarray) -> np.ndarray:
        """Joint angles (rad) putting the hand link at a pose, starting from `seed_rad`.

        Repeats PyBullet's IK from its own answer until forward kinematics agrees within
        0.1 mm; raises UnreachableError when the pose is out of reach.
        """
        position, quat = pose_from_matrix(T_robot_from_hand)
        angles = np.asarray(seed_rad, dtype=float)
        for _ in range(20):
            self._reset(angles)
            solution = p.calculateInverseKinematics(
                self.body,
                self.hand_link,
                position,
                quat,
                maxNumIterations=IK_ITERATIONS,
                residualThreshold=IK_RESIDUAL_M,
                physicsClientId=self.client,
            )
            angles = np.array(solution[: len(self.arm_joints)])
            miss_m = np.linalg.norm(self.T_robot_from_hand(angles)[:3, 3] - position)
            if miss_m < IK_TOLERANCE_M:
                return angles
        raise UnreachableError(
            f"IK misses the hand pose at {np.round(position, 3)} by {miss_m:.4f} m"
        )

    def close(self) -> None:
        """Disconnect the private client."""
        p.disconnect(self.client)


@dataclass
class CellRobot:
    """One robot in the cell: body, true base transform, joint offsets, kinematics, marker."""

    name: str
    body: int
    T_world_from_robot: np.ndarray
    joint_offsets_rad: np.ndarray
    kinematics: Kinematics
    marker_body: int
    marker_offset_m: np.ndarray

    def true_angles(self, commanded_rad: np.ndarray) -> np.ndarray:
        """The angles the joints actually take for commanded angles: commanded + offsets."""
        return np.asarray(commanded_rad) + self.joint_offsets_rad

    def reported_marker_m(self, commanded_rad: np.ndarray) -> np.ndarray:
        """Hand-marker position the robot reports (FK of commanded angles), robot frame, m."""
        return (self.kinematics.T_robot_from_hand(commanded_rad) @ np.r_[self.marker_offset_m, 1])[
            :3
        ]

    def true_marker_m(self, commanded_rad: np.ndarray) -> np.ndarray:
        """Where the hand marker really is for commanded angles, robot base frame, m."""
        return self.reported_marker_m(self.true_angles(commanded_rad))

    def angles_for_marker(
        self, marker_m: np.ndarray, R_robot_from_hand: np.ndarray, seed_rad: np.ndarray
    ) -> np.ndarray:
        """Commanded angles (rad) whose reported marker position is `marker_m` (robot frame)."""
        T = np.eye(4)
        T[:3, :3] = R_robot_from_hand
        T[:3, 3] = np.asarray(marker_m) - R_robot_from_hand @ self.marker_offset_m
        return self.kinematics.angles_for_hand(T, seed_rad)


@dataclass
class HandBodies:
    """The rendered demonstrator's hand: palm, thumb, index and its marker bodies by name."""

    palm: int
    thumb: int
    index: int
    markers: dict[str, int]
    geometry: HandGeometry


@dataclass
class Cell:
    """Everything built into one PyBullet client."""

    client: int
    config: CellConfig
    table: int
    robots: dict[str, CellRobot]
    carton: int
    carton_markers: dict[str, int]
    hand: HandBodies | None

    def reset_robot(
        self, name: str, commanded_rad: np.ndarray, gripper_opening_m: float = 0.08
    ) -> None:
        """Teleport a robot's joints to commanded angles plus its offsets, fingers to an opening."""
        robot = self.robots[name]
        arm = robot.kinematics.arm_joints
        for joint, angle in zip(arm, robot.true_angles(commanded_rad), strict=True):
            p.resetJointState(robot.body, joint, float(angle), physicsClientId=self.client)
        k = robot.kinematics
        for joint, position in zip(
            k.finger_joints, k.gripper.finger_positions(gripper_opening_m), strict=True
        ):
            p.resetJointState(robot.body, joint, position, physicsClientId=self.client)

    def drive_robot(
        self, name: str, commanded_rad: np.ndarray, gripper_opening_m: float, force_n: float = 100.0
    ) -> None:
        """Set position-motor targets: joints to commanded + offsets, fingers to an opening."""
        robot = self.robots[name]
        k = robot.kinematics
        p.setJointMotorControlArray(
            robot.body,
            k.arm_joints,
            p.POSITION_CONTROL,
            targetPositions=robot.true_angles(commanded_rad).tolist(),
            physicsClientId=self.client,
        )
        gripper, fingers = k.gripper, k.finger_joints
        driven = [i for i, motor in enumerate(gripper.driven) if motor]
        effort = force_n * gripper.finger_effort_per_n
        targets = gripper.finger_positions(gripper_opening_m)
        p.setJointMotorControlArray(
            robot.body,
            [fingers[i] for i in driven],
            p.POSITION_CONTROL,
            targetPositions=[targets[i] for i in driven],
            forces=[effort] * len(driven),
            physicsClientId=self.client,
        )
        passive = [i for i, motor in enumerate(gripper.driven) if not motor]
        if passive:
            self._follow_lead(robot, passive, driven[0], PASSIVE_FINGER_STRENGTH * effort)

    def _follow_lead(self, robot: CellRobot, passive: list[int], lead: int, effort: float) -> None:
        """Hold a linkage's passive finger joints (indices into the finger joints) where the
        lead finger joint's measured position puts them, in proportion to their travel."""
        gripper, fingers = robot.kinematics.gripper, robot.kinematics.finger_joints
        closed, opened = np.array(gripper.finger_closed), np.array(gripper.finger_open)
        angle = p.getJointState(robot.body, fingers[lead], physicsClientId=self.client)[0]
        share = (angle - closed[lead]) / (opened[lead] - closed[lead])
        p.setJointMotorControlArray(
            robot.body,
            [fingers[i] for i in passive],
            p.POSITION_CONTROL,
            targetPositions=(closed + share * (opened - closed))[passive].tolist(),
            forces=[effort] * len(passive),
            physicsClientId=self.client,
        )

    def T_world_from_hand(self, name: str) -> np.ndarray:
        """The hand link's true pose in the world as the cell's joints stand now."""
        robot = self.robots[name]
        state = p.getLinkState(
            robot.body,
            robot.kinematics.hand_link,
            computeForwardKinematics=True,
            physicsClientId=self.client,
        )
        return matrix_from_pose(np.array(state[4]), np.array(state[5]))

    def set_carton_pose(self, T_world_from_carton: np.ndarray | None) -> None:
        """Teleport the carton (None hides it far below the table)."""
        if T_world_from_carton is None:
            position, quat = list(HIDDEN_POSITION_M), [0.0, 0.0, 0.0, 1.0]
        else:
            position, quat = pose_from_matrix(T_world_from_carton)
        p.resetBasePositionAndOrientation(self.carton, position, quat, physicsClientId=self.client)
        p.resetBaseVelocity(self.carton, [0, 0, 0], [0, 0, 0], physicsClientId=self.client)

    def T_world_from_carton(self) -> np.ndarray:
        """The carton's current pose in the world."""
        position, quat = p.getBasePositionAndOrientation(self.carton, physicsClientId=self.client)
        return matrix_from_pose(np.array(position), np.array(quat))

    def set_hand(self, T_world_from_hand: np.ndarray | None, gap_m: float = PUSH_GAP_M) -> None:
        """Pose the demonstrator's hand (None hides it); `gap_m` between the fingertip centres."""
        if self.hand is None:
            return
        poses = (
            {}
            if T_world_from_hand is None
            else hand_part_poses(T_world_from_hand, gap_m, self.hand.geometry)
        )
        bodies = {"palm": self.hand.palm, "thumb": self.hand.thumb, "index": self.hand.index}
        bodies |= {f"marker_{name}": body for name, body in self.hand.markers.items()}
        for part, body in bodies.items():
            _place(body, poses.get(part), self.client)

    def sync_markers(self) -> None:
        """Put the robots' hand markers and the carton markers where their parents are now."""
        for robot in self.robots.values():
            T = self.T_world_from_hand(robot.name) @ np.r_[robot.marker_offset_m, 1]
            _place(robot.marker_body, matrix_from_pose(T[:3], np.array([0, 0, 0, 1])), self.client)
        T_world_from_carton = self.T_world_from_carton()
        for marker in self.config.object.markers:
            T = T_world_from_carton @ matrix_from_pose(np.array(marker.position_m), [0, 0, 0, 1])
            _place(self.carton_markers[marker.name], T, self.client)

    def pose_like(self, other: Cell) -> None:
        """Pose the carton, every robot's joints and the markers as they stand in `other`, a
        cell built from the same config in another client (a view to render from, so that
        rendering never touches the other's simulation)."""
        position, quat = p.getBasePositionAndOrientation(other.carton, physicsClientId=other.client)
        p.resetBasePositionAndOrientation(self.carton, position, quat, physicsClientId=self.client)
        for name, robot in other.robots.items():
            for joint in range(p.getNumJoints(robot.body, physicsClientId=other.client)):
                angle = p.getJointState(robot.body, joint, physicsClientId=other.client)[0]
                p.resetJointState(self.robots[name].body, joint, angle, physicsClientId=self.client)
        self.sync_markers()

    def close(self) -> None:
        """Close the robots' private kinematics clients (the cell's client is the caller's)."""
        for robot in self.robots.values():
            robot.kinematics.close()


def _place(body: int, T_world: np.ndarray | None, client: int) -> None:
    if T_world is None:
        position, quat = list(HIDDEN_POSITION_M), [0.0, 0.0, 0.0, 1.0]
    else:
        position, quat = pose_from_matrix(T_world)
    p.resetBasePositionAndOrientation(body, position, quat, physicsClientId=client)


def _visual_body(client: int, shape: int, **kwargs: Any) -> int:
    """A static, collision-free body showing one visual shape."""
    visual = p.createVisualShape(shape, physicsClientId=client, **kwargs)
    return p.createMultiBody(
        0, -1, visual, basePosition=list(HIDDEN_POSITION_M), physicsClientId=client
    )


def _sphere(client: int, radius_m: float, color: tuple[int, int, int]) -> int:
    return _visual_body(client, p.GEOM_SPHERE, radius=radius_m, rgbaColor=_rgba(color))


def build_cell(config: CellConfig, client: int) -> Cell:
    """Load the table, robots (fixed base), carton, markers and hand into `client`."""
    p.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=client)
    p.setGravity(0, 0, -9.81, physicsClientId=client)
    cx, cy = config.cell.table_center_xy_m
    table = p.loadURDF("table/table.urdf", [cx, cy, 0.0], useFixedBase=True, physicsClientId=client)
    placements = config.cell.robots
    robots = {
        spec.name: _build_robot(spec, placements[spec.name], config.robot_marker, client)
        for spec in config.robots
    }
    carton, carton_markers = _build_carton(config.object, client)
    hand = _build_hand(config.hand, client) if config.hand else None
    cell = Cell(client, config, table, robots, carton, carton_markers, hand)
    for spec in config.robots:
        cell.reset_robot(spec.name, np.radians(placements[spec.name].home_deg))
    cell.sync_markers()
    return cell


def _build_robot(
    spec: RobotSpec, placement: RobotPlacement, marker: RobotMarkerSpec, client: int
) -> CellRobot:
    T = T_world_from_base(placement)
    position, quat = pose_from_matrix(T)
    body = p.loadURDF(str(spec.urdf), position, quat, useFixedBase=True, physicsClientId=client)
    kinematics = Kinematics(str(spec.urdf), spec.gripper)
    offsets_deg = placement.joint_offsets_deg or (0.0,) * len(kinematics.arm_joints)
    return CellRobot(
        name=spec.name,
        body=body,
        T_world_from_robot=T,
        joint_offsets_rad=np.radians(offsets_deg),
        kinematics=kinematics,
        marker_body=_sphere(client, marker.radius_m, marker.color_rgb),
        marker_offset_m=np.array(marker.position_m),
    )


def _build_carton(spec: ObjectSpec, client: int) -> tuple[int, dict[str, int]]:
    half = [s / 2 for s in spec.size_m]
    collision = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=client)
    visual = p.createVisualShape(
        p.GEOM_BOX, halfExtents=half, rgbaColor=_rgba(spec.color_rgb), physicsClientId=client
    )
    carton = p.createMultiBody(
        spec.mass_kg, collision, visual, list(HIDDEN_POSITION_M), physicsClientId=client
    )
    p.changeDynamics(carton, -1, lateralFriction=0.6, physicsClientId=client)
    markers = {m.name: _sphere(client, spec.marker_radius_m, m.color_rgb) for m in spec.markers}
    return carton, markers


def _build_hand(spec: HandSpec, client: int) -> HandBodies:
    skin = _rgba(spec.skin_color_rgb)
    return HandBodies(
        palm=_visual_body(client, p.GEOM_BOX, halfExtents=PALM_HALF_M.tolist(), rgbaColor=skin),
        thumb=_visual_body(
            client, p.GEOM_CAPSULE, radius=FINGER_RADIUS_M, length=0.061, rgbaColor=skin
        ),
        index=_visual_body(
            client, p.GEOM_CAPSULE, radius=FINGER_RADIUS_M, length=0.063, rgbaColor=skin
        ),
        markers={m.name: _sphere(client, spec.marker_radius_m, m.color_rgb) for m in spec.markers},
        geometry=spec.geometry,
    )


def hand_part_poses(
    T_world_from_hand: np.ndarray, gap_m: float, geometry: HandGeometry
) -> dict[str, np.ndarray]:
    """World poses of palm, fingers and markers of a hand, the markers where `geometry` puts
    them (each fingertip marker out along the closing axis and up from its fingertip's centre).

    Hand frame: origin midway between the fingertip centres, y from thumb to index, z up
    towards the palm, x forwards (away from the wrist).
    """
    half_gap = gap_m / 2
    thumb_tip = np.array([0.0, -half_gap, 0.0])
    index_tip = np.array([0.0, half_gap, 0.0])
    wrist = np.array([geometry.wrist_marker_m[0], 0.0, geometry.wrist_marker_m[1]])
    out_m, up_m = geometry.tip_marker_out_m, geometry.tip_marker_up_m
    local = {
        "palm": _translation(PALM_CENTRE_M),
        "thumb": _capsule(np.array([-0.035, -half_gap - 0.004, 0.05]), thumb_tip),
        "index": _capsule(np.array([-0.03, half_gap + 0.004, 0.055]), index_tip),
        "marker_wrist": _translation(wrist),
        "marker_thumb": _translation(thumb_tip + np.array([0.0, -out_m, up_m])),
        "marker_index": _translation(index_tip + np.array([0.0, out_m, up_m])),
    }
    return {name: T_world_from_hand @ T for name, T in local.items()}


def _translation(position_m: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = position_m
    return T


def _capsule(start_m: np.ndarray, end_m: np.ndarray) -> np.ndarray:
    """Pose of a capsule whose local z axis runs from `start_m` to `end_m` (centred)."""
    direction = (end_m - start_m) / np.linalg.norm(end_m - start_m)
    rotation, _ = Rotation.align_vectors([direction], [[0.0, 0.0, 1.0]])
    T = np.eye(4)
    T[:3, :3] = rotation.as_matrix()
    T[:3, 3] = (start_m + end_m) / 2
    return T
