"""Synthetic carton paths with per-frame truth labels, and the grading of a segmentation.

A demonstration: rest, slide on the table turning about its normal, rest, lift-carry-rotate-
place, rest, slide again, rest; minimum-jerk timing at 15 fps. The table may be tilted; all is
expressed in a reference frame where the table is `table_plane` ([n, d], n.x + d = 0, n up).
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import pairwise

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from workbench.model import PosePath, Segment, Segmentation

FPS = 15.0
SIZE_M = (0.05, 0.06, 0.08)
BOUNDARY_FRAMES = 3
MOVES = (
    ("slide", (0.1, 0.15), 30.0, 2.5),
    ("carry", (0.0, 0.23), 0.0, 3.0),
    ("slide", (0.12, 0.02), 0.0, 2.0),
)
"""A lap: (motion, displacement in x, y (m), turn about the table normal (deg), duration (s))."""


@dataclass(frozen=True)
class SyntheticDemo:
    """Poses (box centre), a truth label per frame and the table plane, reference frame."""

    poses: PosePath
    labels: list[str]
    table_plane: np.ndarray


def minimum_jerk(tau: np.ndarray) -> np.ndarray:
    """s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5, clipped to [0, 1]."""
    tau = np.clip(tau, 0.0, 1.0)
    return tau**3 * (10 - 15 * tau + 6 * tau**2)


def _slide(position, rotation, to_xy, turn_deg, duration_s):
    tau = np.arange(1, round(duration_s * FPS) + 1) / round(duration_s * FPS)
    s = minimum_jerk(tau)[:, None]
    positions = position + s * (np.array([*to_xy, position[2]]) - position)
    rotations = Rotation.from_rotvec(s * [0.0, 0.0, np.radians(turn_deg)]) * rotation
    return positions, rotations


def _carry(position, rotation, to_xy, lift_m, rotate_deg, duration_s, half):
    """Lift, carry and place along a cubic Bezier curve (control points 4/3 of the lift above
    start and goal: it peaks at the lift height), rotating while aloft."""
    tau = np.arange(1, round(duration_s * FPS) + 1) / round(duration_s * FPS)
    s = minimum_jerk(tau)[:, None]
    goal_rotation = rotation * Rotation.from_euler("xyz", rotate_deg, degrees=True)
    goal = np.array([*to_xy, np.abs(goal_rotation.as_matrix()[2]) @ half])
    up = np.array([0.0, 0.0, lift_m * 4 / 3])
    control = [position, position + up, goal + up, goal]
    weights = [(1 - s) ** 3, 3 * s * (1 - s) ** 2, 3 * s**2 * (1 - s), s**3]
    positions = sum(w * point for w, point in zip(weights, control, strict=True))
    slerp = Slerp([0.0, 1.0], Rotation.concatenate([rotation, goal_rotation]))
    return positions, slerp(minimum_jerk((s[:, 0] - 0.25) / 0.5))


def demo_path(tilt_deg: float = 0.0, regrasp: bool = False, laps: int = 1) -> SyntheticDemo:
    """The demonstration (173 frames a lap), on a table tilted by `tilt_deg`; `regrasp` rolls
    the box 90 degrees while carrying it, so that it lands and slides on another face. Each
    further lap repeats the motions, mirrored across the x axis."""
    half = np.asarray(SIZE_M) / 2
    position, rotation = np.array([0.4, -0.2, half[2]]), Rotation.identity()
    rotate = [90.0, 0.0, 0.0] if regrasp else [0.0, 0.0, -30.0]
    positions, rotations, labels = [position] * 15, [rotation] * 15, ["rest"] * 15
    for lap in range(laps):
        for move, shift_xy, turn_deg, duration_s in MOVES:
            to_xy = position[:2] + np.multiply(shift_xy, (1, (-1) ** lap))
            if move == "slide":
                sampled, turned = _slide(position, rotation, to_xy, turn_deg, duration_s)
            else:
                sampled, turned = _carry(position, rotation, to_xy, 0.12, rotate, duration_s, half)
            position, rotation = sampled[-1], turned[-1]
            positions += [*sampled, *[position] * 15]
            rotations += [*turned, *[rotation] * 15]
            kind = "constrained" if move == "slide" else "unconstrained"
            labels += [kind] * len(sampled) + ["rest"] * 15
    tilt = Rotation.from_rotvec(np.radians(tilt_deg) * np.array([1.0, 0.5, 0.0]) / 1.25**0.5)
    offset_m = np.array([0.02, -0.01, 0.015])
    normal = tilt.apply([0.0, 0.0, 1.0])
    n = len(labels)
    poses = PosePath(
        frames=np.arange(n),
        times_s=np.arange(n) / FPS,
        positions_m=tilt.apply(np.array(positions)) + offset_m,
        quaternions_xyzw=(tilt * Rotation.concatenate(rotations)).as_quat(),
        valid=np.ones(n, dtype=bool),
    )
    return SyntheticDemo(poses, labels, np.r_[normal, -normal @ offset_m])


def noisy(
    poses: PosePath, sigma_m: float, sigma_deg: float, seed: int = 0, drop: int = 0
) -> PosePath:
    """Gaussian noise on every axis of position and orientation; `drop` frames made invalid."""
    rng = np.random.default_rng(seed)
    n = len(poses.frames)
    positions = poses.positions_m + rng.normal(0.0, sigma_m, (n, 3))
    turn = Rotation.from_rotvec(rng.normal(0.0, np.radians(sigma_deg), (n, 3)))
    quaternions = (turn * Rotation.from_quat(poses.quaternions_xyzw)).as_quat()
    valid = np.ones(n, dtype=bool)
    valid[rng.choice(n, drop, replace=False)] = False
    positions[~valid] = np.nan
    quaternions[~valid] = np.nan
    return PosePath(poses.frames, poses.times_s, positions, quaternions, valid)


@dataclass(frozen=True)
class Grade:
    """How a segmentation compares with the truth labels and table."""

    accuracy: float
    unmatched: list[tuple[str, int, int]]
    boundary_error_frames: int
    normal_error_deg: float
    offset_error_m: float

    def meets_floors(self) -> bool:
        """Accuracy >= 97%, every true segment matched, planes within 1 degree and 2 mm."""
        return (
            self.accuracy >= 0.97
            and not self.unmatched
            and self.normal_error_deg <= 1.0
            and self.offset_error_m <= 0.002
        )


def true_segments(labels: list[str]) -> list[tuple[str, int, int]]:
    """Runs of equal labels as (kind, first frame, last frame)."""
    cuts = [0, *(i for i in range(1, len(labels)) if labels[i] != labels[i - 1]), len(labels)]
    return [(labels[a], a, b - 1) for a, b in pairwise(cuts)]


def grade(segmentation: Segmentation, labels: list[str], table_plane: np.ndarray) -> Grade:
    """Per-frame accuracy, true segments without exactly one match within the boundary
    tolerance, the largest boundary error of the matches and the constrained planes' errors."""
    found = [[s.kind] * (s.end - s.start + 1) for s in segmentation.segments]
    found_labels = [kind for run in found for kind in run]
    accuracy = float(np.mean([a == b for a, b in zip(found_labels, labels, strict=True)]))
    unmatched, worst = [], 0
    for kind, first, last in true_segments(labels):
        matches = [
            max(abs(s.start - first), abs(s.end - last))
            for s in segmentation.segments
            if s.kind == kind
            and abs(s.start - first) <= BOUNDARY_FRAMES
            and abs(s.end - last) <= BOUNDARY_FRAMES
        ]
        if len(matches) == 1:
            worst = max(worst, matches[0])
        else:
            unmatched.append((kind, first, last))
    planes = [s.plane for s in segmentation.segments if s.kind == "constrained"]
    normal_deg = [np.degrees(np.arccos(min(1.0, p[:3] @ table_plane[:3]))) for p in planes]
    offsets = [abs(p[3] - table_plane[3]) for p in planes]
    return Grade(accuracy, unmatched, worst, max(normal_deg, default=0.0), max(offsets, default=0))


def carry_demonstration(
    start_xy_m: tuple[float, float],
    end_xy_m: tuple[float, float],
    turn_deg: float,
    turn_axis: str = "z",
    lift_m: float = 0.1,
    centre_height_m: float = 0.04,
    rest_frames: int = 10,
    moving_frames: int = 60,
    fps: float = 15.0,
) -> tuple[PosePath, Segmentation]:
    """An upright carton carried from one spot on the table (z = 0) to another, lifted and
    turned on the way about `turn_axis` of the table frame ("z": the vertical), with rests
    before and after: its poses and its true segmentation. A turn about a horizontal axis
    should end with the carton resting on a face (a multiple of 90 degrees, with a centre
    height to match)."""
    count = 2 * rest_frames + moving_frames
    progress = np.clip((np.arange(count) - rest_frames) / (moving_frames - 1), 0.0, 1.0)
    smooth = 3 * progress**2 - 2 * progress**3
    start, end = np.array(start_xy_m), np.array(end_xy_m)
    xy = start + smooth[:, None] * (end - start)
    z = centre_height_m + lift_m * np.sin(np.pi * smooth)
    quaternions = Rotation.from_euler(
        turn_axis, (smooth * turn_deg)[:, None], degrees=True
    ).as_quat()
    poses = PosePath(
        np.arange(count),
        np.arange(count) / fps,
        np.column_stack([xy, z]),
        quaternions,
        np.ones(count, bool),
    )
    last = rest_frames + moving_frames
    segments = [
        Segment("rest", 0, rest_frames - 1),
        Segment("unconstrained", rest_frames, last - 1),
        Segment("rest", last, count - 1),
    ]
    return poses, Segmentation(segments, np.array([[0.0, 0.0, 1.0, 0.0]]))
