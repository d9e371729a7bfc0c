"""The trajectory-bundle selector `energy`: alignment, energy cost, robot feasibility."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pybullet as p
import pybullet_data
import pytest
from scipy.spatial.transform import Rotation

import workbench_plugins.bundle as bundle_plugin
from workbench.framework import hookspecs
from workbench.framework.plugins import PluginManager
from workbench.framework.stages import no_progress
from workbench.framework.table import STAGES
from workbench.grading.truth import load_demo_truth
from workbench.model import Calibration, PosePath, RobotCalibration, TrajectoryBundle
from workbench.robotics.feasibility import (
    TOP_DOWN,
    FeasibilityChecker,
    FeasibilityLimits,
    grasp_yaw_rad,
    top_down_grasps,
)
from workbench.robotics.kinematics import (
    jacobian,
    load_robot,
    manipulability,
    solve_ik,
    tool_pose,
)
from workbench.scene import load_scene
from workbench.scene.specs import PANDA_GRIPPER
from workbench.trajectory.align import (
    align_paths,
    energy_cost_m2,
    lost_frames,
    mean_and_envelope,
)

SCENE = Path(__file__).resolve().parents[1] / "sample_data" / "bundle"
DEMOS = ("demo1", "demo2", "demo3")
PANDA = Path(pybullet_data.getDataPath()) / "franka_panda" / "panda.urdf"


def pose_path(positions_m: np.ndarray) -> PosePath:
    """A path of upright object poses at the positions [F, 3], all valid."""
    count = len(positions_m)
    quaternions = np.tile([0.0, 0.0, 0.0, 1.0], (count, 1))
    frames = np.arange(count)
    return PosePath(frames, frames / 15.0, positions_m, quaternions, np.ones(count, bool))


def shifted(path: PosePath, offset_m: list[float]) -> PosePath:
    """The same path moved by `offset_m`."""
    return PosePath(
        path.frames,
        path.times_s,
        path.positions_m + np.array(offset_m),
        path.quaternions_xyzw,
        path.valid,
    )


def calibration() -> Calibration:
    return Calibration("left", {}, {"left": RobotCalibration(np.eye(4))})


@pytest.fixture(scope="module")
def scene():
    return load_scene(SCENE)


@pytest.fixture(scope="module")
def truth_poses() -> dict[str, PosePath]:
    return {demo: load_demo_truth(SCENE, demo).poses for demo in DEMOS}


@pytest.fixture
def panda():
    client = p.connect(p.DIRECT)
    yield client
    p.disconnect(client)


def check_one(position_m: list[float], **limits: float) -> tuple[bool, str]:
    """The reference robot's verdict on a path that holds the object still at one position."""
    path = pose_path(np.tile(position_m, (3, 1)))
    with FeasibilityChecker({"left": (PANDA, np.eye(4))}, FeasibilityLimits(**limits)) as checker:
        check = checker.check_robot("left", path)
    return check.feasible, check.reason


# --- alignment and cost ---------------------------------------------------------------------


def curve_m(u: np.ndarray) -> np.ndarray:
    """A lift-and-turn curve, u in [0, 1]."""
    return np.stack([0.4 + 0.2 * u, 0.2 * np.sin(np.pi * u), 0.04 + 0.1 * np.sin(np.pi * u)], 1)


def test_paths_at_different_speeds_resample_to_the_same_samples():
    uniform = curve_m(np.linspace(0, 1, 120))
    eased = curve_m((1 - np.cos(np.pi * np.linspace(0, 1, 70))) / 2)  # slow, fast, slow
    resting = np.vstack([np.repeat(eased[:1], 20, 0), eased, np.repeat(eased[-1:], 30, 0)])
    samples, members = align_paths([uniform, resting], sample_count=50, step_m=0.005)
    assert samples[0] == 0 and samples[-1] == 1 and len(samples) == 50
    assert np.linalg.norm(members[0] - members[1], axis=1).max() < 0.001


def test_jitter_while_resting_adds_no_progress():
    path = curve_m(np.linspace(0, 1, 100))
    rests = [np.repeat(path[:1], 60, 0), path, np.repeat(path[-1:], 60, 0)]
    still = np.vstack(rests)
    jittered = still + np.random.default_rng(3).normal(0.0, 0.0003, still.shape)
    _, members = align_paths([still, jittered], sample_count=50, step_m=0.005)
    assert np.linalg.norm(members[0] - members[1], axis=1).max() < 0.002


def test_envelope_is_the_largest_distance_from_the_mean():
    members = np.zeros((3, 4, 3))
    members[0, :, 0] = [0.0, 0.1, 0.2, 0.3]
    members[1, :, 1] = [0.0, 0.3, 0.0, 0.0]
    mean, envelope = mean_and_envelope(members)
    np.testing.assert_allclose(mean, members.mean(axis=0))
    expected = np.linalg.norm(members - mean, axis=2).max(axis=0)
    np.testing.assert_allclose(envelope, expected)
    assert envelope[1] == pytest.approx(np.linalg.norm([0.1 / 3 - 0, 0.3 - 0.1]))


def test_energy_cost_bridges_gaps_as_the_motion_goes_on():
    steps = np.arange(10)[:, None] * [0.1, 0.0, 0.0]
    assert energy_cost_m2(steps) == pytest.approx(9 * 0.01)
    gapped = steps.copy()
    gapped[4:6] = np.nan
    assert energy_cost_m2(gapped) == pytest.approx(9 * 0.01)  # the bridge keeps the speed
    assert energy_cost_m2(np.vstack([[np.nan] * 3, steps, [np.nan] * 3])) == pytest.approx(0.09)


def test_a_gap_at_the_start_of_a_motion_costs_more_than_a_linear_fill():
    """A rest, then a minimum-jerk reach of 0.3 m in 40 frames; frames 12-35 lost."""
    tau = np.clip((np.arange(60) - 10) / 40, 0, 1)
    path = (tau**3 * (10 - 15 * tau + 6 * tau**2))[:, None] * [0.3, 0.0, 0.0]
    gapped = path.copy()
    gapped[12:36] = np.nan
    linear = path.copy()
    linear[12:36] = np.linspace(path[11], path[36], 26)[1:-1]
    assert energy_cost_m2(linear) < energy_cost_m2(gapped) <= energy_cost_m2(path) * 1.05
    assert lost_frames(gapped) == 24 and lost_frames(path) == 0


# --- kinematics ------------------------------------------------------------------------------


def test_ik_reaches_a_top_down_grasp_within_tolerance(panda):
    robot = load_robot(panda, PANDA)
    target = np.eye(4)
    target[:3, :3] = Rotation.from_euler("z", 0.4).as_matrix() @ TOP_DOWN
    target[:3, 3] = [0.5, 0.1, 0.1]
    solution = solve_ik(robot, target, robot.rest_rad)
    assert solution.position_error_m < 1e-4 and solution.angle_error_deg < 0.05
    np.testing.assert_allclose(tool_pose(robot, solution.joints_rad), target, atol=1e-3)


ON_THE_HAND = dataclasses.replace(PANDA_GRIPPER, tool_link="panda_hand", tool_offset_m=0.1034)
"""The Panda's tool given as the hand link and an offset along its z instead of its own link."""


def test_a_tool_offset_puts_the_tool_on_the_hand_axis(panda):
    grasp_target = load_robot(panda, PANDA)
    hand = load_robot(panda, PANDA, ON_THE_HAND)
    joints = grasp_target.rest_rad + 0.2
    along_z = tool_pose(hand, joints)[:3, 2]
    offset = tool_pose(grasp_target, joints)[:3, 3] - tool_pose(hand, joints)[:3, 3]
    np.testing.assert_allclose(offset, (0.105 - 0.1034) * along_z, atol=1e-6)


@pytest.mark.parametrize("gripper", [PANDA_GRIPPER, ON_THE_HAND])
def test_jacobian_matches_finite_differences_of_the_tool_point(panda, gripper):
    robot = load_robot(panda, PANDA, gripper)
    joints = robot.rest_rad + np.linspace(-0.3, 0.3, len(robot.rest_rad))
    analytic = jacobian(robot, joints)[:3]
    step = 1e-3
    columns = []
    for index in np.flatnonzero(robot.chain):
        ahead, behind = joints.copy(), joints.copy()
        ahead[index] += step
        behind[index] -= step
        moved = tool_pose(robot, ahead)[:3, 3] - tool_pose(robot, behind)[:3, 3]
        columns.append(moved / (2 * step))
    np.testing.assert_allclose(analytic, np.stack(columns, axis=1), atol=1e-3)
    assert 0 < manipulability(robot, joints) < 0.2


def test_grasp_yaw_follows_the_object_modulo_half_a_turn():
    yaw = np.radians([10.0, 80.0, 100.0, 170.0, 190.0])
    quaternions = Rotation.from_euler("z", yaw[:, None]).as_quat()
    grasps = top_down_grasps(np.zeros((5, 3)), grasp_yaw_rad(quaternions, np.eye(4)), np.eye(4))
    x_axes = grasps[:, :3, 0]
    grasp_yaw = np.unwrap(np.arctan2(x_axes[:, 1], x_axes[:, 0]))
    np.testing.assert_allclose(np.degrees(grasp_yaw), [10, 80, 100, 170, 190], atol=1e-9)
    np.testing.assert_allclose(grasps[:, :3, 2], np.tile([0, 0, -1.0], (5, 1)), atol=1e-12)


# --- feasibility -----------------------------------------------------------------------------


def test_a_pose_too_far_for_a_top_down_grasp_fails_ik():
    feasible, reason = check_one([1.2, 0.0, 0.04])
    assert not feasible and reason.startswith("IK at frame 0")


def test_a_path_leaving_the_reach_fails_ik_at_the_frame_it_leaves():
    x_m = np.linspace(0.5, 1.0, 51)  # 1 cm a frame; a top-down grasp reaches 0.75 to 0.8 m
    path = pose_path(np.stack([x_m, np.zeros(51), np.full(51, 0.1)], axis=1))
    with FeasibilityChecker({"left": (PANDA, np.eye(4))}, FeasibilityLimits()) as checker:
        check = checker.check_robot("left", path)
    assert not check.feasible and check.reason.startswith("IK at frame ")
    assert 25 <= int(check.reason.split()[3].rstrip(":")) <= 32
    assert check.min_manipulability > 0.04


def test_a_folded_elbow_near_the_base_is_below_the_manipulability_threshold():
    feasible, reason = check_one([0.25, 0.0, 0.02])
    assert not feasible and reason.startswith("manipulability at frame 0")


def test_the_arm_stretched_up_nears_the_wrist_singularity():
    assert check_one([0.0, 0.0, 0.6], min_manipulability=0.02)[0]
    feasible, reason = check_one([0.0, 0.0, 0.81], min_manipulability=0.02)
    assert not feasible and reason.startswith("manipulability at frame 0")


def test_a_joint_pushed_past_its_limit_is_reported():
    feasible, reason = check_one([0.25, 0.0, 0.1])
    assert not feasible and reason.startswith("joint limit at frame 0: panda_joint4")


def test_invalid_frames_are_skipped():
    positions = curve_m(np.linspace(0, 1, 40))
    path = pose_path(positions)
    path.positions_m[5:9] = np.nan
    path.quaternions_xyzw[5:9] = np.nan
    path.valid[5:9] = False
    with FeasibilityChecker({"left": (PANDA, np.eye(4))}, FeasibilityLimits()) as checker:
        check = checker.check_robot("left", path)
    assert check.feasible, check.reason
    assert 2 < check.samples < 40


# --- the stage on the bundle scene -----------------------------------------------------------


def test_bundle_scene_selects_the_cheapest_feasible_member(scene, truth_poses, tmp_path):
    bundle = bundle_plugin.EnergySelector(100, 0.005, True).select(
        scene, calibration(), truth_poses, no_progress
    )
    assert [member.demo for member in bundle.members] == list(DEMOS)
    for member in bundle.members:
        assert member.cost_m2 == pytest.approx(energy_cost_m2(truth_poses[member.demo].positions_m))
        assert member.feasible, member.reason
        assert "min manipulability" in member.reason
    assert bundle.selected == min(bundle.members, key=lambda member: member.cost_m2).demo
    assert bundle.member_positions_m.shape == (3, 100, 3)
    assert np.all(bundle.envelope_m < 0.15)
    starts = [path.positions_m[0] for path in truth_poses.values()]
    np.testing.assert_allclose(bundle.member_positions_m[:, 0], starts)
    bundle.save(tmp_path / "bundle.json")
    loaded = TrajectoryBundle.load(tmp_path / "bundle.json")
    assert (
        loaded.selected == bundle.selected and loaded.members[0].reason == bundle.members[0].reason
    )
    np.testing.assert_allclose(loaded.envelope_m, bundle.envelope_m)


def test_the_next_member_is_chosen_when_the_cheapest_is_out_of_reach(scene, truth_poses):
    selector = bundle_plugin.EnergySelector(50, 0.005, True)
    first = selector.select(scene, calibration(), truth_poses, no_progress)
    ranked = sorted(first.members, key=lambda member: member.cost_m2)
    poses = dict(truth_poses)
    poses[ranked[0].demo] = shifted(truth_poses[ranked[0].demo], [1.0, 0.0, 0.0])
    bundle = selector.select(scene, calibration(), poses, no_progress)
    member = next(member for member in bundle.members if member.demo == ranked[0].demo)
    assert not member.feasible
    assert member.reason.startswith("robot 'left': IK at frame 0: missed by")
    assert member.cost_m2 == pytest.approx(ranked[0].cost_m2)
    assert bundle.selected == ranked[1].demo


def test_a_member_with_lost_frames_is_ranked_after_complete_ones(scene, truth_poses):
    """demo2 with frames 37-71 lost (as reconstructed) looks cheapest; demo1 is chosen."""
    poses = dict(truth_poses)
    lost = poses["demo2"]
    positions = lost.positions_m.copy()
    positions[37:72] = np.nan
    valid = np.isfinite(positions).all(axis=1)
    poses["demo2"] = PosePath(lost.frames, lost.times_s, positions, lost.quaternions_xyzw, valid)
    bundle = bundle_plugin.EnergySelector(50, 0.005, True).select(
        scene, calibration(), poses, no_progress
    )
    costs = {member.demo: member for member in bundle.members}
    assert costs["demo2"].cost_m2 < costs["demo1"].cost_m2 < costs["demo3"].cost_m2
    assert costs["demo2"].feasible and "cost bridges 35 lost frames" in costs["demo2"].reason
    assert bundle.selected == "demo1"


def test_no_feasible_member_selects_none(scene, truth_poses):
    far = {demo: shifted(path, [2.0, 0.0, 0.0]) for demo, path in truth_poses.items()}
    bundle = bundle_plugin.EnergySelector(20, 0.005, False).select(
        scene, calibration(), far, no_progress
    )
    assert bundle.selected is None
    assert not any(member.feasible for member in bundle.members)


# --- the plugin record -----------------------------------------------------------------------


def test_the_energy_record_builds_a_selector_with_its_defaults():
    (record,) = bundle_plugin.workbench_bundle_selectors()
    assert record.name == "energy" and "\n" not in record.description
    selector = record.create({"min_manipulability": "0.02", "step_m": "0.02"})
    assert selector.limits.min_manipulability == 0.02 and selector.limits.step_m == 0.02
    assert selector.sample_count == 100
    assert all(parameter.unit is not None for parameter in record.parameters)


@pytest.mark.skipif(
    not hasattr(hookspecs, "workbench_bundle_selectors") or "bundle_selector" not in STAGES,
    reason="the core does not declare the bundle_selector stage yet",
)
def test_the_plugin_registers_through_the_manager():
    manager = PluginManager()
    assert manager.register(bundle_plugin, "bundle", "teach-workbench", "0"), manager.problems
    assert "energy" in manager.implementations("bundle_selector")
