"""Marker positions for frames without one, filled as `PosePath.filled` fills poses.

Every stage fills gaps the same way: each gap between known frames is bridged by the
minimum-jerk path between the values and velocities at its ends (`workbench.geometry.
bridged_values`). A hand that hides the markers hides them at the start or end of a motion,
when a linear bridge would spread the motion over the whole gap; the minimum-jerk bridge leaves
the object at rest next to a rest and moving next to a motion, as a demonstrator's hand moves.
"""

from __future__ import annotations

import numpy as np

from workbench.geometry import bridged_values


def filled_positions(
    positions_m: np.ndarray, known: np.ndarray | None = None, max_gap_frames: int | None = None
) -> np.ndarray:
    """Positions [F, 3] of a marker track with its gaps filled: every gap between `known` frames
    (default: the finite ones) of at most `max_gap_frames` frames (default: any) bridged by the
    minimum-jerk path; longer gaps and the frames before the first and after the last known one
    NaN. A track without a known frame stays all NaN."""
    known = np.all(np.isfinite(positions_m), axis=1) if known is None else np.asarray(known, bool)
    filled = np.full(positions_m.shape, np.nan)
    frames = np.flatnonzero(known)
    if len(frames) == 0:
        return filled
    first, last = frames[0], frames[-1]
    span = slice(first, last + 1)
    filled[span] = bridged_values(positions_m[span], known[span])
    if max_gap_frames is not None:
        index = np.arange(len(known))
        before = np.maximum.accumulate(np.where(known, index, -1))
        after = np.minimum.accumulate(np.where(known, index, len(known))[::-1])[::-1]
        filled[after - before - 1 > max_gap_frames] = np.nan
    return filled
