"""The `hough-plane` segmenter: frames touching a Hough support plane slide on it.

Rests come from the speed profile; a moving frame whose lowest point lies on a support plane
is in contact with it, any other moving frame is free. Runs of contact are then tested as a
whole (on the plane, keeping the tilt, moving along it) and short runs are merged.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from workbench.framework.stages import Progress, no_progress
from workbench.model import PosePath, Segment, Segmentation
from workbench.segmentation.planes import (
    HOUGH_PARAMETERS,
    SupportSegmenter,
    plane_heights,
    run_segment,
    segmentation_of,
)
from workbench.segmentation.profile import (
    FREE,
    MOTION_PARAMETERS,
    REST,
    MotionSettings,
    Track,
    merge_short_runs,
    runs,
)

PARAMETERS = MOTION_PARAMETERS + HOUGH_PARAMETERS
"""Every parameter of `HoughPlaneSegmenter`."""


class HoughPlaneSegmenter(SupportSegmenter):
    """Cuts a path by contact with the support planes of a 3D Hough transform."""

    def segment(
        self, poses: PosePath, box_size_m: Sequence[float], progress: Progress = no_progress
    ) -> Segmentation:
        """Rest, constrained and unconstrained segments covering every frame, and the planes."""
        motion, track, rest, planes = self.prepare(poses, box_size_m, progress)
        labels = merge_short_runs(
            contact_labels(track, motion, rest, planes), motion.min_run_frames
        )
        segments = [
            run_segment(track, motion, planes, label, first, last)
            for label, first, last in runs(labels)
        ]
        progress("segment", 3, 3)
        return segmentation_of(_fused(segments), planes)


def contact_labels(
    track: Track, motion: MotionSettings, rest: np.ndarray, planes: list[np.ndarray]
) -> np.ndarray:
    """Per frame: REST, the index of the plane a moving frame touches (the nearest), or FREE."""
    if not planes:
        return np.where(rest, REST, FREE)
    heights = np.abs(
        np.column_stack([plane_heights(track, motion.half_size_m, plane) for plane in planes])
    )
    nearest = np.argmin(heights, axis=1)
    touching = heights[np.arange(len(nearest)), nearest] < motion.plane_residual_m
    return np.where(rest, REST, np.where(touching, nearest, FREE))


def _fused(segments: list[Segment]) -> list[Segment]:
    """Neighbouring unconstrained segments joined (a contact run that failed the slide test)."""
    fused: list[Segment] = []
    for segment in segments:
        if fused and segment.kind == fused[-1].kind == "unconstrained":
            fused[-1] = Segment("unconstrained", fused[-1].start, segment.end)
        else:
            fused.append(segment)
    return fused
