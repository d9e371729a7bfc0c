"""The data model: every record saves and loads back exactly; bad shapes are refused."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from workbench.errors import DataFileError
from workbench.model import (
    BundleMember,
    Calibration,
    CalibrationQuality,
    CameraCalibration,
    GoalError,
    GridObservation,
    MarkerPath,
    Operation,
    PixelTracks,
    Plan,
    PosePath,
    Program,
    ReplayEvent,
    ReplayResult,
    RobotCalibration,
    Segment,
    Segmentation,
    Segmentations,
    SegmentDeviation,
    Shortfall,
    TrajectoryBundle,
)

FLOATS = st.floats(allow_infinity=False, width=64)  # NaN included: it marks missing values
FINITE = st.floats(-1e6, 1e6, allow_nan=False)
NAMES = st.text("abcdefghijklmnopqrstuvwxyz_-", min_size=1, max_size=8)


def float_arrays(*shape: int) -> st.SearchStrategy[np.ndarray]:
    return arrays(np.float64, shape, elements=FLOATS)


def bool_arrays(*shape: int) -> st.SearchStrategy[np.ndarray]:
    return arrays(np.bool_, shape)


@st.composite
def pixel_tracks(draw) -> PixelTracks:
    cameras = draw(st.lists(NAMES, min_size=1, max_size=3, unique=True))
    markers = draw(st.lists(NAMES, min_size=1, max_size=4, unique=True))
    frames = draw(st.integers(0, 6))
    shape = (len(cameras), len(markers), frames)
    return PixelTracks(
        cameras,
        markers,
        draw(FINITE),
        draw(float_arrays(*shape, 2)),
        draw(bool_arrays(*shape)),
        draw(bool_arrays(*shape)),
    )


@st.composite
def marker_paths(draw) -> MarkerPath:
    markers = draw(st.lists(NAMES, min_size=1, max_size=4, unique=True))
    frames = draw(st.lists(st.integers(0, 10_000), max_size=6, unique=True).map(sorted))
    shape = (len(frames), len(markers))
    return MarkerPath(
        markers,
        np.array(frames, dtype=int),
        draw(float_arrays(*shape, 3)),
        draw(float_arrays(*shape)),
        draw(bool_arrays(*shape)),
        draw(float_arrays(*shape)),
        draw(bool_arrays(*shape)),
    )


@st.composite
def pose_paths(draw) -> PosePath:
    count = draw(st.integers(0, 6))
    return PosePath(
        np.arange(count),
        draw(float_arrays(count)),
        draw(float_arrays(count, 3)),
        draw(float_arrays(count, 4)),
        draw(bool_arrays(count)),
    )


@st.composite
def calibrations(draw) -> Calibration:
    robots = draw(st.lists(NAMES, min_size=1, max_size=3, unique=True))
    cameras = draw(st.lists(NAMES, min_size=2, max_size=3, unique=True))
    return Calibration(
        reference_robot=robots[0],
        cameras={
            name: CameraCalibration(draw(float_arrays(11)), draw(FLOATS), draw(st.integers(0, 99)))
            for name in cameras
        },
        robots={name: RobotCalibration(draw(float_arrays(4, 4)), draw(FLOATS)) for name in robots},
        quality=CalibrationQuality(
            {name: draw(FLOATS) for name in draw(st.sets(st.sampled_from(cameras)))},
            draw(FLOATS),
            draw(st.lists(NAMES, max_size=3)),
            draw(st.dictionaries(NAMES, FLOATS, max_size=3)),
        ),
        grids={
            robot: draw(grid_observations(cameras)) for robot in robots[: draw(st.integers(0, 3))]
        },
    )


@st.composite
def grid_observations(draw, cameras: list[str]) -> GridObservation:
    count = draw(st.integers(0, 5))
    return GridObservation(
        draw(float_arrays(count, 3)),
        {camera: draw(float_arrays(count, 2)) for camera in cameras},
        np.array(draw(st.lists(st.integers(0, 10_000), min_size=count, max_size=count)), int),
    )


@st.composite
def segmentations(draw) -> dict[str, Segmentation]:
    def segment() -> Segment:
        start = draw(st.integers(0, 100))
        plane = draw(st.none() | float_arrays(4))
        return Segment(
            draw(st.sampled_from(["rest", "constrained", "unconstrained"])),
            start,
            start + draw(st.integers(0, 50)),
            plane,
            draw(st.none() | FINITE),
        )

    demos = draw(st.lists(NAMES, min_size=1, max_size=3, unique=True))
    return {
        demo: Segmentation(
            [segment() for _ in range(draw(st.integers(0, 3)))],
            draw(float_arrays(draw(st.integers(0, 2)), 4)),
        )
        for demo in demos
    }


@st.composite
def bundles(draw) -> TrajectoryBundle:
    demos = draw(st.lists(NAMES, min_size=1, max_size=3, unique=True))
    samples = draw(st.integers(1, 5))
    members = [
        BundleMember(demo, draw(FINITE), draw(st.booleans()), draw(st.text(max_size=10)))
        for demo in demos
    ]
    return TrajectoryBundle(
        members,
        draw(float_arrays(samples)),
        draw(float_arrays(len(demos), samples, 3)),
        draw(float_arrays(samples, 3)),
        draw(float_arrays(samples)),
        draw(st.none() | st.sampled_from(demos)),
    )


@st.composite
def plans(draw) -> Plan:
    robots = draw(st.lists(NAMES, min_size=1, max_size=2, unique=True))

    def operation() -> Operation:
        samples, joints = draw(st.integers(1, 4)), draw(st.integers(1, 9))
        return Operation(
            kind=draw(st.sampled_from(["pick_place", "push", "transit", "regrasp"])),
            robot=draw(st.sampled_from(robots)),
            demo=draw(NAMES),
            segment=draw(st.none() | st.integers(0, 9)),
            description=draw(st.text(max_size=20)),
            times_s=draw(float_arrays(samples)),
            positions_m=draw(float_arrays(samples, 3)),
            quaternions_xyzw=draw(float_arrays(samples, 4)),
            joint_positions_rad=draw(float_arrays(samples, joints)),
            gripper_opening_m=draw(float_arrays(samples)),
            object_positions_m=draw(float_arrays(samples, 3)),
            object_quaternions_xyzw=draw(float_arrays(samples, 4)),
            phases=draw(
                st.lists(st.sampled_from(["transit", "push"]), min_size=samples, max_size=samples)
            ),
        )

    return Plan(robots[0], robots, [operation() for _ in range(draw(st.integers(0, 3)))])


@st.composite
def replay_results(draw) -> ReplayResult:
    return ReplayResult(
        demo=draw(NAMES),
        goal_errors=[GoalError(draw(NAMES), draw(FLOATS), draw(FLOATS))],
        segment_deviations=[
            SegmentDeviation(draw(st.integers(0, 9)), "push", draw(FLOATS), draw(FLOATS)),
            SegmentDeviation(
                draw(st.integers(0, 9)),
                "constrained",
                *(draw(FLOATS) for _ in range(4)),
                end_frame=draw(st.integers(-1, 99)),
                end_time_s=draw(FLOATS),
                end_errors=[GoalError(draw(NAMES), draw(FLOATS), draw(FLOATS))],
            ),
        ],
        events=[ReplayEvent(draw(FINITE), draw(NAMES), draw(st.none() | NAMES), draw(st.text()))],
        max_slip_m=draw(FLOATS),
        feedback_used=draw(st.booleans()),
        uncalibrated_error_m=draw(FLOATS),
        path=draw(pose_paths()),
        snapshot_times_s=draw(float_arrays(2)),
        snapshots=np.arange(2 * 3 * 4 * 3, dtype=np.uint8).reshape(2, 3, 4, 3),
        shortfalls=[
            Shortfall(draw(st.integers(0, 9)), "push", draw(FLOATS), draw(FLOATS), draw(st.text()))
            for _ in range(draw(st.integers(0, 2)))
        ],
    )


ROUND_TRIPS = settings(max_examples=25, deadline=None)


RECORDS = {
    "tracks.npz": pixel_tracks(),
    "poses.csv": pose_paths(),
    "calibration.json": calibrations(),
    "bundle.json": bundles(),
    "plan.json": plans(),
    "replay.json": replay_results(),
}
"""A strategy of each record that round-trips exactly, by its file's name."""


@pytest.mark.parametrize("file", list(RECORDS))
@ROUND_TRIPS
@given(data=st.data())
def test_record_round_trip(tmp_path_factory, file: str, data: st.DataObject) -> None:
    record = data.draw(RECORDS[file])
    path = tmp_path_factory.mktemp("record") / file
    record.save(path)
    assert type(record).load(path) == record


@ROUND_TRIPS
@given(marker_paths())
def test_marker_path_round_trip(tmp_path_factory, markers: MarkerPath) -> None:
    path = tmp_path_factory.mktemp("markers") / "markers.csv"
    markers.save(path)
    loaded = MarkerPath.load(path)
    if len(markers.frames):
        assert loaded == markers
    else:
        assert len(loaded.frames) == 0


@ROUND_TRIPS
@given(segmentations())
def test_segmentations_round_trip(tmp_path_factory, found: dict[str, Segmentation]) -> None:
    path = tmp_path_factory.mktemp("segments") / "segments.json"
    Segmentations(found).save(path)
    loaded = Segmentations.load(path)
    assert loaded.keys() == found.keys()
    assert all(loaded[demo] == found[demo] for demo in found)


def test_program_round_trip(tmp_path: Path) -> None:
    samples = np.linspace(0.0, 1.0, 3)
    push = Operation(
        kind="push",
        robot="left",
        demo="demo",
        segment=2,
        description="push the carton 0.1 m along x",
        times_s=samples,
        positions_m=np.c_[samples, samples / 3, np.full(3, 0.1)],
        quaternions_xyzw=np.tile([1.0, 0.0, 0.0, 0.0], (3, 1)),
        joint_positions_rad=np.outer(samples, np.arange(7.0)),
        gripper_opening_m=np.full(3, 0.04),
        object_positions_m=np.c_[samples, samples / 7, np.full(3, 0.03)],
        object_quaternions_xyzw=np.tile([0.0, 0.0, 0.0, 1.0], (3, 1)),
        phases=["approach", "push", "retreat"],
    )
    program = Program(tmp_path.resolve(), "demo", Plan("left", ["left"], [push]))
    program.save(tmp_path / "program.json")
    assert Program.load(tmp_path / "program.json") == program
    assert (tmp_path / "program.txt").read_text().count("\n") == 2  # a header and the push
    (tmp_path / "program.json").write_text('{"schema": "other/1"}')
    with pytest.raises(DataFileError, match="expected schema 'workbench-program/1'"):
        Program.load(tmp_path / "program.json")


def test_equality_sees_a_changed_value() -> None:
    poses = PosePath([0], [0.0], [[0.1, 0.2, 0.3]], [[0, 0, 0, 1]], [True])
    moved = PosePath([0], [0.0], [[0.1, 0.2, 0.30000000000000004]], [[0, 0, 0, 1]], [True])
    assert poses != moved


def test_wrong_shape_is_refused_with_the_field_named() -> None:
    with pytest.raises(ValueError, match=r"at least one sample"):
        Operation("push", "left", "demo", 0, "", [], [], [], np.zeros((0, 7)), [], [], [])
    with pytest.raises(ValueError, match=r"PosePath.positions_m: expected shape \(N, 3\)"):
        PosePath([0], [0.0], [[0.1, 0.2]], [[0, 0, 0, 1]], [True])
    with pytest.raises(ValueError, match="expected 2 frames"):
        PosePath([0, 1], [0.0], [[0.1, 0.2, 0.3]], [[0, 0, 0, 1]], [True])
    with pytest.raises(ValueError, match=r"Segment\.kind"):
        Segment("jump", 0, 3)
    with pytest.raises(ValueError, match="start 5 is after end 3"):
        Segment("rest", 5, 3)


def test_malformed_files_name_the_file(tmp_path: Path) -> None:
    poses = tmp_path / "poses.csv"
    poses.write_text("frame,t,x\n0,0,0\n")
    with pytest.raises(DataFileError, match=r"poses\.csv: expected the header"):
        PosePath.load(poses)
    poses.write_text("frame,t,x,y,z,qx,qy,qz,qw,valid\n0,0,0,0,0,0,0,0,1,yes\n")
    with pytest.raises(DataFileError, match="line 2: expected a flag 0 or 1"):
        PosePath.load(poses)
    calibration = tmp_path / "calibration.json"
    calibration.write_text('{"reference_robot": "left"}')
    with pytest.raises(DataFileError, match="missing field 'cameras'"):
        Calibration.load(calibration)
    with pytest.raises(DataFileError, match="file not found"):
        PixelTracks.load(tmp_path / "absent.npz")


def test_a_replay_written_before_segment_end_errors_and_shortfalls_loads(tmp_path: Path) -> None:
    """replay.json without the orientation deviations, end pose errors and shortfalls (as
    written before they were recorded) loads with them unmeasured."""
    path = tmp_path / "replay.json"
    frames = np.arange(2)
    ReplayResult(
        demo="demo",
        goal_errors=[GoalError("reconstructed", 0.001, 0.5)],
        segment_deviations=[SegmentDeviation(1, "constrained", 0.002, 0.003)],
        events=[],
        max_slip_m=0.0,
        feedback_used=True,
        uncalibrated_error_m=0.0,
        path=PosePath(
            frames,
            0.1 * frames,
            np.zeros((2, 3)),
            np.tile([0, 0, 0, 1.0], (2, 1)),
            np.ones(2, bool),
        ),
        snapshot_times_s=np.zeros(0),
        snapshots=np.zeros((0, 1, 1, 3), np.uint8),
    ).save(path)
    data = json.loads(path.read_text())
    del data["shortfalls"]
    data["segment_deviations"] = [
        {key: data["segment_deviations"][0][key] for key in ("segment", "kind", "mean_m", "max_m")}
    ]
    path.write_text(json.dumps(data))
    loaded = ReplayResult.load(path)
    (deviation,) = loaded.segment_deviations
    assert loaded.shortfalls == [] and deviation.mean_m == 0.002
    assert np.isnan(deviation.mean_deg) and np.isnan(deviation.end_time_s)
    assert deviation.end_frame == -1 and deviation.end_error("reconstructed") is None


@given(replay_results(), replay_results())
@settings(max_examples=5, deadline=None)
def test_a_replay_saved_beside_the_runs_leaves_the_runs_files_as_they_were(first, second) -> None:
    """A program's replay written beside the run's (replay_of_program.json) has its own poses
    and frames files; the run's replay.json still loads as it was saved."""
    with tempfile.TemporaryDirectory() as folder:
        run = Path(folder) / "replay.json"
        first.save(run)
        before = {path.name: path.read_bytes() for path in Path(folder).iterdir()}
        second.save(Path(folder) / "replay_of_program.json")
        after = {path.name: path.read_bytes() for path in Path(folder).iterdir()}
        assert {name: after[name] for name in before} == before
        assert sorted(set(after) - set(before)) == [
            "replay_of_program.json",
            "replay_of_program_frames.npz",
            "replay_of_program_poses.csv",
        ]
