"""Marker positions for frames without one, filled as `PosePath.filled` fills poses.

Every stage fills the gaps of an object's path the same way: each gap between known frames is
bridged by the minimum-jerk path between the values and velocities at its ends
(`workbench.geometry.bridged_values`). A hand that hides the markers hides them at the start or
end of a motion, when a linear bridge would spread the motion over the whole gap; the
minimum-jerk bridge leaves the object at rest next to a rest and moving next to a motion, as a
demonstrator's hand moves.

The hand's own markers are the one exception, and say so (`bridge="linear"`): a fingertip
hidden for a few frames is hidden while the hand moves fast past the carton's edge, next to
frames whose blobs are cut by it, and the chord between the two frames around the gap follows
it better than velocities fitted to those frames (on `bundle` the tool point's RMS error over
the approach, carry and retreat is 0.47-1.90 mm with chords, 0.50-3.08 mm with minimum-jerk
bridges).
"""

from __future__ import annotations

from itertools import pairwise
from typing import Literal

import numpy as np

from workbench.geometry import bridged_values


def filled_positions(
    positions_m: np.ndarray,
    known: np.ndarray | None = None,
    max_gap_frames: int | None = None,
    bridge: Literal["minimum-jerk", "linear"] = "minimum-jerk",
) -> np.ndarray:
    """Positions [F, 3] of a marker track with its gaps filled: every gap between `known` frames
    (default: the finite ones) of at most `max_gap_frames` frames (default: any) bridged by the
    minimum-jerk path (or the chord, `bridge="linear"`); longer gaps and the frames before the
    first and after the last known one NaN. A track without a known frame stays all NaN."""
    known = np.all(np.isfinite(positions_m), axis=1) if known is None else np.asarray(known, bool)
    frames = np.flatnonzero(known)
    if bridge == "linear":
        filled = _chords(positions_m, known)
    else:
        filled = np.full(positions_m.shape, np.nan)
        if len(frames):
            span = slice(frames[0], frames[-1] + 1)
            filled[span] = bridged_values(positions_m[span], known[span])
    if max_gap_frames is not None and len(frames):
        index = np.arange(len(known))
        before = np.maximum.accumulate(np.where(known, index, -1))
        after = np.minimum.accumulate(np.where(known, index, len(known))[::-1])[::-1]
        filled[after - before - 1 > max_gap_frames] = np.nan
    return filled


def _chords(positions_m: np.ndarray, known: np.ndarray) -> np.ndarray:
    """The known positions, each gap between two known frames filled along their chord."""
    filled = np.where(known[:, None], positions_m, np.nan)
    for before, after in pairwise(np.flatnonzero(known)):
        if after - before > 1:
            share = np.linspace(0.0, 1.0, after - before + 1)[1:-1, None]
            filled[before + 1 : after] = (1 - share) * filled[before] + share * filled[after]
    return filled
