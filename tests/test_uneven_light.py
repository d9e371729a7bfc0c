"""The shipped `uneven_light` scene: push_pick_push through cameras whose white balances differ
(cam0 warm, cam1 cold) under light that varies across the image and over time. The tracker
fits each camera's white balance from its first frames and tracks as on the evenly lit scene."""

from __future__ import annotations

from workbench.grading.truth import load_demo_truth, tracking_errors
from workbench.model import PixelTracks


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
