"""Robot models from the scene: gripper presets and fields, the xArm 6 beside the Panda."""

from __future__ import annotations

import copy
import dataclasses
from pathlib import Path

import numpy as np
import pybullet as p
import pybullet_data
import pytest
import trimesh
from scenes import SETTINGS, write_scene

from workbench.model import Plan, ReplayResult
from workbench.robotics.feasibility import TOP_DOWN
from workbench.robotics.gripper import gripper_from_urdf
from workbench.robotics.kinematics import (
    link_pose,
    load_robot,
    solve_ik,
    tool_pose,
    with_opening,
)
from workbench.scene import load_scene
from workbench.scene.sections import gripper_fields
from workbench.scene.specs import GRIPPER_PRESETS, PANDA_GRIPPER, XARM6_GRIPPER, GripperSpec
from workbench.simulation.cell import Kinematics

MODELS = Path(pybullet_data.getDataPath())
XARM = MODELS / "xarm/xarm6_with_gripper.urdf"
PANDA = MODELS / "franka_panda/panda.urdf"
URDFS = {"panda": PANDA, "xarm6": XARM}


def _scene(tmp_path: Path, robot: dict) -> Path:
    settings = copy.deepcopy(SETTINGS)
    settings["robots"] = [{"name": "left", **robot}]
    return write_scene(tmp_path / "scene", settings)


def test_existing_scenes_keep_the_panda_preset(scene_dir: Path) -> None:
    robot = load_scene(scene_dir).robots["left"]
    assert robot.gripper == PANDA_GRIPPER and robot.gripper.preset == "panda"


def test_an_xarm_scene_gets_its_preset_and_rest_posture(tmp_path: Path) -> None:
    scene = load_scene(_scene(tmp_path, {"urdf": "xarm/xarm6_with_gripper.urdf"}))
    assert scene.robots["left"].gripper == XARM6_GRIPPER
    assert scene.cell.robots["left"].home_deg == XARM6_GRIPPER.home_deg
    assert len(scene.cell.robots["left"].home_deg) == 6


def test_a_gripper_table_changes_a_preset_field_by_field(tmp_path: Path) -> None:
    gripper = {"preset": "panda", "tool": "panda_hand", "tool_offset": 0.1034}
    spec = load_scene(_scene(tmp_path, {"urdf": "franka_panda/panda.urdf", "gripper": gripper}))
    found = spec.robots["left"].gripper
    assert found == dataclasses.replace(
        PANDA_GRIPPER, tool_link="panda_hand", tool_offset_m=0.1034, preset=None
    )
    assert gripper_fields(found)["gripper"]["tool_offset"] == 0.1034


def test_a_gripper_given_field_by_field_equals_the_preset(tmp_path: Path) -> None:
    fields = gripper_fields(dataclasses.replace(XARM6_GRIPPER, preset=None))["gripper"]
    scene = load_scene(
        _scene(tmp_path, {"urdf": "xarm/xarm6_with_gripper.urdf", "gripper": fields})
    )
    assert scene.robots["left"].gripper == dataclasses.replace(XARM6_GRIPPER, preset=None)


@pytest.mark.parametrize("preset", sorted(GRIPPER_PRESETS))
def test_the_tool_point_sits_between_the_fingertips(preset: str) -> None:
    """Ground truth: the finger links' collision meshes posed by PyBullet's forward kinematics
    at half the largest opening."""
    spec = GRIPPER_PRESETS[preset]
    client = p.connect(p.DIRECT)
    try:
        robot = load_robot(client, URDFS[preset], spec)
        joints = with_opening(robot, np.zeros(len(robot.joints)), spec.max_opening_m / 2)
        T_tool_from_base = np.linalg.inv(tool_pose(robot, joints))
        links = [
            p.getJointInfo(robot.body, j, physicsClientId=client)[12].decode() for j in robot.joints
        ]
        index = robot.joints[links.index(spec.finger_link)]
        mesh = _finger_mesh(URDFS[preset], spec.finger_link)
        points = (T_tool_from_base @ link_pose(robot, index) @ np.c_[mesh, np.ones(len(mesh))].T)[
            :3
        ].T
    finally:
        p.disconnect(client)
    gripper = gripper_from_urdf(URDFS[preset], spec)
    assert points[:, 1].min() == pytest.approx(spec.max_opening_m / 4, abs=0.004)  # inner face
    assert abs(points[:, 0].mean()) < 0.002  # centred across the closing axis
    assert 0.0 < points[:, 2].max() < 0.02  # fingertips just past the tool point
    assert gripper.fingertip_m == pytest.approx(points[:, 2].max(), abs=0.004)


def _finger_mesh(urdf: Path, link: str) -> np.ndarray:
    meshes = {
        "panda_leftfinger": "meshes/collision/finger.obj",
        "left_finger": "xarm_gripper/meshes/left_finger.STL",
    }
    return trimesh.load(urdf.parent / meshes[link], force="mesh").vertices


def test_xarm_ik_reaches_the_table_top_down_within_its_joint_limits() -> None:
    client = p.connect(p.DIRECT)
    try:
        robot = load_robot(client, XARM, XARM6_GRIPPER)
        assert int(robot.chain.sum()) == 6
        for x, y, z in [(0.3, -0.2, 0.02), (0.5, 0.1, 0.1), (0.6, 0.2, 0.15)]:
            target = np.eye(4)
            target[:3, :3], target[:3, 3] = TOP_DOWN, [x, y, z]
            solution = solve_ik(robot, target, robot.rest_rad)
            for _ in range(3):  # repeated from its own answer, as the planner's arm does
                solution = solve_ik(robot, target, solution.joints_rad)
            assert solution.position_error_m < 1e-4 and solution.angle_error_deg < 0.05
            assert np.all(solution.joints_rad >= robot.lower_rad - 1e-9)
            assert np.all(solution.joints_rad <= robot.upper_rad + 1e-9)
    finally:
        p.disconnect(client)


def test_the_cell_tells_arm_joints_from_finger_joints() -> None:
    kinematics = Kinematics(str(XARM), XARM6_GRIPPER)
    try:
        assert len(kinematics.arm_joints) == 6 and len(kinematics.finger_joints) == 6
        names = [
            p.getJointInfo(kinematics.body, j, physicsClientId=kinematics.client)[1].decode()
            for j in kinematics.finger_joints
        ]
        assert tuple(names) == XARM6_GRIPPER.finger_joints
    finally:
        kinematics.close()


def test_finger_positions_are_linear_between_closed_and_open() -> None:
    spec = GripperSpec("h", "f", ("a", "b"), (0.04, 0.0), (0.0, 0.85), 0.08, "t", 0.0, ())
    assert spec.finger_positions(0.08) == pytest.approx([0.04, 0.0])
    assert spec.finger_positions(0.0) == pytest.approx([0.0, 0.85])
    assert spec.finger_positions(0.02) == pytest.approx([0.01, 0.6375])


def test_the_xarm_runs_push_pick_push_within_the_replay_goals(replayed) -> None:
    scene, run = replayed("push_pick_push_xarm")
    assert scene.robots["left"].gripper == XARM6_GRIPPER
    plan = Plan.load(run.plan_path("demo"))
    kinds = [op.kind for op in plan.operations if op.kind != "transit"]
    assert kinds == ["push", "pick_place", "push"]
    assert {op.joint_positions_rad.shape[1] for op in plan.operations} == {6}
    result = ReplayResult.load(run.replay_path("demo"))
    truth = {error.goal: error for error in result.goal_errors}["truth"]
    assert truth.position_error_m <= 0.005 and truth.orientation_error_deg <= 3.0, truth
    assert not result.events, result.events
    assert result.max_slip_m <= 0.004


def test_the_panda_hands_the_carton_over_to_the_xarm_in_dual_mixed(replayed) -> None:
    """The carton starts in reach of the Panda only and ends in reach of the xArm only: the
    carry is split at a put-down on the table, in the plan and in the replay."""
    scene, run = replayed("dual_mixed")
    assert {name: robot.gripper.preset for name, robot in scene.robots.items()} == {
        "left": "panda",
        "right": "xarm6",
    }
    plan = Plan.load(run.plan_path("demo"))
    working = [op for op in plan.operations if op.kind != "transit"]
    assert [(op.kind, op.robot) for op in working] == [
        ("push", "left"),
        ("pick_place", "left"),
        ("handover", "right"),
    ]
    put_down, handover = working[1], working[2]
    result = ReplayResult.load(run.replay_path("demo"))
    at_handover = np.searchsorted(result.path.times_s, handover.times_s[0])
    resting = result.path.positions_m[at_handover]
    planned = put_down.object_positions_m[-1]
    assert np.linalg.norm(resting[:2] - planned[:2]) <= 0.003  # set down where planned
    assert resting[2] == pytest.approx(scene.object.size_m[2] / 2, abs=0.003)  # on the table
    truth = {error.goal: error for error in result.goal_errors}["truth"]
    assert truth.position_error_m <= 0.005 and truth.orientation_error_deg <= 3.0, truth
    assert not result.events, result.events
    assert result.max_slip_m <= 0.002
