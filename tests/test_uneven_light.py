"""The shipped `uneven_light` scene: push_pick_push through cameras whose white balances differ
(cam0 warm, cam1 cold) under light that varies across the image and over time. The tracker
fits each camera's white balance from its first frames and tracks as on the evenly lit scene;
the calibrator fits it too, and calibrates as there."""

from __future__ import annotations

from workbench.grading.truth import load_demo_truth, reconstruction_errors, tracking_errors
from workbench.model import Calibration, MarkerPath, PixelTracks, PosePath


def test_the_tracker_meets_the_evenly_lit_figures_without_an_identity_swap(reconstructed) -> None:
    """Tracking figures within the evenly lit scene's (0.20-0.23 px median, 0.53-0.59 px at
    the 95th percentile; here 0.21 and 0.54 px), and every marker within 3 px of its true
    projection in every frame it is taken as visible (a swap puts it tens of pixels off:
    210 px at the 95th percentile with the nominal colours)."""
    scene, run = reconstructed("uneven_light")
    tracks = PixelTracks.load(run.demo_path("demo", "tracks.npz"))
    truth = load_demo_truth(scene.root, "demo")
    figures = tracking_errors(tracks, truth)
    assert figures["median_px"] <= 0.35, figures
    assert figures["p95_px"] <= 0.9, figures
    assert figures["max_px"] <= 3.0, figures
    assert figures["unflagged_occlusions"] == 0, figures
    assert figures["missed_visible_fraction"] <= 0.075, figures
    assert figures["max_reacquisition_frames"] <= 2, figures


def test_calibration_and_poses_come_within_1_2x_of_the_evenly_lit_scene(reconstructed) -> None:
    """The calibrator fits each camera's white balance too (frames spread over the calibration
    clip and the demonstration's first): reprojection, leave-one-out and the object's pose RMS
    within 1.2x of push_pick_push's (here 0.148 / 0.178 px, 0.385 mm, 0.52 mm and 0.47 deg,
    against 0.125 / 0.174 px, 0.341 mm, 0.48 mm and 0.47 deg; with the nominal colours cam1's
    reprojection is 1.56 px and the leave-one-out error 6.7 mm)."""
    figures = {}
    for name in ("uneven_light", "push_pick_push"):
        scene, run = reconstructed(name)
        calibration = Calibration.load(run.calibration_path)
        markers = MarkerPath.load(run.demo_path("demo", "markers.csv"))
        poses = PosePath.load(run.demo_path("demo", "poses.csv"))
        errors = reconstruction_errors(markers, poses, load_demo_truth(scene.root, "demo"))
        figures[name] = {
            **{
                camera: calibration.cameras[camera].reprojection_rms_px
                for camera in scene.camera_names
            },
            "leave_one_out_mm": calibration.quality.leave_one_out_rms_mm,
            "position_rms_mm": errors["position_rms_mm"],
            "orientation_rms_deg": errors["orientation_rms_deg"],
        }
    for figure, value in figures["uneven_light"].items():
        assert value <= 1.2 * figures["push_pick_push"][figure], (figure, figures)
