"""Calibrating a two-camera recording of a ChArUco board, frames paired by capture time.

The inputs per camera are the board's corner pixels [frames, corners, 2]
(charuco.detect_corners) and the frames' capture times [frames] (charuco.read_timestamps).
Frames are paired by time: each frame of the first camera with the second camera's nearest
frame (at most `max_skew_s` apart), and the second camera's corners are interpolated
linearly to the first camera's capture time; every unpaired frame is a view of one camera.

Capture software stamps a frame when it receives it, so two cameras' stamps may differ from
their exposure times by different latencies. `estimate_time_offset` finds the constant
offset (s) to add to the second camera's stamps: the one under which the joint refinement
over the views both cameras see reprojects best (a bounded scalar search).
`calibrate_recording` estimates it, then calibrates (board_calibration.calibrate_board) on
the views paired with it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar

from workbench.vision.board_calibration import (
    BoardCalibration,
    calibrate_board,
    corner_distance_errors,
    sees_board,
)
from workbench.vision.charuco import Board, paired_frames, pixels_at_times
from workbench.vision.dlt import CalibrationInputError
from workbench.vision.lens import LensCamera, points_from_pixels

OFFSET_TOLERANCE_S = 0.005  # the offset search stops within this of the best offset
OFFSET_SEARCH_EVALUATIONS = 12  # refinement steps per tried offset: a far one stays costly

Views = list[dict[str, np.ndarray]]


def views_from_recording(
    pixels_px: Mapping[str, np.ndarray],
    times_s: Mapping[str, np.ndarray],
    max_skew_s: float,
    offset_s: float = 0.0,
    interpolate: bool = True,
) -> tuple[Views, np.ndarray]:
    """The views of a two-camera recording (the first camera the reference) and its frame
    pairs [P, 2]; `offset_s` is added to the second camera's times first. Paired frames form
    one view (the second camera's corners interpolated to the first camera's time when
    `interpolate`, else its nearest frame's), every other frame a view of its own."""
    first, second = list(pixels_px)
    times_second = times_s[second] + offset_s
    pairs = paired_frames(times_s[first], times_second, max_skew_s)
    moved = pixels_px[second][pairs[:, 1]]
    if interpolate:
        moved = pixels_at_times(times_second, pixels_px[second], times_s[first][pairs[:, 0]])
    views: Views = [
        {first: pixels_px[first][a], second: pixels}
        for (a, _), pixels in zip(pairs, moved, strict=True)
    ]
    for name, column in ((first, 0), (second, 1)):
        alone = np.setdiff1d(np.arange(len(pixels_px[name])), pairs[:, column])
        views += [{name: pixels_px[name][frame]} for frame in alone]
    return views, pairs


def shared_views(views: Views, cameras: Sequence[str]) -> Views:
    """The views in which every one of `cameras` sees the board."""
    return [view for view in views if all(sees_board(view, name) for name in cameras)]


def offset_cost_px2(
    board: Board,
    pixels_px: Mapping[str, np.ndarray],
    times_s: Mapping[str, np.ndarray],
    sizes_px: Mapping[str, tuple[int, int]],
    offset_s: float,
) -> float:
    """The mean of the cameras' squared reprojection RMS (px^2) after the joint refinement
    (at most OFFSET_SEARCH_EVALUATIONS steps) over the views both cameras see, paired under
    `offset_s` (inf when too few)."""
    views, _ = views_from_recording(pixels_px, times_s, np.inf, offset_s)
    try:
        fit = calibrate_board(
            board, shared_views(views, list(sizes_px)), sizes_px, OFFSET_SEARCH_EVALUATIONS
        )
    except CalibrationInputError:
        return float("inf")
    return float(np.mean([rms**2 for rms in fit.rms_px.values()]))


def estimate_time_offset(
    board: Board,
    pixels_px: Mapping[str, np.ndarray],
    times_s: Mapping[str, np.ndarray],
    sizes_px: Mapping[str, tuple[int, int]],
    max_offset_s: float,
) -> float:
    """The offset (s) within ±`max_offset_s` to add to the second camera's times under which
    the two cameras' views agree best (`offset_cost_px2`), to OFFSET_TOLERANCE_S."""
    fit = minimize_scalar(
        lambda offset: offset_cost_px2(board, pixels_px, times_s, sizes_px, offset),
        bounds=(-max_offset_s, max_offset_s),
        method="bounded",
        options={"xatol": OFFSET_TOLERANCE_S},
    )
    return float(fit.x)


@dataclass
class RecordingCalibration:
    """A board calibration of a recording, the second camera's time offset (s) it was
    paired with, and the frame pairs [P, 2] (first camera's frame, second camera's)."""

    calibration: BoardCalibration
    offset_s: float
    pairs: np.ndarray
    views: Views


def calibrate_recording(
    board: Board,
    pixels_px: Mapping[str, np.ndarray],
    times_s: Mapping[str, np.ndarray],
    sizes_px: Mapping[str, tuple[int, int]],
    max_skew_s: float,
    max_offset_s: float = 0.0,
) -> RecordingCalibration:
    """Calibrate two cameras on a board recording: the second camera's time offset
    estimated within ±`max_offset_s` (0: the stamps are taken as they are), frames paired at
    most `max_skew_s` apart, then the joint refinement over all views."""
    offset = 0.0
    if max_offset_s > 0:
        offset = estimate_time_offset(board, pixels_px, times_s, sizes_px, max_offset_s)
    views, pairs = views_from_recording(pixels_px, times_s, max_skew_s, offset)
    return RecordingCalibration(calibrate_board(board, views, sizes_px), offset, pairs, views)


def shared_view_errors(
    board: Board, cameras: Mapping[str, LensCamera], views: Views
) -> tuple[np.ndarray, int]:
    """Corner-distance errors (m) of the corners triangulated by `cameras` in every view
    both cameras see, and how many views those were."""
    names = list(cameras)
    errors = [
        corner_distance_errors(
            board, points_from_pixels([cameras[n] for n in names], [view[n] for n in names])
        )
        for view in shared_views(views, names)
    ]
    return (np.concatenate(errors) if errors else np.zeros(0)), len(errors)
