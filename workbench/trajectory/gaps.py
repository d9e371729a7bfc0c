"""Poses for frames without one: each gap is bridged by the minimum-jerk path between the
poses and velocities at its ends, the ends of the path hold the nearest known pose.

A hand that hides the markers hides them at the start or end of a motion, when a linear bridge
would spread the motion over the whole gap; the minimum-jerk bridge leaves the object at rest
next to a rest and moving next to a motion, as a demonstrator's hand moves.
"""

from __future__ import annotations

from itertools import pairwise

import numpy as np
from scipy.spatial.transform import Rotation

END_FIT_FRAMES = 4
"""A gap end's velocity is the slope of a line fitted to this many known frames nearest to it
on its side, no farther from it than the gap is long."""

MONOTONE_RATIO = 2.0
"""An end's velocity times the gap's length is at most this many times the change across the
gap, in the same direction: the bridge then never overshoots."""


def bridged(
    positions_m: np.ndarray, quaternions_xyzw: np.ndarray, kept: np.ndarray
) -> tuple[np.ndarray, Rotation]:
    """Positions (N, 3) and rotations of every frame from the `kept` frames (at least one)."""
    known = np.flatnonzero(kept)
    quaternions = quaternions_xyzw[_nearest(known, len(kept))]
    for before, after in pairwise(known):
        if after - before > 1:
            quaternions[before + 1 : after] = _turns(quaternions_xyzw, known, before, after)
    return bridged_values(positions_m, kept), Rotation.from_quat(quaternions)


def bridged_values(values: np.ndarray, kept: np.ndarray) -> np.ndarray:
    """Values (N, D) of every frame from the `kept` frames (at least one), gaps bridged."""
    known = np.flatnonzero(kept)
    filled = values[_nearest(known, len(kept))]
    for before, after in pairwise(known):
        if after - before > 1:
            filled[before + 1 : after] = _bridge(values, known, before, after)
    return filled


def _nearest(known: np.ndarray, count: int) -> np.ndarray:
    """Per frame, the first known frame at or after it (the last known one beyond them)."""
    return known[np.searchsorted(known, np.clip(np.arange(count), known[0], known[-1]))]


def _turns(quaternions_xyzw: np.ndarray, known: np.ndarray, before: int, after: int) -> np.ndarray:
    """Quaternions bridging the gap: the rotation vectors from the pose at `before` bridged."""
    base = Rotation.from_quat(quaternions_xyzw[before])
    reach_frames = max(after - before, END_FIT_FRAMES)
    near = known[(known > before - reach_frames) & (known < after + reach_frames)]
    relative = np.zeros((len(quaternions_xyzw), 3))
    relative[near] = (base.inv() * Rotation.from_quat(quaternions_xyzw[near])).as_rotvec()
    return (base * Rotation.from_rotvec(_bridge(relative, known, before, after))).as_quat()


def _bridge(values: np.ndarray, known: np.ndarray, before: int, after: int) -> np.ndarray:
    """Values (after - before - 1, D) between the known frames `before` and `after`: per
    component, the quintic with their values and fitted velocities at the ends and no
    acceleration there, the velocities limited so that it runs monotonically between them."""
    span = after - before
    s = (np.arange(1, span) / span)[:, None]
    change = values[after] - values[before]
    reach_frames = max(span, END_FIT_FRAMES)
    first_near = known[(known <= before) & (known > before - reach_frames)][-END_FIT_FRAMES:]
    last_near = known[(known >= after) & (known < after + reach_frames)][:END_FIT_FRAMES]
    reach = [np.minimum(0, MONOTONE_RATIO * change), np.maximum(0, MONOTONE_RATIO * change)]
    leave = np.clip(span * _velocity(values, first_near), *reach)
    arrive = np.clip(span * _velocity(values, last_near), *reach)
    return (
        values[before]
        + change * (10 * s**3 - 15 * s**4 + 6 * s**5)
        + leave * (s - 6 * s**3 + 8 * s**4 - 3 * s**5)
        + arrive * (-4 * s**3 + 7 * s**4 - 3 * s**5)
    )


def _velocity(values: np.ndarray, frames: np.ndarray) -> np.ndarray:
    """Per-frame slope (D,) of a line fitted to `values` at `frames`; zero for one frame."""
    if len(frames) < 2:
        return np.zeros(values.shape[1])
    return np.polyfit(frames, values[frames], 1)[0]
