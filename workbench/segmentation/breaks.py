"""The `velocity-breaks` segmenter: minima of the smoothed speed split the motion.

Rests come from the speed profile as for `hough-plane`; each motion between rests is split at
the local minima of its speed that lie below `break_speed_m_per_s` (and stand out of the
profile by half of it), and each primitive is tested as a whole against the support planes.
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import pairwise

import numpy as np
from scipy.signal import find_peaks

from workbench.framework.stages import Parameter, ParameterValue, Progress, no_progress
from workbench.model import PosePath, Segmentation
from workbench.segmentation.planes import (
    HOUGH_PARAMETERS,
    SupportSegmenter,
    run_segment,
    segmentation_of,
)
from workbench.segmentation.profile import (
    MOTION_PARAMETERS,
    MOVING,
    REST,
    MotionSettings,
    merge_short_runs,
    runs,
    speeds,
)

BREAK_PARAMETERS = (
    Parameter(
        "break_speed_m_per_s", 0.03, "m/s", "speed minima below this split a motion", above=0
    ),
)


PARAMETERS = MOTION_PARAMETERS + HOUGH_PARAMETERS + BREAK_PARAMETERS
"""Every parameter of `VelocityBreaksSegmenter`."""


class VelocityBreaksSegmenter(SupportSegmenter):
    """Cuts a path at the break points of its speed profile."""

    def __init__(self, break_speed_m_per_s: float, **values: ParameterValue) -> None:
        super().__init__(**values)
        self.break_speed_m_per_s = break_speed_m_per_s

    def segment(
        self, poses: PosePath, box_size_m: Sequence[float], progress: Progress = no_progress
    ) -> Segmentation:
        """Rest, constrained and unconstrained segments covering every frame, and the planes."""
        motion, track, rest, planes = self.prepare(poses, box_size_m, progress)
        speed, _ = speeds(track)
        labels = merge_short_runs(np.where(rest, REST, MOVING), motion.min_run_frames)
        primitives = []
        for label, first, last in runs(labels):
            cuts = self._breaks(speed[first : last + 1], motion) if label == MOVING else []
            edges = [first, *(first + cut for cut in cuts), last + 1]
            primitives += [(label, a, b - 1) for a, b in pairwise(edges)]
        segments = [
            run_segment(track, motion, planes, label, first, last)
            for label, first, last in primitives
        ]
        progress("segment", 3, 3)
        return segmentation_of(segments, planes)

    def _breaks(self, speed: np.ndarray, motion: MotionSettings) -> list[int]:
        """Indices that start a new primitive: prominent speed minima below the break speed,
        each at least `min_run_frames` from the ends and from the previous break."""
        minima, _ = find_peaks(
            -speed, height=-self.break_speed_m_per_s, prominence=self.break_speed_m_per_s / 2
        )
        shortest = motion.min_run_frames
        cuts: list[int] = []
        for index in minima:
            after_previous = index - (cuts[-1] if cuts else 0) >= shortest
            if after_previous and len(speed) - index >= shortest:
                cuts.append(int(index))
        return cuts


def velocity_breaks_segmenter(**given: ParameterValue) -> VelocityBreaksSegmenter:
    """A `VelocityBreaksSegmenter` with its default parameters, updated by `given`."""
    return VelocityBreaksSegmenter(**{**{p.name: p.default for p in PARAMETERS}, **given})
