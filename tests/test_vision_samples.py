"""Calibration, tracking and reconstruction on the shipped scenes, graded against truth/."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.geometry import rotation_angle_deg
from workbench.grading.truth import (
    load_demo_truth,
    reconstruction_errors,
    tracking_errors,
    true_robot_transforms,
)
from workbench.io import read_json
from workbench.model import Calibration, MarkerPath, PixelTracks, PosePath
from workbench.vision.calibrate import pixels_of
from workbench.vision.dlt import dlt_from_matrix, pixels_from_points

SCENES = ["push_pick_push", "regrasp", "dual", "bundle"]  # the scenes without robot error
UNPOSED_FRAMES = {"regrasp": 12}  # 8 frames of its roll, and the margin


@pytest.fixture(params=SCENES)
def processed(request, reconstructed):
    """A scene run through calibration, tracking and reconstruction (once per session)."""
    return reconstructed(request.param)


def test_calibration_meets_its_figures(processed) -> None:
    scene, run = processed
    calibration = Calibration.load(run.calibration_path)
    for camera in scene.camera_names:
        assert calibration.cameras[camera].reprojection_rms_px <= 0.36  # 0.12-0.24 px
    assert calibration.quality.leave_one_out_rms_mm <= 1.0  # 0.34-0.68 mm


def test_robot_transforms_match_truth(processed) -> None:
    scene, run = processed
    calibration = Calibration.load(run.calibration_path)
    for robot, truth in true_robot_transforms(scene.root).items():
        found = calibration.robots[robot].T_ref_from_robot
        assert np.linalg.norm(found[:3, 3] - truth[:3, 3]) <= 1.7e-3, robot  # dual: 1.1 mm
        assert rotation_angle_deg(found[:3, :3], truth[:3, :3]) <= 0.18, robot  # 0.12 deg


def test_tracking_is_accurate_and_flags_every_occlusion(processed) -> None:
    scene, run = processed
    for demo in scene.demonstrations:
        tracks = PixelTracks.load(run.demo_path(demo, "tracks.npz"))
        figures = tracking_errors(tracks, load_demo_truth(scene.root, demo))
        assert figures["median_px"] <= 0.35, (demo, figures)  # 0.20-0.23 px
        assert figures["p95_px"] <= 0.9, (demo, figures)  # 0.53-0.59 px
        assert figures["unflagged_occlusions"] == 0, (demo, figures)
        assert figures["max_px"] <= 3.3, (demo, figures)  # 0.8-2.2 px: no identity swap
        assert figures["max_reacquisition_frames"] <= 2, (demo, figures)
        assert figures["missed_visible_fraction"] <= 0.075, (demo, figures)  # 2.7-5.0%


def test_reconstruction_meets_its_figures(processed) -> None:
    scene, run = processed
    for demo in scene.demonstrations:
        markers = MarkerPath.load(run.demo_path(demo, "markers.csv"))
        poses = PosePath.load(run.demo_path(demo, "poses.csv"))
        truth = load_demo_truth(scene.root, demo)
        figures = reconstruction_errors(markers, poses, truth)
        assert figures["marker_rms_mm"] <= 1.45, (demo, figures)  # 0.66-0.96 mm
        assert figures["position_rms_mm"] <= 1.95, (demo, figures)  # 0.48-1.29 mm
        assert figures["orientation_rms_deg"] <= 1.0, (demo, figures)
        # A pose wherever three object markers are in view of both cameras.
        rows = [truth.marker_names.index(marker.name) for marker in scene.object.markers]
        in_view = truth.visible[:, rows].all(axis=0).sum(axis=0) >= 3
        assert poses.valid[in_view].mean() >= 0.8, (demo, poses.valid[in_view].mean())
        assert poses.valid[in_view].all(), (demo, np.flatnonzero(in_view & ~poses.valid))
        # every frame posed but the 8 of regrasp's roll where no two cameras see two markers
        assert (~poses.valid).sum() <= UNPOSED_FRAMES.get(scene.name, 0), (demo, poses.valid)


def test_calibrated_cameras_project_like_the_true_cameras(processed) -> None:
    """The true marker positions of every demonstration, projected by each calibrated camera
    and by the true one (truth/cameras.json, in the reference robot's frame): 0.06-0.32 px RMS
    apart, 0.88 px at most."""
    scene, run = processed
    calibration = Calibration.load(run.calibration_path)
    cameras = read_json(scene.root / "truth" / "cameras.json")["cameras"]
    for demo in scene.demonstrations:
        points = load_demo_truth(scene.root, demo).markers_m.reshape(-1, 3)
        for camera in scene.camera_names:
            true_px = pixels_from_points(
                dlt_from_matrix(np.array(cameras[camera]["P_ref"])), points
            )
            apart = np.linalg.norm(pixels_of(calibration, camera, points) - true_px, axis=1)
            assert np.sqrt(np.mean(apart**2)) <= 0.5 and apart.max() <= 1.3, (demo, camera)


def test_distorting_lenses_and_a_late_camera_are_modelled(reconstructed) -> None:
    """wide_angle is push_pick_push through barrel-distorting lenses (k1 = -0.3), its second
    camera started 0.4 frame late: the calibration keeps the distorting lens model, recovers
    the offset within a tenth of a frame, and the poses come within 1.2x of push_pick_push's
    (wide_angle 0.44 mm and 0.45 deg RMS, push_pick_push 0.48 mm and 0.47 deg)."""
    figures = {}
    for name in ("wide_angle", "push_pick_push"):
        scene, run = reconstructed(name)
        markers = MarkerPath.load(run.demo_path("demo", "markers.csv"))
        poses = PosePath.load(run.demo_path("demo", "poses.csv"))
        figures[name] = reconstruction_errors(markers, poses, load_demo_truth(scene.root, "demo"))
    scene, run = reconstructed("wide_angle")
    quality = Calibration.load(run.calibration_path).quality
    assert quality.lens_model == "brown-conrady"
    cameras = read_json(scene.root / "truth" / "cameras.json")["cameras"]
    true_offset = cameras["cam1"]["start_offset_frames"] - cameras["cam0"]["start_offset_frames"]
    assert quality.extras["time_offset_frames.cam1"] == pytest.approx(true_offset, abs=0.1)
    for figure in ("position_rms_mm", "orientation_rms_deg"):
        assert figures["wide_angle"][figure] <= 1.2 * figures["push_pick_push"][figure], figure
    assert figures["wide_angle"]["valid_pose_fraction"] >= 0.99  # all but the first frame
