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
from synthetic import BACKGROUND, OBJECT, T_REF_FROM_RIGHT, write_synthetic_scene

from workbench import dlt
from workbench.dlt import CalibrationInputError
from workbench.geometry import rotation_angle_deg
from workbench.model import Calibration, MarkerPath, PosePath
from workbench.pipeline import Pipeline
from workbench.plugins import PluginManager
from workbench.runfolder import RunFolder
from workbench.scene import load_scene
from workbench_plugins.reconstruction import smooth_valid_runs

HIDDEN = {("cam0", frame): {"red"} for frame in range(10, 15)} | {
    ("cam0", 20): {"green", "blue"},  # frame 20: two markers hidden from both cameras
    ("cam1", 20): {"green", "blue"},
    ("cam1", 25): {"green", "blue"},  # frame 25: two triangulated, but the pixels suffice
}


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


def test_cameras_are_calibrated_from_the_robot_grid(single, tmp_path: Path) -> None:
    run = run_stages(single.root, tmp_path / "run", "calibrator")
    calibration = Calibration.load_json(run.calibration_path)
    probe = np.array([[0.4, 0.05, 0.1], [0.5, -0.1, 0.3], [0.35, 0.1, 0.05]])
    for index, camera in enumerate(("cam0", "cam1")):
        assert calibration.cameras[camera].reprojection_rms_px < 0.25
        offset = calibration.pixels_from_points(probe, camera) - dlt.pixels_from_points(
            single.dlts[index], probe
        )
        assert np.abs(offset).max() < 0.3
    assert calibration.quality["leave_one_out_rms_mm"] < 1.5
    assert calibration.quality["grid_rms_mm"] < 1.5
    np.testing.assert_array_equal(calibration.robots["left"].T_ref_from_robot, np.eye(4))


def test_second_robot_frame_comes_out_of_its_grid(dual, tmp_path: Path) -> None:
    run = run_stages(dual.root, tmp_path / "run", "calibrator")
    calibration = Calibration.load_json(run.calibration_path)
    found = calibration.robots["right"].T_ref_from_robot
    assert np.linalg.norm(found[:3, 3] - T_REF_FROM_RIGHT[:3, 3]) < 1.5e-3
    assert rotation_angle_deg(found[:3, :3], T_REF_FROM_RIGHT[:3, :3]) < 0.15
    # The other robot's static marker is ignored; points where the two blobs merge are dropped.
    assert all("merges with another blob" in note for note in calibration.warnings)
    assert calibration.quality["right.grid_points"] >= 20


def test_object_poses_and_a_hidden_marker(single, tmp_path: Path) -> None:
    run = run_stages(single.root, tmp_path / "run", "calibrator", "tracker", "reconstructor")
    poses = PosePath.load(run.demo_path("demo1", "poses.csv"))
    markers = MarkerPath.load(run.demo_path("demo1", "markers.csv"))
    good = np.arange(30) != 20
    np.testing.assert_array_equal(poses.valid, good)
    red, green = markers.marker_names.index("red"), markers.marker_names.index("green")
    assert not markers.valid[25, green] and markers.estimated[25, green]
    errors = np.linalg.norm(poses.positions_m[good] - single.positions_m[good], axis=-1)
    assert np.sqrt(np.mean(errors**2)) < 1.0e-3
    found = Rotation.from_quat(poses.quaternions_xyzw[good]).as_matrix()
    angles = rotation_angle_deg(single.rotations[good].as_matrix(), found)
    triangulated = np.arange(30)[good] != 25  # frame 25 rests on one camera's pixels mostly
    assert np.sqrt(np.mean(angles[triangulated] ** 2)) < 0.5
    assert angles[~triangulated].max() < 3.0
    hidden_frames = list(range(10, 15))
    assert not markers.valid[hidden_frames, red].any()
    assert markers.estimated[hidden_frames, red].all()
    layout = np.array(OBJECT["markers"][0]["position"])
    true_red = single.rotations[hidden_frames].apply(layout) + single.positions_m[hidden_frames]
    assert np.abs(markers.positions_m[hidden_frames, red] - true_red).max() < 2e-3
    seen = markers.valid
    assert np.nanmax(markers.residual_px[seen]) < 1.0
    assert np.all((markers.sigma_m[seen] > 1e-5) & (markers.sigma_m[seen] < 3e-3))


def _blank_marker(frame_file: Path) -> None:
    image = cv2.imread(str(frame_file))
    image[:] = BACKGROUND[::-1]
    cv2.imwrite(str(frame_file), image)


def test_a_grid_point_hidden_from_a_camera_is_dropped(single, tmp_path: Path) -> None:
    root = tmp_path / "scene"
    shutil.copytree(single.root, root)
    for frame in (3, 4):  # both rest frames of the second grid point
        _blank_marker(root / "calibration" / "left" / "cam1" / f"{frame:04d}.png")
    calibration = Calibration.load_json(
        run_stages(root, tmp_path / "run", "calibrator").calibration_path
    )
    assert calibration.quality["left.grid_points"] == 26
    assert any(
        "grid point 1 " in note and "hidden in cam1" in note for note in calibration.warnings
    )
    assert calibration.cameras["cam1"].reprojection_rms_px < 0.25


def test_a_marker_of_the_wrong_colour_is_an_error(single, tmp_path: Path) -> None:
    root = tmp_path / "scene"
    shutil.copytree(single.root, root)
    settings = tomllib.loads((root / "scene.toml").read_text())
    settings["calibration"]["marker"]["color"] = [40, 200, 60]
    (root / "scene.toml").write_text(tomli_w.dumps(settings))
    with pytest.raises(CalibrationInputError, match=r"not found in 54 of 54 rest frames .*'cam0'"):
        run_stages(root, tmp_path / "run", "calibrator")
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
    with pytest.raises(CalibrationInputError, match=message):
        run_stages(root, tmp_path / "run", "calibrator")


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
