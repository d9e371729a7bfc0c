"""Programming from the demonstrator's hand on the shipped `bundle` scene: grasp and release
events, the hand trajectory bundle and the `hand-mimic` planner, graded against truth/."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from workbench.errors import PlanningError
from workbench.framework.plugins import PluginManager
from workbench.framework.runfolder import RunFolder
from workbench.framework.stages import no_progress
from workbench.grading.truth import gripper_errors, load_true_gripper
from workbench.model import (
    Calibration,
    MarkerPath,
    Plan,
    PosePath,
    ReplayResult,
    Segmentations,
    TrajectoryBundle,
)
from workbench.robotics.hand import HAND_MARKERS, gripper_path
from workbench.robotics.hand_events import carries, phases
from workbench.scene import load_scene
from workbench.trajectory.align import align_paths
from workbench_plugins.hand.bundle import hand_components

SAMPLES = Path(__file__).parents[1] / "sample_data"
DEMOS = ["demo1", "demo2", "demo3"]
HAND_PLANNING = {"bundle_selector": "hand-energy", "planner": "hand-mimic"}
ALIGNMENT_STEP_M = 0.005  # the bundle selectors' default


@pytest.fixture(scope="module")
def hand_run(replayed):
    """`bundle` through every stage with the hand's bundle selector and planner."""
    return replayed("bundle", **HAND_PLANNING)


def _gripper(scene, run, demo: str):
    markers = MarkerPath.load(run.demo_path(demo, "markers.csv"))
    return gripper_path(markers, scene.hand.geometry)


@pytest.mark.parametrize("demo", DEMOS)
def test_grasp_and_release_are_found_within_two_frames(hand_run, demo: str) -> None:
    scene, run = hand_run
    segmentation = Segmentations.load(run.segments_path)[demo]
    [carry] = carries(_gripper(scene, run, demo), segmentation, scene.fps)
    true = load_true_gripper(SAMPLES / "bundle", demo)
    opening = true.opening_m
    closed = true.frames[opening <= opening.min() + 1e-6]  # the truth: the fingers on the carton
    assert carry.from_opening
    assert abs(carry.grasp - closed[0]) <= 2 and abs(carry.release - closed[-1]) <= 2
    assert carry.approach_start < carry.grasp and carry.retreat_end > carry.release
    labels = phases([carry], len(opening))
    assert labels[carry.grasp] == "transport" and labels[carry.grasp - 1] == "approach"
    assert labels[carry.release + 1] == "retreat" and labels[0] == "wait"


@pytest.mark.parametrize("demo", DEMOS)
def test_the_hand_gives_the_gripper_within_the_figures_while_it_acts(hand_run, demo) -> None:
    scene, run = hand_run
    gripper = _gripper(scene, run, demo)
    [carry] = carries(gripper, Segmentations.load(run.segments_path)[demo], scene.fps)
    true = load_true_gripper(SAMPLES / "bundle", demo)
    acting = np.arange(carry.approach_start, carry.retreat_end + 1)
    seen = acting[gripper.valid[acting]]
    assert len(seen) >= 0.9 * len(acting)  # 91-93%
    rows = np.searchsorted(true.frames, seen)  # the truth's rows of those frames
    assert np.array_equal(true.frames[rows], seen)
    errors = gripper_errors(gripper, seen, true, rows)
    assert errors["tool_rms_mm"] <= 2.9  # 0.5-1.9 mm
    assert errors["approach_rms_deg"] <= 0.38  # 0.22-0.25 deg
    assert errors["opening_rms_mm"] <= 0.68  # 0.39-0.45 mm


def test_hand_mimic_replays_every_demonstration_within_the_figures(hand_run) -> None:
    _, run = hand_run
    for demo in DEMOS:
        result = ReplayResult.load(run.replay_path(demo))
        goal = next(error for error in result.goal_errors if error.goal == "truth")
        assert goal.position_error_m <= 0.005 and goal.orientation_error_deg <= 3.0, demo
        assert not [event for event in result.events if event.kind == "contact lost"]
        # the published figures, within twice (physics): 0.2-2.3 mm, 0.4-0.8 deg; mean path
        # deviation 0.7-1.1 mm, slip 0.3-0.8 mm; no event at all, as for pick-push
        assert goal.position_error_m <= 0.0046 and goal.orientation_error_deg <= 1.6, demo
        for deviation in result.segment_deviations:
            assert deviation.mean_m <= 0.0023, (demo, deviation)
        assert result.max_slip_m <= 0.0016, demo
        assert not result.events, (demo, result.events)
        assert len(result.snapshots) == len(result.snapshot_times_s) >= 2, demo


def test_hand_mimic_saves_the_carries_it_followed(hand_run) -> None:
    scene, run = hand_run
    for demo in DEMOS:
        plan = Plan.load(run.plan_path(demo))
        segmentation = Segmentations.load(run.segments_path)[demo]
        assert plan.demo == demo
        assert plan.carries == carries(_gripper(scene, run, demo), segmentation, scene.fps)


def _select(scene, run, markers: dict[str, MarkerPath]) -> TrajectoryBundle:
    selector = PluginManager.discover().get("bundle_selector", "hand-energy").create()
    poses = {demo: PosePath.load(run.demo_path(demo, "poses.csv")) for demo in markers}
    calibration = Calibration.load(run.calibration_path)
    return selector.select(scene, calibration, poses, no_progress, markers=markers)


def test_the_hand_bundle_chooses_the_cheapest_feasible_member(hand_run) -> None:
    _, run = hand_run
    bundle = TrajectoryBundle.load(run.bundle_path)
    feasible = [member for member in bundle.members if member.feasible]
    assert feasible and bundle.selected == min(feasible, key=lambda m: m.cost_m2).demo
    assert bundle.components == list(HAND_MARKERS)
    assert bundle.component_positions_m.shape[:2] == (3, len(DEMOS))


def test_the_next_member_is_chosen_when_the_cheapest_is_out_of_reach(hand_run) -> None:
    scene, run = hand_run
    markers = {demo: MarkerPath.load(run.demo_path(demo, "markers.csv")) for demo in DEMOS}
    first = _select(scene, run, markers)
    costs = {member.demo: member.cost_m2 for member in first.members}
    cheapest = first.selected
    moved = markers[cheapest]
    far = moved.positions_m + np.array([1.5, 0.0, 0.0])
    markers[cheapest] = dataclasses.replace(moved, positions_m=far)
    second = _select(scene, run, markers)
    refused = next(member for member in second.members if member.demo == cheapest)
    assert not refused.feasible and "robot 'left'" in refused.reason
    rest = {demo: cost for demo, cost in costs.items() if demo != cheapest}
    assert second.selected == min(rest, key=rest.get)


def test_a_member_is_chosen_whole_never_its_markers_mixed(hand_run) -> None:
    """Made so that each hand marker alone would pick another demonstration: the wrist is
    cheapest in one, thumb and index in another; the choice is one demonstration's markers,
    by their summed cost."""
    scene, run = hand_run
    markers = {demo: MarkerPath.load(run.demo_path(demo, "markers.csv")) for demo in DEMOS}
    geometry = scene.hand.geometry
    generator = np.random.default_rng(5)
    wrist, thumb = (markers["demo1"].marker_names.index(name) for name in ("wrist", "thumb"))
    shaky = {"demo1": thumb, "demo2": wrist}  # a jittering marker costs more
    for demo, column in shaky.items():
        positions = markers[demo].positions_m.copy()
        positions[:, column] += generator.normal(0.0, 0.004, positions[:, column].shape)
        markers[demo] = dataclasses.replace(markers[demo], positions_m=positions)
    bundle = _select(scene, run, markers)
    energy = {
        demo: {
            part: float(np.nansum(np.diff(path, axis=0) ** 2))
            for part, path in hand_components(
                markers[demo], gripper_path(markers[demo], geometry)
            ).items()
        }
        for demo in DEMOS
    }
    by_marker = {part: min(DEMOS, key=lambda d: energy[d][part]) for part in HAND_MARKERS}
    assert len(set(by_marker.values())) > 1  # a choice per marker would mix demonstrations
    selected = bundle.selected
    assert selected is not None
    index = [member.demo for member in bundle.members].index(selected)
    own = hand_components(markers[selected], gripper_path(markers[selected], geometry))
    for component, part in enumerate(bundle.components):  # the chosen member's own markers
        _, aligned = align_paths([own[part]], len(bundle.progress), ALIGNMENT_STEP_M)
        assert np.allclose(bundle.component_positions_m[component, index], aligned[0])
    feasible = [member for member in bundle.members if member.feasible]
    assert selected == min(feasible, key=lambda member: member.cost_m2).demo


def test_a_carry_without_the_hands_opening_grasps_when_the_object_starts_moving(
    run_dir,
) -> None:
    """On push_pick_push the carton hides the index marker from one camera all through the
    carry: with no opening to show the grasp, the object's own start and stop stand for it,
    and hand-mimic refuses to guess the grip."""
    scene = load_scene(SAMPLES / "push_pick_push")
    run = RunFolder(run_dir)
    segmentation = Segmentations.load(run.segments_path)["demo"]
    found = carries(_gripper(scene, run, "demo"), segmentation, scene.fps)
    carried = [i for i, s in enumerate(segmentation.segments) if s.kind == "unconstrained"]
    assert [carry.segment for carry in found] == carried
    for carry in found:
        segment = segmentation.segments[carry.segment]
        assert not carry.from_opening and np.isnan(carry.holding_opening_m)
        assert (carry.grasp, carry.release) == (segment.start, segment.end)
    planner = PluginManager.discover().get("planner", "hand-mimic").create()
    poses = PosePath.load(run.demo_path("demo", "poses.csv"))
    markers = MarkerPath.load(run.demo_path("demo", "markers.csv"))
    calibration = Calibration.load(run.calibration_path)
    with pytest.raises(PlanningError, match=r"segment 3 \(unconstrained\): the hand's thumb"):
        planner.plan(scene, calibration, "demo", poses, segmentation, no_progress, markers=markers)
