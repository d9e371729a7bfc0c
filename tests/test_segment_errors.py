"""Per-segment replay figures: orientation deviations, end pose errors against the demonstrated
and the true pose, and the segments whose end pose the replay did not reach, with their cause:
on synthetic replays (no physics) and end to end on the short scene."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from workbench.errors import MalformedOutputError
from workbench.framework import contracts
from workbench.framework.cli import main
from workbench.framework.plugins import PluginManager
from workbench.framework.table import ENTRIES
from workbench.grading.replay import graded_against_truth, world_of
from workbench.model import (
    GoalError,
    Operation,
    Plan,
    PosePath,
    ReplayEvent,
    ReplayResult,
    Segment,
    Segmentation,
    Segmentations,
    Shortfall,
)
from workbench.scene import load_scene
from workbench_plugins.replay.segments import Trace, segment_deviation, shortfalls_of

SHORT_SCENE = Path(__file__).parent / "fixtures" / "scenes" / "short_push"
FPS = 15.0
START_M, END_M = np.array([0.4, -0.1, 0.04]), np.array([0.5, 0.0, 0.04])
TURN_DEG = 30.0
PUSH_S = (2.0, 8.0)  # the push phase of the synthetic plan
SEGMENTS = [Segment("rest", 0, 4), Segment("constrained", 5, 34), Segment("rest", 35, 39)]
TOLERANCE_M, TOLERANCE_DEG = 0.003, 2.0


def _poses(progress: np.ndarray, times_s: np.ndarray, turn_deg: float = TURN_DEG) -> PosePath:
    """The carton sliding from START_M to END_M turning `turn_deg` about the vertical, at each
    `progress` in [0, 1]."""
    yaw = Rotation.from_euler("z", (turn_deg * progress)[:, None], degrees=True)
    return PosePath(
        np.arange(len(times_s)),
        times_s,
        START_M + progress[:, None] * (END_M - START_M),
        yaw.as_quat(),
        np.ones(len(times_s), bool),
    )


def _demonstration() -> PosePath:
    """40 frames: rest (0-4), the slide (5-34), rest (35-39)."""
    progress = np.clip((np.arange(40) - 5) / 29, 0.0, 1.0)
    return _poses(progress, np.arange(40) / FPS)


def _push_progress(times_s: np.ndarray) -> np.ndarray:
    """How far through the slide the push phase PUSH_S is at each time, in [0, 1]."""
    return np.clip((times_s - PUSH_S[0]) / (PUSH_S[1] - PUSH_S[0]), 0.0, 1.0)


def _replayed(turn_deg: float = TURN_DEG, stop: float = 1.0) -> PosePath:
    """The replayed carton at 30 Hz over 12 s: the slide during the push phase, stopping at
    progress `stop`, turning `turn_deg` by its end."""
    times_s = np.arange(0.0, 12.0, 1 / 30)
    return _poses(np.minimum(_push_progress(times_s), stop), times_s, turn_deg)


def _operation(kind: str, segment: int | None, times_s: np.ndarray, phases: list[str]):
    """An operation of robot `left` whose object follows the demonstrated slide in PUSH_S."""
    count = len(times_s)
    planned = _poses(_push_progress(times_s), times_s)
    return Operation(
        kind, "left", "demo", segment, kind, times_s, np.zeros((count, 3)),
        np.tile([0, 0, 0, 1.0], (count, 1)), np.zeros((count, 7)), np.zeros(count),
        planned.positions_m, planned.quaternions_xyzw, phases,
    )  # fmt: skip


def _plan() -> Plan:
    """One push of segment 1 (transit to 2 s, push 2-8 s, settle to 10 s), a transit after."""
    times_s = np.arange(0.0, 10.05, 0.1)
    phases = [
        "transit" if t < PUSH_S[0] else "push" if t <= PUSH_S[1] else "settle" for t in times_s
    ]
    after = np.array([10.1, 11.0])
    return Plan(
        "left",
        ["left"],
        [
            _operation("push", 1, times_s, phases),
            _operation("transit", None, after, ["transit"] * 2),
        ],
    )


def _figures(replayed: PosePath, events=(), slips_m=None) -> tuple:
    """The segment's deviation and the shortfalls of a synthetic replay."""
    poses, plan = _demonstration(), _plan()
    deviation = segment_deviation(1, SEGMENTS[1], poses, replayed, plan)
    trace = Trace(plan, poses, replayed, list(events), slips_m or {})
    return deviation, shortfalls_of([deviation], SEGMENTS, trace, TOLERANCE_M, TOLERANCE_DEG)


def test_a_replay_following_the_demonstration_has_no_deviation_and_no_shortfall() -> None:
    deviation, shortfalls = _figures(_replayed())
    assert deviation.mean_m < 1e-3 and deviation.max_deg < 0.6, deviation
    assert deviation.end_frame == 34 and deviation.end_time_s == pytest.approx(12.0, abs=0.05)
    end = deviation.end_error("reconstructed")
    assert end.position_error_m < 1e-9 and end.orientation_error_deg < 1e-6
    assert shortfalls == []


def test_a_push_turning_10_deg_too_far_shows_in_the_orientation_figures_and_a_shortfall() -> None:
    """The path is the demonstrated one, position for position, but the carton turns 40 deg
    instead of 30: the orientation deviation grows along the segment to 10 deg, the end pose
    is 10 deg off, and the shortfall says how the turns compare."""
    deviation, shortfalls = _figures(_replayed(turn_deg=40.0))
    assert deviation.mean_m < 1e-3
    assert deviation.max_deg == pytest.approx(10.0, abs=0.5)
    assert 3.0 < deviation.mean_deg < 7.0  # the offset grows with the progress of the push
    end = deviation.end_error("reconstructed")
    assert end.orientation_error_deg == pytest.approx(10.0, abs=1e-6)
    (shortfall,) = shortfalls
    assert (shortfall.segment, shortfall.kind) == (1, "constrained")
    assert shortfall.orientation_error_deg == end.orientation_error_deg
    assert shortfall.cause == (
        "no cause recorded (the carton turned 40.0 deg about the vertical, the demonstration "
        "30.0 deg)"
    )
    assert shortfall.text().startswith("segment 1 (constrained) ended 0.0 mm, 10.0 deg off: ")


def test_a_push_whose_carton_stops_half_way_lost_contact() -> None:
    deviation, shortfalls = _figures(_replayed(stop=0.5))
    end = deviation.end_error("reconstructed")
    half_m = 0.5 * np.linalg.norm(END_M - START_M)
    assert end.position_error_m == pytest.approx(half_m, abs=1e-9)
    (shortfall,) = shortfalls
    assert shortfall.position_error_m == pytest.approx(half_m, abs=1e-9)
    assert shortfall.cause.startswith("the push lost contact at 5.0 s (left: push)"), shortfall


def test_a_toppled_carton_an_event_and_a_slip_are_named_as_causes() -> None:
    replayed = _replayed()
    tipped = Rotation.from_euler("x", 90, degrees=True) * Rotation.from_quat(
        replayed.quaternions_xyzw[-1]
    )
    replayed.quaternions_xyzw[-30:] = tipped.as_quat()
    events = [
        ReplayEvent(6.0, "joint limit", "left", "panda_joint4"),
        ReplayEvent(11.5, "table collision", "left", "after the segment's operations"),
    ]
    _, (shortfall,) = _figures(replayed, events, {1: 0.005})
    assert shortfall.cause.split("; ") == [
        "the carton toppled (its up axis ends 90 deg from the demonstrated one)",
        "joint limit (left: panda_joint4) at 6.0 s",
        "table collision (left: after the segment's operations) at 11.5 s",
        "the carton slipped 5.0 mm in the grasp",
    ]


def test_a_segment_no_operation_follows_has_no_figures() -> None:
    poses, replayed = _demonstration(), _replayed()
    plan = dataclasses.replace(_plan(), operations=_plan().operations[1:])
    deviation = segment_deviation(1, SEGMENTS[1], poses, replayed, plan)
    assert np.isnan(deviation.mean_m) and np.isnan(deviation.mean_deg)
    assert deviation.end_errors == []
    assert (
        shortfalls_of([deviation], SEGMENTS, Trace(plan, poses, replayed, [], {}), 1e-3, 1.0) == []
    )


def test_the_end_errors_against_truth_are_added_where_the_scene_has_truth(tmp_path: Path) -> None:
    poses, plan, replayed = _demonstration(), _plan(), _replayed()
    truth = dataclasses.replace(poses, positions_m=poses.positions_m + np.array([0.002, 0.0, 0.0]))
    truth.save(tmp_path / "truth" / "demo" / "poses.csv")
    deviation = segment_deviation(1, SEGMENTS[1], poses, replayed, plan)
    result = ReplayResult(
        "demo", [], [deviation], [], 0.0, True, 0.0, replayed, np.zeros(0),
        np.zeros((0, 1, 1, 3), np.uint8),
    )  # fmt: skip
    (graded,) = graded_against_truth(result, tmp_path).segment_deviations
    assert [error.goal for error in graded.end_errors] == ["reconstructed", "truth"]
    assert graded.end_error("truth").position_error_m == pytest.approx(0.002, abs=1e-9)
    assert graded_against_truth(result, tmp_path / "elsewhere") is result


def test_the_summary_line_names_each_shortfall() -> None:
    figures = {
        "reconstructed_goal": {"position_mm": 4.0, "orientation_deg": 10.0},
        "path_deviation_mm": {"1 constrained": 1.2},
        "events": [],
    }
    shortfall = Shortfall(2, "constrained", 0.0041, 10.0, "no cause recorded")
    line = ENTRIES["executor"].headline({"demo": {**figures, "shortfalls": [shortfall.text()]}})
    assert line.endswith(
        "; short of the demonstration: segment 2 (constrained) ended 4.1 mm, 10.0 deg off: "
        "no cause recorded"
    )
    assert "short of" not in ENTRIES["executor"].headline({"demo": figures})  # an older run.json


@pytest.fixture(scope="module")
def short_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The short scene run end to end."""
    out = tmp_path_factory.mktemp("short") / "run"
    assert main(["run", str(SHORT_SCENE), "--out", str(out), "--no-report"]) == 0
    return out


def test_the_short_scene_replay_reports_orientation_and_end_errors(short_run: Path) -> None:
    """Each moving segment has its orientation deviation and its end pose error against the
    demonstrated and the true pose; the last segment's end errors agree with the goal errors
    (the carton rests after it; its end pose is the replay's final pose)."""
    result = ReplayResult.load(short_run / "demo" / "replay.json")
    *_, last = result.segment_deviations
    for deviation in result.segment_deviations:
        assert np.isfinite([deviation.mean_deg, deviation.max_deg]).all(), deviation
        assert 0.0 <= deviation.mean_deg <= deviation.max_deg < 10.0, deviation
        assert [error.goal for error in deviation.end_errors] == ["reconstructed", "truth"]
    goals = {error.goal: error for error in result.goal_errors}
    for goal, (mm, deg) in {"truth": (0.1, 0.1), "reconstructed": (1.0, 1.0)}.items():
        end = last.end_error(goal)
        assert abs(end.position_error_m - goals[goal].position_error_m) <= mm / 1000, goal
        assert abs(end.orientation_error_deg - goals[goal].orientation_error_deg) <= deg, goal
    record = json.loads((short_run / "run.json").read_text())
    figures = record["stages"]["executor"]["figures"]["demo"]
    assert figures["shortfalls"] == [shortfall.text() for shortfall in result.shortfalls]


def _cut_short(plan: Plan) -> Plan:
    """The plan with its last push stopped half way through its push phase, the hand left
    where it stopped, and nothing after it."""
    last = max(i for i, op in enumerate(plan.operations) if op.kind == "push")
    op = plan.operations[last]
    pushing = np.flatnonzero(np.array(op.phases) == "push")
    keep = slice(0, pushing[len(pushing) // 2] + 1)
    arrays = ("times_s", "positions_m", "quaternions_xyzw", "joint_positions_rad")
    arrays += ("gripper_opening_m", "object_positions_m", "object_quaternions_xyzw", "phases")
    cut = dataclasses.replace(op, **{name: getattr(op, name)[keep] for name in arrays})
    return dataclasses.replace(plan, operations=[*plan.operations[:last], cut])


def test_a_plan_whose_last_push_is_cut_short_falls_short_naming_the_segment(
    short_run: Path,
) -> None:
    scene = load_scene(SHORT_SCENE)
    plan = _cut_short(Plan.load(short_run / "demo" / "plan.json"))
    poses = PosePath.load(short_run / "demo" / "poses.csv")
    segmentation: Segmentation = Segmentations.load(short_run / "segments.json")["demo"]
    executor = PluginManager.discover().get("executor", "pybullet").create()
    world = world_of(scene.root, "demo", poses)
    result = executor.execute(scene, plan, poses, segmentation, lambda *_: None, world=world)
    pushed = plan.operations[-1].segment
    (shortfall,) = result.shortfalls
    end = result.segment_deviations[-1].end_error("reconstructed")
    assert (shortfall.segment, shortfall.kind) == (pushed, "constrained")
    assert shortfall.position_error_m == end.position_error_m > 0.03  # about half the push
    assert shortfall.cause
    assert shortfall.text().startswith(f"segment {pushed} (constrained) ended ")


@pytest.mark.parametrize(
    ("change", "expected"),
    [
        ({"shortfalls": [Shortfall(7, "constrained", 0.01, 1.0, "x")]}, "segment 7"),
        ({"shortfalls": [Shortfall(1, "constrained", np.nan, 1.0, "x")]}, "shortfalls NaN"),
        ({"shortfalls": [Shortfall(1, "constrained", 0.01, 1.0, "")]}, "an empty cause"),
    ],
    ids=["segment out of range", "NaN miss", "no cause"],
)
def test_the_replay_contract_refuses_a_malformed_shortfall(change: dict, expected: str) -> None:
    poses, plan, replayed = _demonstration(), _plan(), _replayed()
    deviation = segment_deviation(1, SEGMENTS[1], poses, replayed, plan)
    result = ReplayResult(
        "demo", [GoalError("reconstructed", 0.0, 0.0)], [deviation], [], 0.0, True, 0.0,
        replayed, np.zeros(0), np.zeros((0, 1, 1, 3), np.uint8), **change,
    )  # fmt: skip
    with pytest.raises(MalformedOutputError, match=expected):
        contracts.check_replay(result, "demo", Segmentation(SEGMENTS, np.zeros((0, 4))))


def test_a_carton_that_leaves_the_table_is_an_event_and_the_shortfalls_cause(
    short_run: Path,
) -> None:
    """Started beside the table, the carton falls to the floor: the replay says so once,
    when it happened and where the carton was, and the shortfall gives it as the cause."""
    scene = load_scene(SHORT_SCENE)
    plan = Plan.load(short_run / "demo" / "plan.json")
    poses = PosePath.load(short_run / "demo" / "poses.csv")
    segmentation: Segmentation = Segmentations.load(short_run / "segments.json")["demo"]
    executor = PluginManager.discover().get("executor", "pybullet").create()
    start = world_of(scene.root, "demo", poses)
    beside = dataclasses.replace(
        start, start_position_m=start.start_position_m + np.array([2.0, 0, 0])
    )
    result = executor.execute(scene, plan, poses, segmentation, lambda *_: None, world=beside)
    (off,) = [event for event in result.events if event.kind == "off the table"]
    assert off.time_s < 0.1 and off.robot == plan.operations[0].robot
    assert "the carton's centre at (" in off.detail
    assert any("off the table" in shortfall.cause for shortfall in result.shortfalls)
