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
from workbench.model import Calibration, MarkerPath, PixelTracks, PosePath

SCENES = ["push_pick_push", "regrasp", "dual", "bundle"]  # the scenes without robot error


@pytest.fixture(params=SCENES)
def processed(request, reconstructed):
    """A scene run through calibration, tracking and reconstruction (once per session)."""
    return reconstructed(request.param)


def test_calibration_meets_its_figures(processed) -> None:
    scene, run = processed
    calibration = Calibration.load(run.calibration_path)
    for camera in scene.camera_names:
        assert calibration.cameras[camera].reprojection_rms_px <= 0.5
    assert calibration.quality.leave_one_out_rms_mm <= 2.0


def test_robot_transforms_match_truth(processed) -> None:
    scene, run = processed
    calibration = Calibration.load(run.calibration_path)
    for robot, truth in true_robot_transforms(scene.root).items():
        found = calibration.robots[robot].T_ref_from_robot
        assert np.linalg.norm(found[:3, 3] - truth[:3, 3]) <= 2e-3, robot
        assert rotation_angle_deg(found[:3, :3], truth[:3, :3]) <= 0.2, robot


def test_tracking_is_accurate_and_flags_every_occlusion(processed) -> None:
    scene, run = processed
    for demo in scene.demonstrations:
        tracks = PixelTracks.load(run.demo_path(demo, "tracks.npz"))
        figures = tracking_errors(tracks, load_demo_truth(scene.root, demo))
        assert figures["median_px"] <= 0.5, (demo, figures)
        assert figures["p95_px"] <= 1.5, (demo, figures)
        assert figures["unflagged_occlusions"] == 0, (demo, figures)
        assert figures["max_px"] < 5.0, (demo, figures)  # no identity swap
        assert figures["max_reacquisition_frames"] <= 2, (demo, figures)


def test_reconstruction_meets_its_figures(processed) -> None:
    scene, run = processed
    for demo in scene.demonstrations:
        markers = MarkerPath.load(run.demo_path(demo, "markers.csv"))
        poses = PosePath.load(run.demo_path(demo, "poses.csv"))
        truth = load_demo_truth(scene.root, demo)
        figures = reconstruction_errors(markers, poses, truth)
        assert figures["marker_rms_mm"] <= 2.0, (demo, figures)
        assert figures["position_rms_mm"] <= 2.0, (demo, figures)
        assert figures["orientation_rms_deg"] <= 1.0, (demo, figures)
        # A pose wherever three object markers are in view of both cameras.
        rows = [truth.marker_names.index(marker.name) for marker in scene.object.markers]
        in_view = truth.visible[:, rows].all(axis=0).sum(axis=0) >= 3
        assert poses.valid[in_view].mean() >= 0.8, (demo, poses.valid[in_view].mean())
