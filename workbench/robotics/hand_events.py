"""When the demonstrator's hand takes and lets go of the object, and the task's phases.

A carry is an unconstrained segment of the object's path. Its grasp is the first frame of the
run of frames, around the object's start, in which the hand's opening stays within a
tolerance of the opening it holds the object with (the median over the carry); its release
is the last frame of that run around the object's stop. A hand that reaches and leaves with
its fingers no wider than its grip shows no such run end within `MAX_CLOSING_S`: the events
are then the object's own start and stop (`from_opening` False), as they are when the hand's
opening is unknown throughout the carry (its holding opening then NaN).

The phases come from the velocity profile of the hand's tool point: the `velocity-breaks`
segmenter finds where the hand rests; the approach runs from the end of the hand's last rest
before the grasp, the retreat up to its first rest after the release.
"""

from __future__ import annotations

import numpy as np

from workbench.model import Segmentation
from workbench.model.plan import Carry
from workbench.robotics.hand import GripperPath
from workbench.robotics.hand_tool import tool_poses
from workbench.segmentation.breaks import velocity_breaks_segmenter

CLOSED_TOLERANCE_M = 0.002  # the least opening tolerance around the holding opening
NOISE_FACTOR = 3.0  # ... or this many times the opening's noise while holding
MAX_CLOSING_S = 1.5  # how long before the object moves the fingers may have closed on it


def hand_rests(gripper: GripperPath, fps: float) -> list[tuple[int, int]]:
    """The frame ranges (inclusive) in which the hand rests, by `velocity-breaks` on its tool
    point."""
    segmenter = velocity_breaks_segmenter()
    found = segmenter.segment(tool_poses(gripper, fps), (0.0, 0.0, 0.0))
    return [(s.start, s.end) for s in found.segments if s.kind == "rest"]


def carries(gripper: GripperPath, segmentation: Segmentation, fps: float) -> list[Carry]:
    """Every grasped carry of a demonstration: its events and the hand's approach and retreat.
    The opening tolerance is `CLOSED_TOLERANCE_M`, or three times the opening's noise while
    holding when that is more."""
    rests = hand_rests(gripper, fps) if gripper.valid.any() else []
    opening = gripper.opening_m  # known wherever thumb and index are, wrist or not
    reach = max(1, round(MAX_CLOSING_S * fps))
    found = []
    for index, segment in enumerate(segmentation.segments):
        if segment.kind != "unconstrained":
            continue
        held = opening[segment.start : segment.end + 1]
        if not np.isfinite(held).any():  # the hand's opening unknown while it carries
            found.append(Carry(index, segment.start, segment.start, segment.end, segment.end,
                               float("nan"), False))  # fmt: skip
            continue
        holding = float(np.nanmedian(held))
        noise = 1.4826 * float(np.nanmedian(np.abs(held - holding)))
        closed = opening <= holding + max(CLOSED_TOLERANCE_M, NOISE_FACTOR * noise)
        grasp = _run_end(closed, opening, segment.start, -1, reach)
        release = _run_end(closed, opening, segment.end, +1, reach)
        seen = grasp is not None and release is not None
        grasp = grasp if seen else segment.start
        release = release if seen else segment.end
        approach_start = max((end + 1 for _, end in rests if end < grasp), default=0)
        retreat_end = min(
            (start - 1 for start, _ in rests if start > release), default=len(opening) - 1
        )
        found.append(Carry(index, approach_start, grasp, release, retreat_end, holding, seen))
    return found


def _run_end(
    closed: np.ndarray, opening: np.ndarray, start: int, step: int, reach: int
) -> int | None:
    """From `start`, the last frame in direction `step` of the run of closed frames (frames
    without an opening are passed over); None when the run goes on for `reach` frames (the
    opening shows no event). A `start` that is not closed moves inwards to the first that is."""
    frame = start
    while 0 <= frame < len(closed) and not closed[frame] and abs(frame - start) < reach:
        frame -= step
    last = frame
    while 0 <= frame + step < len(closed) and abs(frame + step - start) <= reach:
        frame += step
        if np.isnan(opening[frame]):
            continue
        if not closed[frame]:
            return last
        last = frame
    return None


def phases(carried: list[Carry], frame_count: int) -> list[str]:
    """Each frame's phase: wait, approach, transport or retreat."""
    labels = ["wait"] * frame_count
    for carry in carried:
        spans = (
            ("approach", carry.approach_start, carry.grasp),
            ("transport", carry.grasp, carry.release + 1),
            ("retreat", carry.release + 1, carry.retreat_end + 1),
        )
        for name, first, stop in spans:
            labels[first:stop] = [name] * max(stop - first, 0)
    return labels
