"""Planner `pick-push` and executor `pybullet`: grasps, validated waypoints, failures that say
why, and replays of the shipped scenes graded against truth/."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pybullet as p
import pytest
from paths_synthetic import carry_demonstration
from scipy.spatial.transform import Rotation

from workbench.errors import PlanningError, WorkbenchError
from workbench.framework.cli import main
from workbench.framework.plugins import PluginManager
from workbench.grading.replay import graded_against_truth, world_of
from workbench.grading.truth import load_demo_truth
from workbench.model import (
    Calibration,
    Plan,
    PosePath,
    Program,
    ReplayResult,
    RobotCalibration,
    Segment,
    Segmentation,
    Segmentations,
)
from workbench.robotics.arm import Arm, WaypointFailure
from workbench.robotics.gripper import box_grasps, gripper_from_urdf
from workbench.robotics.kinematics import load_robot, tool_pose
from workbench.robotics.legs import RobotState
from workbench.robotics.pickplace import first_and_last, hanging_arm_m
from workbench.robotics.planbuilder import PlanBuilder, check_rests_seen
from workbench.robotics.poses import interpolate
from workbench.robotics.pushes import push
from workbench.robotics.settings import Limits, Settings
from workbench.scene import load_scene

CARTON_M = np.array([0.05, 0.06, 0.08])
TABLE = np.array([0.0, 0.0, 1.0, 0.0])  # the reference robot's base plane: z = 0
SAMPLES = Path(__file__).parents[1] / "sample_data"
REPLAYED = [
    ("push_pick_push", "demo"),
    ("regrasp", "demo"),
    ("dual", "demo"),
    ("push_pick_push_robot_error", "demo"),
    ("bundle", "demo1"),
    ("bundle", "demo2"),
    ("bundle", "demo3"),
]


def test_box_grasps_span_a_pair_of_opposite_faces() -> None:
    gripper = gripper_from_urdf(load_scene(SAMPLES / "push_pick_push").robots["left"].urdf)
    grasps = box_grasps(CARTON_M, gripper, clearance_m=0.01, depth_m=0.025)
    # closing along x (5 cm) or y (6 cm); z (8 cm) is too wide for the 8 cm gripper with
    # clearance. The approach comes through one of 4 faces or 4 edges across the closing axis,
    # the fingers either way round.
    assert len(grasps) == 2 * 8 * 2
    square = 0
    for grasp in grasps:
        rotation, point = grasp.T_object_from_tool[:3, :3], grasp.T_object_from_tool[:3, 3]
        closing = int(np.argmax(np.abs(rotation[:, 1])))
        assert closing in (0, 1) and np.isclose(abs(rotation[closing, 1]), 1.0)
        assert grasp.width_m == CARTON_M[closing]
        assert np.isclose(rotation[closing, 2], 0.0)  # the approach is across the closing axis
        assert np.all(np.abs(point) <= CARTON_M / 2)
        components = np.sort(np.abs(rotation[:, 2]))[::-1]
        if np.isclose(components[0], 1.0):  # square to a face: 2.5 cm inside it
            square += 1
            approach = int(np.argmax(np.abs(rotation[:, 2])))
            face = -np.sign(rotation[approach, 2]) * CARTON_M[approach] / 2
            assert np.isclose(abs(face - point[approach]), 0.025)
        else:  # through an edge, at 45 degrees to both faces
            assert np.allclose(components[:2], np.sqrt(0.5))
    assert square == 16


@pytest.fixture(scope="module")
def arm(request) -> Arm:
    client = p.connect(p.DIRECT)
    request.addfinalizer(lambda: p.disconnect(client))
    urdf = load_scene(SAMPLES / "push_pick_push").robots["left"].urdf
    robot = load_robot(client, urdf)
    return Arm("left", robot, np.eye(4), gripper_from_urdf(urdf), TABLE, Limits())


def _down(position: list[float]) -> np.ndarray:
    pose = np.diag([1.0, -1.0, -1.0, 1.0])
    pose[:3, 3] = position
    return pose


def test_waypoints_are_checked_by_forward_kinematics(arm: Arm) -> None:
    target = _down([0.5, 0.1, 0.05])
    joints = arm.solve(target, 0.08, arm.start_rad)
    reached = tool_pose(arm.robot, joints)
    assert np.linalg.norm(reached[:3, 3] - target[:3, 3]) <= arm.limits.position_tolerance_m
    with pytest.raises(WaypointFailure, match="out of reach"):
        arm.solve(_down([1.5, 0.0, 0.2]), 0.08, arm.start_rad)
    # within reach of the shoulder, but no posture points the tool down from right above it
    with pytest.raises(WaypointFailure, match="IK residual") as missed:
        arm.solve(_down([0.0, 0.0, 0.9]), 0.08, arm.start_rad)
    assert missed.value.check == "IK residual"
    with pytest.raises(WaypointFailure, match="table collision"):
        arm.solve(_down([0.5, 0.1, 0.002]), 0.08, arm.start_rad)


def test_a_return_to_the_start_posture_out_of_reach_is_a_planning_error(arm: Arm) -> None:
    settings = Settings.from_parameters({"safe_height_m": 2.0})
    builder = PlanBuilder([arm], settings, CARTON_M, TABLE, "demo")
    with pytest.raises(PlanningError, match="robot 'left' cannot lift to the safe height") as e:
        builder._park(arm)
    assert "at waypoint" in str(e.value) and "safe_height_m" in str(e.value)


def test_a_transit_whose_straight_lift_runs_a_joint_out_lifts_as_far_as_it_can(
    arm: Arm,
) -> None:
    """From a low posture with the wrist near its limit (where a push left the arm, 4 cm over
    a table 3 cm below the base), lifting straight up to the safe height flips the arm's
    posture 8 steps up; the transit lifts those 8 steps, then swings over the next contact,
    every posture of the swing clear of the table."""
    table = np.array([0.0, 0.0, 1.0, 0.03])
    low = Arm("left", arm.robot, np.eye(4), arm.gripper, table, Limits())
    builder = PlanBuilder([low], Settings.from_parameters({}), CARTON_M, table, "demo")
    posture = np.r_[[-1.52, -1.23, 1.95, -2.09, -1.93, 3.73, -2.0], low.start_rad[7:]]
    builder.states["left"] = RobotState(posture, 0.08)
    start = tool_pose(low.robot, posture)
    lift = interpolate(start, builder._at_safe_height(start), 0.01, 5.0)
    with pytest.raises(WaypointFailure, match="joint jump") as straight:
        low.follow(lift, np.full(len(lift), 0.08), posture)
    target, carton = _down([0.45, 0.1, 0.0]), np.eye(4)
    carton[:3, 3] = [0.6, -0.2, CARTON_M[2] / 2 - 0.03]
    samples = builder.transit_to(low, target, 0.08, carton)
    phases = samples.phases
    lifted = [pose for pose, phase in zip(samples.poses, phases, strict=True) if "lift" in phase]
    assert np.isclose(lifted[-1][2, 3], lift[straight.value.waypoint - 1][2, 3])
    swing = [q for q, phase in zip(samples.hints, phases, strict=True) if phase == "transit swing"]
    for joints in swing:
        low.clear_of_table(joints, 0.08)
    assert np.allclose(samples.poses[-1], target, atol=1e-3)


def test_a_push_of_an_object_not_resting_on_a_face_is_a_planning_error(arm: Arm) -> None:
    """A constrained segment over a tilted object (poses filled across a roll, say) cannot be
    pushed; it was a NaN pushing direction and a LinAlgError."""
    builder = PlanBuilder([arm], Settings.from_parameters({}), CARTON_M, TABLE, "demo")
    tilted = np.eye(4)
    tilted[:3, :3] = Rotation.from_euler("x", 43.0, degrees=True).as_matrix()
    tilted[:3, 3] = [0.5, 0.0, 0.05]
    path = np.stack([tilted, tilted])
    path[1, 0, 3] += 0.05
    with pytest.raises(PlanningError, match=r"segment 2 \(constrained\): the object starts 43 deg"):
        push(builder, 2, path)


def test_a_path_out_of_reach_fails_naming_segment_robot_check_and_waypoint(replayed) -> None:
    scene, run = replayed("push_pick_push")
    poses = PosePath.load(run.demo_path("demo", "poses.csv"))
    far = PosePath(
        poses.frames,
        poses.times_s,
        poses.positions_m + np.array([1.5, 0.0, 0.0]),
        poses.quaternions_xyzw,
        poses.valid,
    )
    planner = PluginManager.discover().get("planner", "pick-push").create()
    calibration = Calibration.load(run.calibration_path)
    segmentation = Segmentations.load(run.segments_path)["demo"]
    with pytest.raises(PlanningError) as failed:
        planner.plan(scene, calibration, "demo", far, segmentation, lambda *_: None)
    message = str(failed.value)
    assert "segment 1 (constrained)" in message and "robot 'left'" in message
    assert "out of reach at waypoint 0 (first contact)" in message


@pytest.mark.parametrize(("name", "demo"), REPLAYED)
def test_replay_reaches_the_demonstrated_goal(replayed, name: str, demo: str) -> None:
    _, run = replayed(name)
    result = ReplayResult.load(run.replay_path(demo))
    truth = {error.goal: error for error in result.goal_errors}["truth"]
    assert truth.position_error_m <= 0.005 and truth.orientation_error_deg <= 3.0, truth
    for deviation in result.segment_deviations:
        limit = 0.015 if deviation.kind == "constrained" else 0.010
        assert deviation.mean_m <= limit, deviation
    assert result.max_slip_m <= 0.002
    assert not result.events, result.events
    assert len(result.snapshots) == len(result.snapshot_times_s) >= 2


# The published replay figures (docs/results.md) as bounds, twice the largest figure measured on
# this machine and the earlier one (physics: the floating-point path alone moves a push's
# replay by a millimetre), and never past the goals: final position (mm) and orientation (deg)
# against the true goal, the largest mean path deviation of a segment (mm), the largest slip.
REPLAY_BOUNDS = {
    "push_pick_push": (3.8, 3.0, 6.0, 1.8),  # 1.35-1.9 mm, 1.2-2.1 deg, 3.0 mm, 0.9 mm
    "regrasp": (2.5, 0.6, 2.0, 0.6),  # 1.25 mm, 0.26 deg, 1.0 mm, 0.3 mm
    "dual": (5.0, 1.6, 2.8, 1.2),  # 2.0-2.6 mm, 0.1-0.8 deg, 1.4 mm, 0.6 mm
    "push_pick_push_robot_error": (5.0, 3.0, 12.0, 1.4),  # 2.4-3.4 mm, 0.8-2.3 deg, 6.0, 0.7
    "bundle": (2.9, 3.0, 2.2, 1.2),  # 0.9-1.5 mm, 0.8-1.5 deg, 1.1 mm, 0.6 mm
}


@pytest.mark.parametrize(("name", "demo"), REPLAYED)
def test_replay_holds_its_published_figures(replayed, name: str, demo: str) -> None:
    _, run = replayed(name)
    result = ReplayResult.load(run.replay_path(demo))
    truth = {error.goal: error for error in result.goal_errors}["truth"]
    position_mm, orientation_deg, deviation_mm, slip_mm = REPLAY_BOUNDS[name]
    assert 1000 * truth.position_error_m <= position_mm, truth
    assert truth.orientation_error_deg <= orientation_deg, truth
    assert max(1000 * d.mean_m for d in result.segment_deviations) <= deviation_mm
    assert 1000 * result.max_slip_m <= slip_mm


def test_the_dual_replay_lands_within_its_bound_on_poses_a_micrometre_off(replayed) -> None:
    """The replay is not chaotic: poses moved by a micrometre, which moves the plan's joints
    only slightly, still land the carton within the bound (open loop, the carton rocking in
    the grasp and falling flat on release moved the goal by 3 mm between such plans)."""
    scene, run = replayed("dual")
    poses = PosePath.load(run.demo_path("demo", "poses.csv"))
    shift = 1e-6 * np.random.default_rng(0).standard_normal(poses.positions_m.shape)
    moved = dataclasses.replace(poses, positions_m=poses.positions_m + shift)
    segmentation = Segmentations.load(run.segments_path)["demo"]
    manager = PluginManager.discover()
    planner = manager.get("planner", "pick-push").create()
    calibration = Calibration.load(run.calibration_path)
    plan = planner.plan(scene, calibration, "demo", moved, segmentation, lambda *_: None)
    world = world_of(scene.root, "demo", moved)
    executor = manager.get("executor", "pybullet").create()
    result = executor.execute(scene, plan, moved, segmentation, lambda *_: None, world=world)
    graded = graded_against_truth(dataclasses.replace(result, world=world), scene.root)
    truth = {error.goal: error for error in graded.goal_errors}["truth"]
    assert truth.position_error_m <= 0.005 and truth.orientation_error_deg <= 3.0, truth
    assert not result.events, result.events


def test_pushes_and_pick_and_place_follow_the_segments(replayed) -> None:
    _, run = replayed("push_pick_push")
    plan = Plan.load(run.plan_path("demo"))
    segments = Segmentations.load(run.segments_path)["demo"].segments
    moving = [
        (op.kind, segments[op.segment].kind) for op in plan.operations if op.kind != "transit"
    ]
    assert moving == [
        ("push", "constrained"),
        ("pick_place", "unconstrained"),
        ("push", "constrained"),
    ]
    assert ReplayResult.load(run.replay_path("demo")).feedback_used


def test_the_plan_names_its_demonstration_and_old_plan_files_still_load(
    replayed, tmp_path: Path
) -> None:
    _, run = replayed("push_pick_push")
    plan = Plan.load(run.plan_path("demo"))
    assert plan.demo == "demo" and plan.carries == []
    data = json.loads(run.plan_path("demo").read_text())
    del data["demo"], data["carries"]
    old = tmp_path / "plan.json"
    old.write_text(json.dumps(data))
    loaded = Plan.load(old)
    assert loaded.demo == "" and loaded.carries == []
    assert loaded.operations == plan.operations


def test_dual_uses_both_robots_in_their_calibrated_frames(replayed) -> None:
    _, run = replayed("dual")
    plan = Plan.load(run.plan_path("demo"))
    working = {op.robot for op in plan.operations if op.kind != "transit"}
    assert working == {"left", "right"}


def test_robot_error_is_cancelled_by_calibrating_in_the_robots_frame(replayed) -> None:
    _, run = replayed("push_pick_push_robot_error")
    result = ReplayResult.load(run.replay_path("demo"))
    # the joint offsets move the hand by millimetres: a plan made in true coordinates would miss
    # by that much, while the replay above still meets the figures
    assert result.uncalibrated_error_m > 0.004
    assert result.uncalibrated_error_m <= 0.0116  # 5.8 mm, within twice
    # cancelled: the replay ends nearer the true goal than the robot's own error
    truth = {error.goal: error for error in result.goal_errors}["truth"]
    assert truth.position_error_m < result.uncalibrated_error_m, truth
    # while the reconstruction, in the robot's frame, is off the true positions by that error
    poses = PosePath.load(run.demo_path("demo", "poses.csv"))
    true_positions = load_demo_truth(run.scene_root(), "demo").poses.positions_m
    offset_m = np.linalg.norm(poses.positions_m - true_positions, axis=1)[poses.valid]
    assert np.median(offset_m) > 0.004


def test_program_file_replays_to_the_same_result(replayed, tmp_path: Path) -> None:
    _, run = replayed("push_pick_push")
    program = run.program_path("demo")
    written = Program.load(program)
    saved = Plan.load(run.plan_path("demo"))
    assert written.demo == "demo" and written.scene_root.name == "push_pick_push"
    for loaded, original in zip(written.plan.operations, saved.operations, strict=True):
        assert loaded.phases == original.phases
        assert np.array_equal(loaded.joint_positions_rad, original.joint_positions_rad)
    assert program.with_suffix(".txt").read_text().count("\n") == len(saved.operations) + 1
    out = tmp_path / "replay.json"
    assert main(["replay", str(program), "--out-file", str(out)]) == 0
    again, first = ReplayResult.load(out), ReplayResult.load(run.replay_path("demo"))
    assert [e.position_error_m for e in again.goal_errors] == pytest.approx(
        [e.position_error_m for e in first.goal_errors], abs=1e-9
    )
    assert np.allclose(again.path.positions_m, first.path.positions_m, atol=1e-9)


def test_executor_needs_the_cell_section(replayed, tmp_path: Path) -> None:
    scene, run = replayed("push_pick_push")
    text = (scene.root / "scene.toml").read_text()
    (tmp_path / "scene").mkdir()
    cellless = text[: text.index("[cell]")]
    (tmp_path / "scene" / "scene.toml").write_text(cellless)
    for folder in ("calibration", "demonstrations"):
        (tmp_path / "scene" / folder).symlink_to(scene.root / folder)
    bare = load_scene(tmp_path / "scene")
    executor = PluginManager.discover().get("executor", "pybullet").create()
    plan = Plan.load(run.plan_path("demo"))
    poses = PosePath.load(run.demo_path("demo", "poses.csv"))
    segmentation = Segmentations.load(run.segments_path)["demo"]
    with pytest.raises(WorkbenchError, match=r"\[cell\]"):
        executor.execute(bare, plan, poses, segmentation, lambda *_: None)
    assert json.loads(run.record_path.read_text())["stages"]["executor"]["name"] == "pybullet"


def _calibration(scene, robots: dict[str, np.ndarray]) -> Calibration:
    return Calibration(
        scene.reference_robot, {}, {name: RobotCalibration(T) for name, T in robots.items()}
    )


def _plan_and_replay(scene, calibration, poses, segmentation):
    planner = PluginManager.discover().get("planner", "pick-push").create()
    plan = planner.plan(scene, calibration, "synthetic", poses, segmentation, lambda *_: None)
    executor = PluginManager.discover().get("executor", "pybullet").create()
    return plan, executor.execute(scene, plan, poses, segmentation, lambda *_: None)


def _assert_reached(result: ReplayResult) -> None:
    """Within 1 mm and 1 degree of the goal: the second carry steers the carton by its observed
    pose, so the set-down's error does not add to its own (open loop: up to 2.8 mm and 3.2
    degrees)."""
    goal = result.goal_errors[0]
    assert goal.position_error_m <= 0.001 and goal.orientation_error_deg <= 1.0, goal
    assert result.max_slip_m <= 0.002
    assert result.feedback_used


@pytest.mark.parametrize(
    "carry",
    [
        # 420 degrees about the vertical: more than the Panda's last joint turns (332 degrees)
        {"start_xy_m": (0.45, -0.15), "end_xy_m": (0.5, 0.15), "turn_deg": 420.0},
        # upside down: no grasp keeps the gripper above the table from start to end
        {
            "start_xy_m": (0.42, -0.15),
            "end_xy_m": (0.52, 0.14),
            "turn_deg": -180.0,
            "turn_axis": "x",
            "lift_m": 0.14,
        },
    ],
    ids=["wrist range", "upside down"],
)
def test_a_carry_no_single_grasp_can_do_takes_a_set_down_and_a_regrasp(carry: dict) -> None:
    scene = load_scene(SAMPLES / "push_pick_push")
    poses, segmentation = carry_demonstration(**carry)
    plan, result = _plan_and_replay(
        scene, _calibration(scene, {"left": np.eye(4)}), poses, segmentation
    )
    kinds = [op.kind for op in plan.operations if op.kind != "transit"]
    assert kinds == ["pick_place", "regrasp"]
    _assert_reached(result)


def test_a_carry_out_of_one_robots_reach_is_handed_over_through_the_table() -> None:
    # from 0.3 m in front of the left robot to 0.3 m in front of the right one, 1.2 m apart
    scene = load_scene(SAMPLES / "dual")
    right = np.eye(4)
    right[:3, :3] = Rotation.from_euler("z", 180.0, degrees=True).as_matrix()
    right[0, 3] = 1.2
    calibration = _calibration(scene, {"left": np.eye(4), "right": right})
    poses, segmentation = carry_demonstration((0.3, -0.1), (0.9, 0.1), turn_deg=0.0)
    plan, result = _plan_and_replay(scene, calibration, poses, segmentation)
    working = [(op.kind, op.robot) for op in plan.operations if op.kind != "transit"]
    assert working == [("pick_place", "left"), ("handover", "right")]
    _assert_reached(result)


def test_a_box_too_wide_for_the_gripper_is_refused_naming_the_span() -> None:
    scene = load_scene(SAMPLES / "push_pick_push")
    wide = dataclasses.replace(
        scene, object=dataclasses.replace(scene.object, size_m=(0.1, 0.12, 0.08))
    )
    poses, segmentation = carry_demonstration((0.45, -0.1), (0.5, 0.1), turn_deg=0.0)
    planner = PluginManager.discover().get("planner", "pick-push").create()
    calibration = _calibration(wide, {"left": np.eye(4)})
    with pytest.raises(
        PlanningError, match=r"gripper span: the object's closest faces are 0\.080 m"
    ):
        planner.plan(wide, calibration, "synthetic", poses, segmentation, lambda *_: None)


# The segments' end pose errors against the true pose at each segment's end (docs/results.md)
# as bounds, twice the largest measured over the scene's segments and at least 1 mm and 1 deg:
# position (mm), orientation (deg); then the segments the replay must report short of their
# demonstrated end pose, and whether those are all (False where another segment ends within
# 0.6 mm or 0.6 deg of the tolerance, as push_pick_push's last push, 1.4 deg off here and up to
# 2.1 deg on another machine).
SEGMENT_END_BOUNDS = {
    "push_pick_push": (7.0, 18.6, set(), False),  # 0.1-0.5 mm, 0.4-1.4 deg (the corner push
    # ended 9.3 deg off before the program was timed against the joints' limits)
    "regrasp": (2.6, 1.0, set(), True),  # 1.3 mm, 0.3 deg
    "dual": (5.2, 1.0, set(), True),  # 1.3-2.6 mm, 0.1-0.2 deg
    "push_pick_push_robot_error": (7.8, 5.0, set(), False),  # 0.5-3.9 mm, 0.7-2.5 deg
    "bundle": (1.6, 2.2, set(), False),  # 0.2-0.8 mm, 0.6-1.1 deg (demo2 1.7 deg vs 2.0)
}


@pytest.mark.parametrize(("name", "demo"), REPLAYED)
def test_replay_segments_end_within_their_published_errors(replayed, name: str, demo: str) -> None:
    """Every followed segment has its end pose error against the true pose, within the bound;
    the last one's is the final error against the true goal (the carton rests after it); the
    published shortfalls are reported."""
    _, run = replayed(name)
    result = ReplayResult.load(run.replay_path(demo))
    position_mm, orientation_deg, short, only = SEGMENT_END_BOUNDS[name]
    ends = [d.end_error("truth") for d in result.segment_deviations]
    assert all(end is not None for end in ends), result.segment_deviations
    assert max(1000 * end.position_error_m for end in ends) <= position_mm, ends
    assert max(end.orientation_error_deg for end in ends) <= orientation_deg, ends
    goal = {error.goal: error for error in result.goal_errors}["truth"]
    assert abs(ends[-1].position_error_m - goal.position_error_m) <= 1e-4, (ends[-1], goal)
    assert abs(ends[-1].orientation_error_deg - goal.orientation_error_deg) <= 0.1
    found = {shortfall.segment for shortfall in result.shortfalls}
    assert found == short if only else short <= found, result.shortfalls


def test_a_rest_the_cameras_never_posed_is_refused() -> None:
    """The object set down where no frame has its pose: the filled path would hold the last
    pose seen, mid-carry, so the planner refuses, naming the rest and the last frame seen."""
    frames = np.arange(60)
    positions = np.tile([0.5, 0.0, 0.03], (60, 1))
    positions[20:40, 2] += np.linspace(0.0, 0.1, 20)
    valid = frames < 30
    poses = PosePath(frames, frames / 30, positions, np.tile([0, 0, 0, 1.0], (60, 1)), valid)
    segments = [Segment("rest", 0, 19), Segment("unconstrained", 20, 39), Segment("rest", 40, 59)]
    segmentation = Segmentation(segments, np.array([[0.0, 0.0, 1.0, 0.0]]))
    with pytest.raises(PlanningError, match=r"segment 2 \(rest, frames 40-59\).*frame 29"):
        check_rests_seen(poses, segmentation)
    check_rests_seen(dataclasses.replace(poses, valid=frames != 45), segmentation)  # one is enough


def test_a_carry_rolling_the_box_about_a_grasps_closing_axis_swings_it_from_that_grasp() -> None:
    """Rolled 90 degrees about its x axis, a box held from above by its x faces swings out
    from between the fingers by the tool point's depth (its centre off the contact line),
    while held by its y faces it keeps its centre under the contacts."""
    size = np.array([0.05, 0.06, 0.08])
    gripper = gripper_from_urdf(load_scene(SAMPLES / "push_pick_push").robots["left"].urdf)
    grasps = {g.name: g for g in box_grasps(size, gripper, 0.01, 0.025)}
    roll = Rotation.from_euler("x", np.linspace(0.0, 90.0, 10)[:, None], degrees=True).as_matrix()
    path = np.tile(np.eye(4), (10, 1, 1))
    path[:, :3, :3] = roll
    up = np.array([0.0, 0.0, 1.0])
    depth_m = size[2] / 2 - 0.025  # the tool point's height above the centre
    assert hanging_arm_m(path, grasps["close x, from +z"], up) == pytest.approx(depth_m)
    assert hanging_arm_m(path, grasps["close y, from +z"], up) == pytest.approx(0.0, abs=1e-12)
    assert hanging_arm_m(path[:1], grasps["close x, from +z"], up) == pytest.approx(0.0, abs=1e-12)


def test_a_refused_carry_lists_its_first_and_last_attempts() -> None:
    attempts = [f"attempt {n}" for n in range(30)]
    shown = first_and_last(attempts, 12)
    assert shown[:6] == attempts[:6] and shown[-6:] == attempts[-6:]
    assert shown[6] == "... 18 more ..." and len(shown) == 13
    assert first_and_last(attempts[:12], 12) == attempts[:12]
