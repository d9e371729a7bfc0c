"""The contract of each stage's output (workbench/framework/contracts.py): a well-formed record
of each stage passes, a malformed one is refused naming its field, and the failures a user can
cause end in one clear message naming the demonstration and what to check."""

from __future__ import annotations

import copy
import csv
import dataclasses
import functools
import itertools
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

from workbench.errors import (
    MalformedOutputError,
    PlanningError,
    StageInputError,
    WorkbenchError,
)
from workbench.framework import contracts, work
from workbench.framework.plugins import PluginManager
from workbench.framework.runfolder import RunFolder
from workbench.framework.stages import no_progress
from workbench.framework.work import StageJob
from workbench.model import (
    Calibration,
    MarkerPath,
    PixelTracks,
    Plan,
    PosePath,
    ReplayResult,
    Segment,
    Segmentation,
    Segmentations,
    TrajectoryBundle,
)
from workbench.scene import Recording, Scene, load_scene

SAMPLE = Path(__file__).parents[1] / "sample_data" / "push_pick_push"
DEMO = "demo"
MANAGER = PluginManager.discover()


@dataclass
class Good:
    """Well-formed outputs of every stage on push_pick_push, from the cached runs."""

    scene: Scene
    run: RunFolder
    tracks: PixelTracks
    calibration: Calibration
    reconstruction: tuple[MarkerPath, PosePath]
    segmentation: Segmentation
    bundle: TrajectoryBundle
    plan: Plan
    replay: ReplayResult

    @property
    def recording(self) -> Recording:
        return self.scene.demonstrations[DEMO]

    @property
    def poses(self) -> PosePath:
        return self.reconstruction[1]


@pytest.fixture(scope="module")
def good(replayed: Callable, run_dir: Path) -> Good:
    scene, run = replayed("push_pick_push")
    return Good(
        scene,
        run,
        PixelTracks.load(run.demo_path(DEMO, "tracks.npz")),
        Calibration.load(run.calibration_path),
        (
            MarkerPath.load(run.demo_path(DEMO, "markers.csv")),
            PosePath.load(run.demo_path(DEMO, "poses.csv")),
        ),
        Segmentations.load(run.segments_path)[DEMO],
        TrajectoryBundle.load(RunFolder(run_dir).bundle_path),
        Plan.load(run.plan_path(DEMO)),
        ReplayResult.load(run.replay_path(DEMO)),
    )


CHECKS: dict[str, Callable[[Any, Good], Any]] = {
    "tracks": lambda r, g: contracts.check_tracks(
        r, g.recording, g.tracks.marker_names, g.scene.fps
    ),
    "calibration": lambda r, g: contracts.check_calibration(
        r, g.scene.camera_names, list(g.scene.robots), g.scene.reference_robot
    ),
    "reconstruction": lambda r, g: contracts.check_reconstruction(r, g.tracks),
    "segmentation": lambda r, g: contracts.check_segmentation(r, g.poses),
    "bundle": lambda r, g: contracts.check_bundle(r, [DEMO]),
    "plan": lambda r, g: contracts.check_plan(
        r, DEMO, list(g.scene.robots), g.scene.reference_robot, g.segmentation
    ),
    "replay": lambda r, g: contracts.check_replay(r, DEMO, g.segmentation),
}


@pytest.mark.parametrize("kind", list(CHECKS))
def test_a_well_formed_output_passes_its_check(kind: str, good: Good) -> None:
    record = getattr(good, kind)
    checked = CHECKS[kind](record, good)
    assert checked == record


def _step(holder: Any, name: str) -> Any:
    return holder[int(name)] if name.isdigit() else getattr(holder, name)


def _set(path: str, value: Any, index: Any = None) -> Callable[[Any], Any]:
    """A change that sets the field at the dotted `path` (digits index a list or tuple), or
    its item `index`, to `value`."""

    def change(record: Any) -> Any:
        *parents, name = path.split(".")
        holder = functools.reduce(_step, parents, record)
        if name.isdigit():
            holder[int(name)] = value
        elif index is None:
            setattr(holder, name, value)
        else:
            getattr(holder, name)[index] = value
        return record

    return change


def _item(path: str, index: Any, value: Any) -> Callable[[Any], Any]:
    """A change that sets item `index` of the array at `path` to `value`."""
    return _set(path, value, index)


def _fewer_frames(tracks: PixelTracks) -> PixelTracks:
    cut = {f: getattr(tracks, f)[:, :, :-1] for f in ("pixels_px", "visible", "predicted")}
    return dataclasses.replace(tracks, **cut)


def _camera_unseen(tracks: PixelTracks) -> PixelTracks:
    tracks.visible[1] = False
    return tracks


def _unposed(pair: tuple) -> tuple:
    markers, poses = pair
    poses.valid[:] = False
    return markers, poses


def _without_cam1(calibration: Calibration) -> Calibration:
    calibration.cameras.pop("cam1")
    calibration.quality.reprojection_rms_px.pop("cam1")
    return calibration


def _other_member(bundle: TrajectoryBundle) -> TrajectoryBundle:
    bundle.members[0].demo = "other"
    return dataclasses.replace(bundle, selected=None)


def _unposed_end(result: ReplayResult) -> ReplayResult:
    result.path.positions_m[-1] = np.nan
    result.path.valid[-1] = False
    return result


def _gap(segmentation: Segmentation) -> Segmentation:
    segmentation.segments[1].start += 1
    return segmentation


def _second_op_earlier(plan: Plan) -> Plan:
    plan.operations[1].times_s = plan.operations[1].times_s - 1000.0
    return plan


def _fewer_joints(plan: Plan) -> Plan:
    operation = plan.operations[1]
    operation.joint_positions_rad = operation.joint_positions_rad[:, :-1]
    return plan


MALFORMED: list[tuple[str, str, Callable[[Any], Any], tuple[str, ...]]] = [
    ("tracks", "a dict", lambda t: {"pixels_px": t.pixels_px}, ("returned a dict", "PixelTracks")),
    ("tracks", "None", lambda t: None, ("returned None, expected a PixelTracks",)),
    ("tracks", "cameras swapped", _set("camera_names", ["cam1", "cam0"]),
     ("camera_names ['cam1', 'cam0']", "['cam0', 'cam1']")),
    ("tracks", "a marker missing", lambda t: dataclasses.replace(
        t, marker_names=t.marker_names[:-1], pixels_px=t.pixels_px[:, :-1],
        visible=t.visible[:, :-1], predicted=t.predicted[:, :-1]), ("marker_names",)),
    ("tracks", "another fps", _set("fps", 30.0), ("fps 30.0", "the 15.0 it was given")),
    ("tracks", "a frame short", _fewer_frames, ("pixels_px 172 frames", "the recording's 173")),
    ("tracks", "NaN where visible", _item("pixels_px", np.s_[0, 0, 5], np.nan),
     ("pixels_px NaN or infinite where visible", "camera 'cam0', marker 'red', frame 5")),
    ("tracks", "visible and predicted", _item("predicted", np.s_[0, 0, 5], True), ("both True",)),
    ("tracks", "a pixel outside the image", _item("pixels_px", np.s_[0, 0, 5], [-40.0, 10.0]),
     ("a visible pixel of camera 'cam0'", "inside its 640x416 image")),
    ("tracks", "shapes disagree", _set("visible", np.zeros((2, 1, 1), bool)),
     ("PixelTracks that is invalid", "visible")),
    ("calibration", "a reference it does not hold", _set("reference_robot", "right"),
     ("Calibration that is invalid", "the reference robot 'right' is missing")),
    ("calibration", "another reference", lambda c: dataclasses.replace(
        c, reference_robot="right", robots={"right": c.robots["left"]}, grids={}),
     ("reference_robot 'right'", "the scene's 'left'")),
    ("calibration", "a camera missing", _without_cam1,
     ("cameras ['cam0']", "['cam0', 'cam1']")),
    ("calibration", "NaN coefficients", lambda c: (c.cameras["cam0"].dlt.fill(np.nan), c)[1],
     ("cameras['cam0'].dlt NaN",)),
    ("calibration", "a flat camera", lambda c: (c.cameras["cam0"].dlt.fill(0.0), c)[1],
     ("cameras['cam0'].dlt a projection of rank 0",)),
    ("calibration", "a camera that is a dict", lambda c: (c.cameras.update(cam0={}), c)[1],
     ("returned a dict for camera 'cam0', expected a CameraCalibration",)),
    ("calibration", "a non-rigid transform", lambda c: (
        c.robots["left"].T_ref_from_robot.__setitem__((0, 0), 2.0), c)[1],
     ("robots['left'].T_ref_from_robot not a rigid transform",)),
    ("reconstruction", "one record", lambda pair: pair[1],
     ("returned a PosePath", "a pair (MarkerPath, PosePath)")),
    ("reconstruction", "marker names", lambda pair: (dataclasses.replace(
        pair[0], marker_names=list(reversed(pair[0].marker_names))), pair[1]),
     ("MarkerPath with marker_names",)),
    ("reconstruction", "frames from 1", lambda pair: (pair[0], dataclasses.replace(
        pair[1], frames=pair[1].frames + 1)),
     ("PosePath with frames 1..173 (173)", "the recording's 173 frames 0..172")),
    ("reconstruction", "a NaN valid pose", _item("1.positions_m", np.s_[60], np.nan),
     ("PosePath with positions_m NaN or infinite at frames it marks valid",)),
    ("reconstruction", "a long quaternion", _item("1.quaternions_xyzw", np.s_[60], [0, 0, 0, 2.0]),
     ("quaternions_xyzw norm 2", "unit length")),
    ("segmentation", "a list", lambda s: s.segments, ("returned a list", "Segmentation")),
    ("segmentation", "a gap", _gap, ("segment 1 starting at frame", "segments in order")),
    ("segmentation", "short", lambda s: dataclasses.replace(s, segments=s.segments[:-1]),
     ("its last segment ending at frame", "the path's last frame 172")),
    ("segmentation", "no segments", lambda s: dataclasses.replace(s, segments=[]),
     ("with no segments",)),
    ("segmentation", "a constrained one without a plane", lambda s: dataclasses.replace(
        s, segments=[Segment("constrained", 0, 172)]), ("segment 0 no plane",)),
    ("segmentation", "a plane of normal 2", _item("support_planes", np.s_[0, :3], [0.0, 0.0, 2.0]),
     ("support_planes normal norm 2",)),
    ("bundle", "a member missing", _other_member,
     ("members ['other']", "['demo'] (the demonstrations")),
    ("bundle", "progress beyond 1", _item("progress", np.s_[-1], 1.5), ("progress from 0 to 1.5",)),
    ("bundle", "a NaN mean", _item("mean_m", np.s_[3], np.nan), ("mean_m NaN or infinite",)),
    ("plan", "no operations", _set("operations", []), ("Plan with no operations",)),
    ("plan", "a robot not in the scene", _set("robots", ["left", "right"]),
     ("robots ['right']", "robots of the scene, ['left']")),
    ("plan", "another demonstration", _set("demo", "other"), ("demo 'other'", "'demo'")),
    ("plan", "a segment beyond the last", _set("operations.0.segment", 9),
     ("operation 0's segment 9", "0..6")),
    ("plan", "a NaN joint", _item("operations.1.joint_positions_rad", np.s_[3, 2], np.nan),
     ("operation 1's joint_positions_rad NaN",)),
    ("plan", "an operation before the last ends", _second_op_earlier,
     ("operation 1's times_s starting at", "no earlier than the operation before ends")),
    ("plan", "a robot's joint count changes", _fewer_joints,
     ("operation 1's joint_positions_rad 6 joints", "7, as robot 'left' has")),
    ("plan", "a negative opening", _item("operations.0.gripper_opening_m", np.s_[0], -0.01),
     ("operation 0's gripper_opening_m negative",)),
    ("plan", "an operation that is a dict", _set("operations.0", {"kind": "push"}),
     ("returned a dict as operation 0, expected an Operation",)),
    ("replay", "another demonstration", _set("demo", "other"), ("demo 'other'",)),
    ("replay", "no reconstructed goal", _set("goal_errors", []),
     ("goal_errors goals []", "a 'reconstructed' goal")),
    ("replay", "NaN slip", _set("max_slip_m", float("nan")), ("max_slip_m NaN",)),
    ("replay", "a NaN pose", _item("path.positions_m", np.s_[-1], np.nan),
     ("ReplayResult.path with positions_m NaN or infinite at frames it marks valid",)),
    ("replay", "no last pose", _unposed_end, ("ReplayResult.path with its last pose NaN",)),
    ("replay", "a snapshot too many", lambda r: dataclasses.replace(
        r, snapshot_times_s=r.snapshot_times_s[:-1]), ("snapshots", "one per snapshot time")),
]  # fmt: skip


@pytest.mark.parametrize(
    ("kind", "change", "fragments"),
    [(kind, change, fragments) for kind, _, change, fragments in MALFORMED],
    ids=[f"{kind}: {name}" for kind, name, _, _ in MALFORMED],
)
def test_a_malformed_output_is_refused_naming_its_field(
    kind: str, change: Callable[[Any], Any], fragments: tuple[str, ...], good: Good
) -> None:
    record = change(copy.deepcopy(getattr(good, kind)))
    with pytest.raises(MalformedOutputError) as raised:
        CHECKS[kind](record, good)
    for fragment in fragments:
        assert fragment in str(raised.value)


def test_a_camera_that_saw_no_marker_is_a_stage_input_error(good: Good) -> None:
    with pytest.raises(StageInputError) as raised:
        CHECKS["tracks"](_camera_unseen(copy.deepcopy(good.tracks)), good)
    message = str(raised.value)
    assert "no marker found in any of the 173 frames of camera 'cam1'" in message
    assert "check the marker colours in scene.toml and the video of camera 'cam1'" in message


def test_a_reconstruction_that_posed_no_frame_is_a_stage_input_error(good: Good) -> None:
    with pytest.raises(
        StageInputError, match="0 of 173 frames posed: check the output of the tracker "
    ):
        CHECKS["reconstruction"](_unposed(copy.deepcopy(good.reconstruction)), good)


# ---- in the stages' work: the demonstration is named ---------------------------------------


class ReturnsADict:
    """A tracker returning what its hook does not allow."""

    def track(self, videos, markers, fps, progress) -> dict:
        return {"cam0": []}


def test_a_malformed_output_in_the_work_of_a_stage_names_the_demonstration(
    scene_dir: Path, tmp_path: Path
) -> None:
    job = StageJob(load_scene(scene_dir), RunFolder(tmp_path / "run"), no_progress)
    with pytest.raises(MalformedOutputError, match="returned a dict, expected a PixelTracks") as e:
        work.track(ReturnsADict(), job)
    assert e.value.demo == "demo1"
    assert not (tmp_path / "run" / "demo1" / "tracks.npz").exists()


def _run_copy(good: Good, tmp_path: Path) -> StageJob:
    root = tmp_path / "run"
    shutil.copytree(good.run.root, root)
    return StageJob(good.scene, RunFolder(root), no_progress)


def _stage(stage: str) -> Any:
    return MANAGER.get(stage, None).create()


def test_the_default_tracker_on_a_black_camera_names_the_camera(tmp_path: Path) -> None:
    scene_root = tmp_path / "scene"
    shutil.copytree(SAMPLE, scene_root)
    video = scene_root / "demonstrations" / DEMO / "cam1.mp4"
    capture = cv2.VideoCapture(str(video))
    count = int(capture.get(cv2.CAP_PROP_FRAME_COUNT))
    size = int(capture.get(cv2.CAP_PROP_FRAME_WIDTH)), int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT))
    capture.release()
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), 15.0, size)
    for _ in range(count):
        writer.write(np.zeros((size[1], size[0], 3), np.uint8))
    writer.release()
    job = StageJob(load_scene(scene_root), RunFolder(tmp_path / "run"), no_progress)
    with pytest.raises(StageInputError, match=r"camera 'cam1'.*check the marker colours") as e:
        work.track(_stage("tracker"), job)
    assert e.value.demo == DEMO


@pytest.mark.parametrize(
    ("scene", "robot", "count", "problem"),
    [
        ("push_pick_push", "left", 5, "expected at least 6 points, found 5"),
        ("dual", "right", 2, "its frame needs at least 3 grid points not on one line"),
    ],
)
def test_the_default_calibrator_on_too_few_grid_points_names_robot_csv(
    scene: str, robot: str, count: int, problem: str, tmp_path: Path
) -> None:
    scene_root = tmp_path / "scene"
    shutil.copytree(SAMPLE.parent / scene, scene_root)
    table = scene_root / "calibration" / robot / "robot.csv"
    rows = list(csv.reader(table.open(encoding="utf-8")))
    grid = [list(rows) for _, rows in itertools.groupby(rows[1:], key=lambda row: row[1:])]
    with table.open("w", newline="", encoding="utf-8") as file:
        csv.writer(file).writerows([rows[0], *itertools.chain(*grid[:count])])
    job = StageJob(load_scene(scene_root), RunFolder(tmp_path / "run"), no_progress)
    with pytest.raises(StageInputError) as raised:
        work.calibrate(_stage("calibrator"), job)
    message = str(raised.value)
    assert f"{table}: robot '{robot}', {count} of its {count} grid points usable" in message
    assert problem in message
    assert "check the grid in robot.csv" in message


def test_the_default_reconstructor_on_tracks_at_one_pixel_poses_no_frame(
    good: Good, tmp_path: Path
) -> None:
    """As a tracker reporting every marker at the image centre: no frame can be posed."""
    job = _run_copy(good, tmp_path)
    path = job.run.demo_path(DEMO, "tracks.npz")
    tracks = PixelTracks.load(path)
    cut = {f: getattr(tracks, f)[:, :, :8].copy() for f in ("pixels_px", "visible", "predicted")}
    cut["pixels_px"][...] = [319.5, 207.5]
    cut["visible"][...], cut["predicted"][...] = True, False
    dataclasses.replace(tracks, **cut).save(path)
    with pytest.raises(
        StageInputError, match=r"0 of 8 frames posed: .* tracker 'kalman-blob'"
    ) as raised:
        work.reconstruct(_stage("reconstructor"), job)
    assert raised.value.demo == DEMO


def test_a_stage_after_the_reconstruction_refuses_poses_without_a_valid_one(
    good: Good, tmp_path: Path
) -> None:
    job = _run_copy(good, tmp_path)
    path = job.run.demo_path(DEMO, "poses.csv")
    poses = PosePath.load(path)
    poses.positions_m[:] = np.nan
    poses.quaternions_xyzw[:] = np.nan
    dataclasses.replace(poses, valid=np.zeros(len(poses.frames), bool)).save(path)
    with pytest.raises(StageInputError, match="no valid pose in any of its 173 frames") as e:
        work.segment(_stage("segmenter"), job)
    assert str(path) in str(e.value) and e.value.demo == DEMO


def test_a_demonstration_that_never_moves_is_a_planning_error(good: Good, tmp_path: Path) -> None:
    job = _run_copy(good, tmp_path)
    resting = dataclasses.replace(good.segmentation, segments=[Segment("rest", 0, 172)])
    Segmentations({DEMO: resting}).save(job.run.segments_path)
    with pytest.raises(PlanningError, match="every segment of demonstration 'demo' is a rest"):
        work.plan(_stage("planner"), job)


def test_segments_json_without_the_demonstration_is_a_clear_error(
    good: Good, tmp_path: Path
) -> None:
    job = _run_copy(good, tmp_path)
    Segmentations({"other": good.segmentation}).save(job.run.segments_path)
    with pytest.raises(WorkbenchError, match="no segmentation of demonstration 'demo'"):
        work.plan(_stage("planner"), job)


def test_the_hand_plugins_refuse_a_scene_without_the_hand_markers(scene_dir: Path) -> None:
    """The tiny scene's hand has a wrist marker only."""
    scene = load_scene(scene_dir)
    selector = MANAGER.get("bundle_selector", "hand-energy").create()
    with pytest.raises(StageInputError, match=r"it lacks \['thumb', 'index'\]"):
        selector.paths(scene, {}, {"demo1": None})


def test_tracks_of_a_camera_the_calibration_lacks_are_a_clear_error(
    good: Good, tmp_path: Path
) -> None:
    job = _run_copy(good, tmp_path)
    calibration = copy.deepcopy(good.calibration)
    _without_cam1(calibration).save(job.run.calibration_path)
    with pytest.raises(StageInputError, match=r"no calibration of the cameras \['cam1'\]") as e:
        work.reconstruct(_stage("reconstructor"), job)
    assert e.value.demo == DEMO


def test_the_hand_planner_refuses_a_scene_without_the_hand_markers(
    good: Good, scene_dir: Path
) -> None:
    planner = MANAGER.get("planner", "hand-mimic").create()
    with pytest.raises(PlanningError, match=r"it lacks \['thumb', 'index'\].*check \[hand\]"):
        planner.plan(
            load_scene(scene_dir),
            good.calibration,
            DEMO,
            good.poses,
            good.segmentation,
            no_progress,
            markers=good.reconstruction[0],
        )


def _other_robot(plan: Plan) -> Plan:
    plan.operations[0].robot = "right"
    return dataclasses.replace(plan, robots=["left", "right"])


def _five_joints(plan: Plan) -> Plan:
    for operation in plan.operations:
        operation.joint_positions_rad = operation.joint_positions_rad[:, :5]
    return plan


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (_other_robot, "moves robot 'right', which the simulated cell does not hold"),
        (_five_joints, "gives robot 'left' 5 joint angles per sample, its URDF has 7"),
    ],
)
def test_the_default_executor_refuses_a_plan_made_for_other_robots(
    change: Callable[[Plan], Plan], message: str, good: Good
) -> None:
    plan = change(copy.deepcopy(good.plan))
    executor = _stage("executor")
    with pytest.raises(StageInputError, match=message):
        executor.execute(good.scene, plan, good.poses, good.segmentation, no_progress)


def test_tracks_without_an_object_marker_are_a_clear_error(good: Good, tmp_path: Path) -> None:
    job = _run_copy(good, tmp_path)
    path = job.run.demo_path(DEMO, "tracks.npz")
    tracks = PixelTracks.load(path)
    names = ["other", *tracks.marker_names[1:]]
    dataclasses.replace(tracks, marker_names=names).save(path)
    with pytest.raises(StageInputError, match=r"no tracks of the object markers \['red'\]"):
        work.reconstruct(_stage("reconstructor"), job)
