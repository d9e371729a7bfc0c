"""Calibrator `dlt` and reconstructor `triangulate-kabsch` on a drawn synthetic scene."""

from __future__ import annotations

import shutil
import tomllib
from pathlib import Path

import cv2
import numpy as np
import pytest
import tomli_w
from scipy.spatial.transform import Rotation
from synthetic import (
    BACKGROUND,
    OBJECT,
    T_REF_FROM_RIGHT,
    grid_in_robot_frame,
    true_dlts,
    write_synthetic_scene,
)

from workbench.errors import StageError
from workbench.framework.pipeline import Pipeline
from workbench.framework.plugins import PluginManager
from workbench.framework.runfolder import RunFolder
from workbench.geometry import rotation_angle_deg
from workbench.model import Calibration, MarkerPath, PixelTracks, PosePath
from workbench.scene import load_scene
from workbench.vision import dlt
from workbench.vision.calibrate import pixels_of
from workbench.vision.dlt import CalibrationInputError
from workbench_plugins.reconstruction import (
    PARAMETERS,
    TriangulateKabsch,
    enough_pixels,
    pose_covariance,
    pose_from_pixels,
    rest_frames,
    smooth_valid_runs,
)

HIDDEN = {("cam0", frame): {"red"} for frame in range(10, 15)} | {
    ("cam0", 4): {"blue", "yellow"},  # frame 4: one marker triangulated, five pixels in all
    ("cam1", 4): {"red"},
    ("cam1", 7): {"red", "green", "blue"},  # frame 7: one camera's view and one more pixel
    ("cam0", 20): {"green", "blue"},  # frame 20: two markers hidden from both cameras
    ("cam1", 20): {"green", "blue"},
    ("cam1", 25): {"green", "blue"},  # frame 25: two triangulated, but the pixels suffice
}
FROM_PIXELS = [4, 25]  # frames posed from the pixels, without a Kabsch pose
LAYOUT = np.array([marker["position"] for marker in OBJECT["markers"]])
POSE = np.r_[Rotation.from_euler("zx", [30, 10], degrees=True).as_rotvec(), 0.45, 0.0, 0.1]
OBSERVED = np.array([[0, 0], [0, 1], [1, 1], [1, 2], [1, 3]])  # (camera, marker): green shared


@pytest.fixture(scope="module")
def single(tmp_path_factory):
    return write_synthetic_scene(tmp_path_factory.mktemp("single") / "scene", hidden=HIDDEN)


@pytest.fixture(scope="module")
def dual(tmp_path_factory):
    return write_synthetic_scene(tmp_path_factory.mktemp("dual") / "scene", ("left", "right"))


def run_stages(root: Path, out: Path, *stages: str) -> RunFolder:
    pipeline = Pipeline(PluginManager.discover())
    scene, run = load_scene(root), RunFolder(out)
    run.start(scene.root)
    for stage in stages:
        pipeline.run_stage(stage, scene, run)
    return run


@pytest.fixture(scope="module")
def calibrated(single, tmp_path_factory) -> Calibration:
    """The single-robot scene's saved calibration."""
    run = run_stages(single.root, tmp_path_factory.mktemp("calibrated") / "run", "calibrator")
    return Calibration.load(run.calibration_path)


def test_cameras_are_calibrated_from_the_robot_grid(single, calibrated: Calibration) -> None:
    probe = np.array([[0.4, 0.05, 0.1], [0.5, -0.1, 0.3], [0.35, 0.1, 0.05]])
    for index, camera in enumerate(("cam0", "cam1")):
        assert calibrated.cameras[camera].reprojection_rms_px < 0.25
        offset = pixels_of(calibrated, camera, probe) - dlt.pixels_from_points(
            single.dlts[index], probe
        )
        assert np.abs(offset).max() < 0.3
    assert calibrated.quality.leave_one_out_rms_mm < 1.5
    assert calibrated.quality.extras["grid_rms_mm"] < 1.5
    assert calibrated.quality.reprojection_rms_px == {
        camera: found.reprojection_rms_px for camera, found in calibrated.cameras.items()
    }
    np.testing.assert_array_equal(calibrated.robots["left"].T_ref_from_robot, np.eye(4))


def test_the_calibrator_saves_the_grid_it_observed(single, calibrated: Calibration) -> None:
    grid = calibrated.grids["left"]
    np.testing.assert_array_equal(grid.points_m, grid_in_robot_frame())
    np.testing.assert_array_equal(grid.frames, 3 * np.arange(27) + 1)  # two rest frames a point
    for index, camera in enumerate(("cam0", "cam1")):
        error = grid.pixels_px[camera] - dlt.pixels_from_points(single.dlts[index], grid.points_m)
        assert np.abs(error).max() < 0.12  # 0.08 px measured


def test_second_robot_frame_comes_out_of_its_grid(dual, tmp_path: Path) -> None:
    run = run_stages(dual.root, tmp_path / "run", "calibrator")
    calibration = Calibration.load(run.calibration_path)
    found = calibration.robots["right"].T_ref_from_robot
    assert np.linalg.norm(found[:3, 3] - T_REF_FROM_RIGHT[:3, 3]) < 1.5e-3
    assert rotation_angle_deg(found[:3, :3], T_REF_FROM_RIGHT[:3, :3]) < 0.15
    # The other robot's static marker is ignored; points where the two blobs merge are dropped.
    assert all("merges with another blob" in note for note in calibration.quality.warnings)
    assert calibration.quality.extras["right.grid_points"] >= 20
    assert set(calibration.grids) == {"left", "right"}


@pytest.fixture(scope="module")
def single_run(single, tmp_path_factory) -> RunFolder:
    out = tmp_path_factory.mktemp("single-run") / "run"
    return run_stages(single.root, out, "calibrator", "tracker", "reconstructor")


def test_object_poses_and_a_hidden_marker(single, single_run: RunFolder) -> None:
    poses = PosePath.load(single_run.demo_path("demo1", "poses.csv"))
    markers = MarkerPath.load(single_run.demo_path("demo1", "markers.csv"))
    good = ~np.isin(np.arange(30), [7, 20])
    np.testing.assert_array_equal(poses.valid, good)
    red, green = markers.marker_names.index("red"), markers.marker_names.index("green")
    assert not markers.valid[25, green] and markers.estimated[25, green]
    errors = np.linalg.norm(poses.positions_m[good] - single.positions_m[good], axis=-1)
    assert np.sqrt(np.mean(errors**2)) < 1.0e-3
    found = Rotation.from_quat(poses.quaternions_xyzw[good]).as_matrix()
    angles = rotation_angle_deg(single.rotations[good].as_matrix(), found)
    triangulated = ~np.isin(np.arange(30)[good], FROM_PIXELS)
    assert np.sqrt(np.mean(angles[triangulated] ** 2)) < 0.5
    assert angles[~triangulated].max() < 3.0  # frame 25 rests on one camera's pixels mostly
    hidden_frames = list(range(10, 15))
    assert not markers.valid[hidden_frames, red].any()
    assert markers.estimated[hidden_frames, red].all()
    layout = np.array(OBJECT["markers"][0]["position"])
    true_red = single.rotations[hidden_frames].apply(layout) + single.positions_m[hidden_frames]
    assert np.abs(markers.positions_m[hidden_frames, red] - true_red).max() < 2e-3
    seen = markers.valid
    assert np.nanmax(markers.residual_px[seen]) < 1.0
    assert np.all((markers.sigma_m[seen] > 1e-5) & (markers.sigma_m[seen] < 3e-3))


def test_a_pose_from_markers_mostly_seen_by_one_camera(single, single_run: RunFolder) -> None:
    # Frame 4: cam0 sees red and green, cam1 green, blue and yellow; frame 7: cam0 sees all
    # four, cam1 only yellow (a pose resting on one camera's view is not given).
    poses = PosePath.load(single_run.demo_path("demo1", "poses.csv"))
    markers = MarkerPath.load(single_run.demo_path("demo1", "markers.csv"))
    assert poses.valid[4] and not poses.valid[7]
    assert np.linalg.norm(poses.positions_m[4] - single.positions_m[4]) < 0.5e-3
    found = Rotation.from_quat(poses.quaternions_xyzw[4]).as_matrix()
    assert rotation_angle_deg(single.rotations[4].as_matrix(), found) < 0.5
    np.testing.assert_array_equal(
        markers.valid[4], [name == "green" for name in markers.marker_names]
    )
    assert markers.estimated[4].sum() == 3 and not markers.estimated[7].any()
    placed = single.rotations[4].apply(LAYOUT) + single.positions_m[4]
    rows = [markers.marker_names.index(marker["name"]) for marker in OBJECT["markers"]]
    assert np.abs(markers.positions_m[4, rows] - placed).max() < 1e-3


def _blank_marker(frame_file: Path) -> None:
    image = cv2.imread(str(frame_file))
    image[:] = BACKGROUND[::-1]
    cv2.imwrite(str(frame_file), image)


def test_a_grid_point_hidden_from_a_camera_is_dropped(single, tmp_path: Path) -> None:
    root = tmp_path / "scene"
    shutil.copytree(single.root, root)
    for frame in (3, 4):  # both rest frames of the second grid point
        _blank_marker(root / "calibration" / "left" / "cam1" / f"{frame:04d}.png")
    calibration = Calibration.load(
        run_stages(root, tmp_path / "run", "calibrator").calibration_path
    )
    assert calibration.quality.extras["left.grid_points"] == 26
    assert any(
        "grid point 1 " in note and "hidden in cam1" in note
        for note in calibration.quality.warnings
    )
    grid = calibration.grids["left"]
    assert np.isnan(grid.pixels_px["cam1"][1]).all() and np.isfinite(grid.pixels_px["cam0"]).all()
    assert calibration.cameras["cam1"].reprojection_rms_px < 0.25


def test_a_marker_of_the_wrong_colour_is_an_error(single, tmp_path: Path) -> None:
    root = tmp_path / "scene"
    shutil.copytree(single.root, root)
    settings = tomllib.loads((root / "scene.toml").read_text())
    settings["calibration"]["marker"]["color"] = [40, 200, 60]
    (root / "scene.toml").write_text(tomli_w.dumps(settings))
    with pytest.raises(
        StageError, match=r"calibrator 'dlt': .*not found in 54 of 54 rest frames .*'cam0'"
    ) as raised:
        run_stages(root, tmp_path / "run", "calibrator")
    assert isinstance(raised.value.__cause__, CalibrationInputError)
    assert not (tmp_path / "run" / "calibration.json").exists()


def _rewrite_robot_csv(root: Path, change) -> None:
    path = root / "calibration" / "left" / "robot.csv"
    lines = path.read_text().splitlines()
    path.write_text("\n".join([lines[0], *change(lines[1:])]) + "\n")


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda rows: rows[:10], "at least 6 points, found 5"),
        (lambda rows: [",".join([*row.split(",")[:3], "0.2"]) for row in rows], "coplanar"),
    ],
    ids=["five grid points", "flat grid"],
)
def test_too_few_or_flat_grid_points_are_errors(single, tmp_path: Path, change, message) -> None:
    root = tmp_path / "scene"
    shutil.copytree(single.root, root)
    _rewrite_robot_csv(root, change)
    with pytest.raises(StageError, match=f"calibrator 'dlt': .*{message}") as raised:
        run_stages(root, tmp_path / "run", "calibrator")
    assert isinstance(raised.value.__cause__, CalibrationInputError)


def test_smoothing_keeps_rests_and_ramps_and_stops_at_gaps() -> None:
    frames = np.arange(40.0)
    clean = np.where(frames < 20, 5.0, 5.0 + 0.8 * (frames - 20))[:, None]  # rest, then a ramp
    noise = np.random.default_rng(1).normal(0.0, 0.3, clean.shape)
    valid = np.ones(40, bool)
    valid[35] = False
    smoothed = smooth_valid_runs(clean + noise, valid, 7)
    exact = smooth_valid_runs(clean, valid, 7)
    assert np.abs(exact - clean)[(frames < 17) | ((frames > 23) & (frames < 35))].max() < 1e-9
    assert np.sqrt(np.mean((smoothed - clean)[:35] ** 2)) < 0.7 * np.sqrt(np.mean(noise**2))
    np.testing.assert_array_equal(smoothed[36:], (clean + noise)[36:])  # a run shorter than 7


def test_pixel_jacobians_match_finite_differences() -> None:
    dlts = true_dlts()[[0, 1, 1]]
    points = np.array([[0.4, 0.05, 0.1], [0.5, -0.1, 0.3], [0.35, 0.1, 0.05]])
    step = 1e-7
    numeric = np.stack(
        [
            (dlt.pixels_from_all(dlts, points + step * axis) - dlt.pixels_from_all(dlts, points))
            / step
            for axis in np.eye(3)
        ],
        axis=-1,
    )[np.arange(3), np.arange(3)]
    np.testing.assert_allclose(dlt.pixel_jacobians(dlts, points), numeric, rtol=1e-5, atol=1e-3)


def test_a_pose_from_one_shared_marker_and_its_predicted_scatter() -> None:
    dlts = true_dlts()[OBSERVED[:, 0]]
    model = LAYOUT[OBSERVED[:, 1]]
    points = Rotation.from_rotvec(POSE[:3]).apply(LAYOUT) + POSE[3:]
    exact = np.stack([dlt.pixels_from_points(true_dlts()[c], points[m]) for c, m in OBSERVED])
    start = POSE + np.r_[np.radians([4.0, -3.0, 5.0]), 0.01, -0.01, 0.005]
    found, errors = pose_from_pixels(dlts, model, exact, start)
    np.testing.assert_allclose(found, POSE, atol=1e-8)
    assert errors.shape == (len(OBSERVED),) and errors.max() < 1e-6
    generator = np.random.default_rng(3)
    fits = np.array(
        [
            pose_from_pixels(dlts, model, exact + generator.normal(0, 0.3, exact.shape), POSE)[0]
            for _ in range(200)
        ]
    )
    turned = (Rotation.from_rotvec(fits[:, :3]) * Rotation.from_rotvec(POSE[:3]).inv()).as_rotvec()
    scatter = np.cov(np.c_[turned, fits[:, 3:]].T)
    predicted = pose_covariance(dlts, model, POSE, 0.3)
    for block in (slice(0, 3), slice(3, 6)):
        ratio = np.trace(scatter[block, block]) / np.trace(predicted[block, block])
        assert 0.75 < ratio < 1.3, ratio


def test_pixels_that_leave_the_pose_free_are_refused() -> None:
    cameras, markers = OBSERVED.T
    assert enough_pixels(cameras, markers)
    assert not enough_pixels(cameras[:4], markers[:4])  # four pixels
    assert not enough_pixels(np.array([0, 0, 0, 0, 1]), np.array([0, 1, 2, 3, 3]))  # one view
    assert not enough_pixels(np.array([0, 0, 1, 1, 2]), np.array([0, 1, 0, 1, 0]))  # two markers
    pair = np.array([[0, 0], [0, 1], [1, 0], [1, 1]])  # turning about their line moves nothing
    covariance = pose_covariance(true_dlts()[pair[:, 0]], LAYOUT[pair[:, 1]], POSE, 0.3)
    assert np.isinf(covariance).all()


def test_rests_are_the_runs_whose_pixels_stay_put() -> None:
    frames = 30
    pixels, seen = np.zeros((2, 3, frames, 2)), np.ones((2, 3, frames), bool)
    pixels[:, :, 10:20, 0] = 2.0 * np.arange(10)  # 2 px a frame over frames 10-19
    pixels[:, :, 20:, 0] = 18.0
    seen[0, 1, 5] = False  # a marker hidden from a camera in one frame
    seen[:, :, 25] = False  # nothing seen: a rest does not span it
    assert rest_frames(pixels, seen, 1.0, 3) == [(0, 11), (19, 25), (26, 30)]
    pixels[:, :, 3, 1] += 1.5  # every pixel 1.5 px off in frame 3: a rest on either side
    assert rest_frames(pixels, seen, 1.0, 3)[:2] == [(0, 3), (4, 11)]


def _tracks_of(poses: list[np.ndarray], views: list[dict[int, list[int]]]) -> PixelTracks:
    """Tracks of the box at `poses` (rotation vector, translation) seen by the true cameras:
    frame k's markers `views[k][camera]`, with 0.1 px of noise."""
    dlts, noise = true_dlts(), np.random.default_rng(5)
    pixels = np.full((2, len(LAYOUT), len(poses), 2), np.nan)
    for frame, (pose, view) in enumerate(zip(poses, views, strict=True)):
        points = Rotation.from_rotvec(pose[:3]).apply(LAYOUT) + pose[3:]
        for camera, markers in view.items():
            for marker in markers:
                pixel = dlt.pixels_from_points(dlts[camera], points[marker])
                pixels[camera, marker, frame] = pixel + noise.normal(0.0, 0.1, 2)
    names = [marker["name"] for marker in OBJECT["markers"]]
    visible = np.isfinite(pixels[..., 0])
    return PixelTracks(["cam0", "cam1"], names, 15.0, pixels, visible, np.zeros_like(visible))


@pytest.mark.parametrize("resting", [True, False])
def test_a_rest_too_hidden_for_each_frame_is_posed_by_all_of_them(
    single, calibrated: Calibration, resting: bool
) -> None:
    # Frame 0 sees every marker; in frames 1-6 cam0 sees two markers and cam1 one, different
    # ones each frame: no frame alone fixes a pose, the six together do, if the box rests.
    everything = {0: [0, 1, 2, 3], 1: [0, 1, 2, 3]}
    views = [everything] + [{0: [k % 4, (k + 1) % 4], 1: [(k + 2) % 4]} for k in range(1, 7)]
    step = np.zeros(6) if resting else np.r_[0, 0, 0, 0.004, 0, 0]  # 4 mm a frame
    poses = [POSE + frame * step for frame in range(7)]
    settings = {parameter.name: parameter.default for parameter in PARAMETERS}
    reconstructor = TriangulateKabsch(**settings)
    tracks = _tracks_of(poses, views)
    scene = load_scene(single.root)
    _, found = reconstructor.reconstruct(tracks, calibrated, scene, lambda *report: None)
    if not resting:
        np.testing.assert_array_equal(found.valid, [True] + [False] * 6)
        return
    assert found.valid.all()
    errors_mm = 1000 * np.linalg.norm(found.positions_m - POSE[3:], axis=1)
    angles = rotation_angle_deg(
        Rotation.from_rotvec(POSE[:3]).as_matrix(),
        Rotation.from_quat(found.quaternions_xyzw).as_matrix(),
    )
    assert errors_mm.max() < 1.0 and angles.max() < 0.5, (errors_mm, angles)
