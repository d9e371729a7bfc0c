"""Aligning demonstrations by progress along their path, the bundle's mean and envelope, and
the energy cost of a path. Positions are [frame, xyz] in metres; NaN marks a missing frame."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from workbench.trajectory.gaps import filled_positions


def fill_gaps(positions_m: np.ndarray) -> np.ndarray:
    """The positions from the first to the last finite frame, interior gaps bridged by the
    minimum-jerk path that keeps the velocities at their ends (`gaps.filled_positions`)."""
    finite = np.all(np.isfinite(positions_m), axis=1)
    if not finite.any():
        raise ValueError("a path needs at least one valid frame")
    first, last = np.flatnonzero(finite)[[0, -1]]
    return filled_positions(positions_m, finite)[first : last + 1]


def lost_frames(positions_m: np.ndarray) -> int:
    """Frames without a position between the first and the last finite one."""
    finite = np.flatnonzero(np.all(np.isfinite(positions_m), axis=1))
    return int(finite[-1] - finite[0] + 1 - len(finite)) if len(finite) else 0


def energy_cost_m2(positions_m: np.ndarray) -> float:
    """sum_k |x_k - x_(k-1)|^2 over frames (m^2), gaps bridged as the motion goes on (a linear
    fill would be the least energy a gap can have, and make a member with lost frames cheap)."""
    return float(np.sum(np.diff(fill_gaps(positions_m), axis=0) ** 2))


def spaced_indices(tracks: Sequence[tuple[np.ndarray, float]]) -> list[int]:
    """Frames to keep: the first, each at which any track (values [F, D], step) has moved at
    least its step from the last frame kept, and the last."""
    count = len(tracks[0][0])
    kept = [0]
    for index in range(1, count):
        moved = any(
            np.linalg.norm(values[index] - values[kept[-1]]) >= step for values, step in tracks
        )
        if moved or index == count - 1:
            kept.append(index)
    return kept


def progress_by_arc_length(positions_m: np.ndarray, step_m: float) -> tuple[list[int], np.ndarray]:
    """Frames spaced `step_m` apart along the path, and the arc length up to each over the
    total, in [0, 1].

    Measuring between points `step_m` apart keeps jitter while the object rests (well below
    `step_m`) from adding progress.
    """
    kept = spaced_indices([(positions_m, step_m)])
    steps = np.linalg.norm(np.diff(positions_m[kept], axis=0), axis=1)
    length = np.r_[0.0, np.cumsum(steps)]
    if length[-1] <= 0:
        return kept, np.linspace(0.0, 1.0, len(kept))
    return kept, length / length[-1]


def resample_by_progress(
    positions_m: np.ndarray, progress: np.ndarray, samples: np.ndarray
) -> np.ndarray:
    """Positions [K, 3] at the progress `samples`, interpolated linearly between the
    positions [P, 3] at their `progress` [P]; where progress stands still, the first is used."""
    reached, first = np.unique(progress, return_index=True)
    return np.stack(
        [np.interp(samples, reached, positions_m[first, axis]) for axis in range(3)], axis=1
    )


def align_paths(
    paths_m: list[np.ndarray], sample_count: int, step_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """Progress samples [K] in [0, 1] and every path resampled on them [N, K, 3]."""
    samples = np.linspace(0.0, 1.0, sample_count)
    resampled = []
    for path in paths_m:
        filled = fill_gaps(path)
        kept, progress = progress_by_arc_length(filled, step_m)
        resampled.append(resample_by_progress(filled[kept], progress, samples))
    return samples, np.stack(resampled)


def mean_and_envelope(member_positions_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The mean path [K, 3] of the members [N, K, 3], and the largest distance of any member
    from it at each sample [K] (metres)."""
    mean = member_positions_m.mean(axis=0)
    return mean, np.linalg.norm(member_positions_m - mean, axis=2).max(axis=0)
