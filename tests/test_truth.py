"""Grading helpers: re-acquisition delays after occlusions."""

from __future__ import annotations

import numpy as np

from workbench.grading.truth import reacquisition_delays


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
