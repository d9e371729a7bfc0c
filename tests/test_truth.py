"""Grading helpers: re-acquisition delays after occlusions; a partial truth/ read."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from workbench.grading.truth import (
    load_demo_truth,
    reacquisition_delays,
    reconstruction_errors,
    tracking_errors,
)


def test_delay_counts_from_the_frame_the_marker_is_whole_again() -> None:
    fraction = np.array([1.0, 1.0, 0.0, 0.0, 0.5, 0.9, 1.0, 1.0, 0.0, 1.0])
    tracked = np.array([1, 1, 0, 0, 0, 0, 1, 1, 0, 1], bool)
    assert reacquisition_delays(tracked, fraction) == [1, 0]


def test_a_marker_never_seen_again_counts_its_whole_run() -> None:
    fraction = np.array([1.0, 0.0, 1.0, 1.0, 1.0, 1.0])
    tracked = np.array([1, 0, 0, 0, 0, 0], bool)
    assert reacquisition_delays(tracked, fraction) == [4]


def test_a_reappearance_that_never_gets_whole_is_not_counted() -> None:
    fraction = np.array([1.0, 0.0, 0.5, 0.6, 0.0])
    tracked = np.array([1, 0, 0, 0, 0], bool)
    assert reacquisition_delays(tracked, fraction) == []


SAMPLE_TRUTH = Path(__file__).resolve().parents[1] / "sample_data" / "push_pick_push" / "truth"


def _partial_truth(tmp_path: Path, kept: tuple[str, ...]) -> Path:
    """A scene folder whose truth/demo/ holds only the files `kept` of push_pick_push's."""
    folder = tmp_path / "scene" / "truth" / "demo"
    folder.mkdir(parents=True)
    for name in kept:
        shutil.copy(SAMPLE_TRUTH / "demo" / name, folder / name)
    return tmp_path / "scene"


def test_truth_without_labels_and_visibility_has_poses_and_markers(tmp_path: Path) -> None:
    truth = load_demo_truth(_partial_truth(tmp_path, ("poses.csv", "markers.csv")), "demo")
    full = load_demo_truth(SAMPLE_TRUTH.parent, "demo")
    assert truth.labels is None and truth.camera_names is None and truth.visible is None
    assert truth.marker_names == full.marker_names
    np.testing.assert_array_equal(truth.markers_m, full.markers_m)
    np.testing.assert_array_equal(truth.poses.positions_m, full.poses.positions_m)


def test_truth_with_poses_only_grades_neither_tracking_nor_markers(tmp_path: Path) -> None:
    truth = load_demo_truth(_partial_truth(tmp_path, ("poses.csv",)), "demo")
    assert truth.marker_names == [] and truth.markers_m is None and truth.pixels_px is None
    with pytest.raises(ValueError, match=r"no visibility\.csv"):
        tracking_errors(None, truth)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"no markers\.csv"):
        reconstruction_errors(None, None, truth)  # type: ignore[arg-type]
