"""Support planes of the box: its lowest points, a 3D Hough transform over them, least-squares
refinement, and the test whether a run of frames slides on a plane.

Inside this module a plane is [nx, ny, nz, d] with n.x = d (`segmentation_of` hands them out
in the data model's form, n.x + d = 0), the unit normal pointing from the support towards the
object. The box's lowest point along n lies `|R^T n| . half_size` below its centre, so the
lowest points of a box sliding on a table lie on the table itself, whichever face is down.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np

from workbench.framework.stages import (
    ParameterValue,
    Progress,
    parameters_of,
    setting,
    settings_from,
)
from workbench.model import PosePath, Segment, Segmentation
from workbench.segmentation.profile import (
    MOVING,
    REST,
    MotionSettings,
    Track,
    motion_settings,
    rest_limits,
    rest_mask,
    segment_from_run,
    smoothed,
    track_from_poses,
)

PENETRATION_WEIGHT = 1.0
"""Hough score lost per frame whose lowest point lies below a candidate plane."""

REFINE_BANDS = (4.0, 2.0, 1.0, 1.0)
"""Inlier bands of the least-squares refinement, in multiples of the plane residual."""

COARSE_DEG = 16.0
FINEST_DEG = 0.1
BEAM = 4
"""The accumulator's first normals are this far apart, its last at least the finest; each
level refines its best few."""

REST_VOTE_WEIGHT = 3.0
"""A frame at rest counts this many votes, a moving one one: a support holds the object."""

MAX_REFUSED = 2
"""Hough peaks refused as supports beyond which the search gives up."""

UP_TIE_BREAK = 0.5
"""Votes worth the reference frame's +z as a normal: between equally held planes (a box that
never moves rests on any of its faces) the one facing up wins; robots stand upright, so +z is
the reference frame's up, and a support plane's slope is measured from it."""

VOTING_FRAMES = 200
"""The accumulator takes at most this many frames, evenly spaced; the refinement takes all."""

NOISE_FLOOR_M = 1e-4
NOISE_FLOOR_RAD = 1e-3
"""Least noise assumed in the plane fit's weights (position, orientation): exact poses."""


@dataclass(frozen=True)
class HoughSettings:
    """The accumulator's resolution and the evidence a support plane needs."""

    normal_resolution_deg: float = setting(
        2.0, "deg", "finest spacing of the accumulator's normals", above=0
    )
    offset_resolution_m: float = setting(
        0.005, "m", "width of the accumulator's offset bins", above=0
    )
    min_plane_frames: int = setting(20, "frames", "votes a support plane needs", low=1)
    max_planes: int = setting(3, "", "most support planes looked for", low=1)
    max_slope_deg: float = setting(
        30.0,
        "deg",
        "steepest support: a box slides off a plane sloping beyond its friction angle "
        "(30 deg is a friction coefficient of 0.58)",
        low=0,
        high=90,
    )


def sphere_normals(resolution_deg: float) -> np.ndarray:
    """Unit vectors (K, 3) about `resolution_deg` apart over the whole sphere (Fibonacci)."""
    count = max(8, int(4 * np.pi / np.radians(resolution_deg) ** 2))
    k = np.arange(count) + 0.5
    z = 1 - 2 * k / count
    azimuth = np.pi * (1 + 5**0.5) * k
    r = np.sqrt(1 - z**2)
    return np.column_stack([r * np.cos(azimuth), r * np.sin(azimuth), z])


def local_normals(matrices: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Normals (K, 3) in the object frame of each rotation (N, 3, 3): R^T n as (N, 3, K)."""
    transposed = np.swapaxes(matrices, 1, 2).reshape(-1, 3)
    return (transposed @ normals.T).reshape(len(matrices), 3, len(normals))


def lowest_offsets(
    track: Track, half_size_m: np.ndarray, normals: np.ndarray, local: np.ndarray | None = None
) -> np.ndarray:
    """n.x (m) of the box's lowest point along each normal, per frame and normal (N, K): the
    centre's less |R^T n| . half_size. `local` is |R^T n| where already known."""
    if local is None:
        local = np.abs(local_normals(track.matrices, normals))
    return track.positions_m @ normals.T - np.einsum("fbk,b->fk", local, half_size_m)


def plane_heights(track: Track, half_size_m: np.ndarray, plane: np.ndarray) -> np.ndarray:
    """Signed height (m) of the box's lowest point above `plane`, per frame."""
    return lowest_offsets(track, half_size_m, plane[None, :3])[:, 0] - plane[3]


def find_support_planes(
    track: Track, raw: Track, rest: np.ndarray, motion: MotionSettings, hough: HoughSettings
) -> list[np.ndarray]:
    """The planes the object rests and slides on, strongest first.

    Sequential Hough transform over the lowest points of the smoothed `track` (rest frames
    vote `REST_VOTE_WEIGHT` times): the accumulator's best plane is refined by least squares.
    It is a support when the box rests on it, lying on a face, in at least `min_run_frames`
    frames no stronger support explains; then its inliers leave the vote. Otherwise its normals
    leave the accumulator (a plane through a lift and two rests, say, is no support).
    """
    stride = max(1, -(-len(track.frames) // VOTING_FRAMES))
    voters = np.zeros(len(track.frames), dtype=bool)
    voters[::stride] = True
    remaining = np.ones(len(track.frames), dtype=bool)
    planes: list[np.ndarray] = []
    refused: list[np.ndarray] = []
    while len(planes) < hough.max_planes and len(refused) <= MAX_REFUSED:
        voting = np.flatnonzero(remaining & voters)
        unexplained_rests = np.sum(remaining & rest) < motion.min_run_frames
        if unexplained_rests or remaining.sum() < hough.min_plane_frames:
            break
        weights = np.where(rest[voting], REST_VOTE_WEIGHT, 1.0)
        peak = hough_peak(track.subset(voting), weights * stride, motion, hough, refused)
        if peak is None:
            break
        plane, inliers = refine_plane(track, raw, motion, peak, remaining)
        if within_slope(plane[:3], hough.max_slope_deg) and _rests_on(
            raw, plane, inliers & rest, motion
        ):
            planes.append(plane)
            remaining &= ~inliers
        else:
            refused.append(peak[:3])
    return planes


def within_slope(normals: np.ndarray, slope_deg: float) -> np.ndarray:
    """Which unit normals [..., 3] lie within `slope_deg` of the reference frame's +z (up)."""
    return normals[..., 2] >= np.cos(np.radians(slope_deg)) - 1e-9


def _rests_on(track: Track, plane: np.ndarray, resting: np.ndarray, motion: MotionSettings) -> bool:
    """Whether the box rests on `plane` in enough of the `resting` frames, on a face: one of
    its axes along the normal within the tilt tolerance."""
    cosines = np.abs(local_normals(track.matrices[resting], plane[None, :3])[..., 0]).max(axis=1)
    lying = np.degrees(np.arccos(np.clip(cosines, -1.0, 1.0))) <= motion.tilt_tolerance_deg
    return int(lying.sum()) >= motion.min_run_frames


def hough_peak(
    voters: Track,
    weights: np.ndarray,
    motion: MotionSettings,
    hough: HoughSettings,
    refused: list[np.ndarray],
) -> np.ndarray | None:
    """The accumulator's strongest plane [n, d], coarse to fine; None when no plane has
    `min_plane_frames` votes.

    A frame votes for a normal only when the box lies with a face on such a plane (an axis
    within the tilt tolerance, plus half the spacing, of the normal), with its weight. Only
    normals within `max_slope_deg` of +z are candidates: a steeper plane holds no box (a wall
    that a turned box's faces happen to touch at two rests, say).

    The normals start `COARSE_DEG` apart over the sphere (none that near a `refused` normal);
    each level keeps its `BEAM` best normals and halves the spacing around them, down to
    `normal_resolution_deg` or finer: a normal off by half the spacing spreads a plane's
    offsets by the points' reach times its tangent, and each level's offset bins are that wide
    (at least `offset_resolution_m`), so the last level is as sharp as its bins.
    """
    half_size_m, tilt_tolerance_deg = motion.half_size_m, motion.tilt_tolerance_deg
    reach_m = np.linalg.norm(voters.positions_m - voters.positions_m.mean(axis=0), axis=1).max()
    sharp_deg = np.degrees(2 * np.arctan(hough.offset_resolution_m / max(reach_m, 1e-9)))
    finest_deg = max(min(hough.normal_resolution_deg, sharp_deg), FINEST_DEG)
    spacing_deg = COARSE_DEG
    normals = sphere_normals(spacing_deg)
    normals = normals[within_slope(normals, hough.max_slope_deg + spacing_deg)]
    if refused:
        nearest = (normals @ np.array(refused).T).max(axis=1)
        normals = normals[nearest < np.cos(np.radians(spacing_deg))]
    while True:
        bin_m = max(hough.offset_resolution_m, reach_m * np.tan(np.radians(spacing_deg) / 2))
        local = np.abs(local_normals(voters.matrices, normals))
        offsets = lowest_offsets(voters, half_size_m, normals, local)
        lying = local.max(axis=1) >= np.cos(np.radians(tilt_tolerance_deg + spacing_deg / 2))
        scores, offsets = _scores(offsets, lying * weights[:, None], bin_m)
        scores += UP_TIE_BREAK * normals[:, 2]
        best = np.argsort(scores)[::-1][:BEAM]
        if spacing_deg <= finest_deg:
            k = best[0]
            return np.r_[normals[k], offsets[k]] if scores[k] >= hough.min_plane_frames else None
        spacing_deg /= 2
        normals = cap_normals(normals[best], 2 * spacing_deg, spacing_deg)
        normals = normals[within_slope(normals, hough.max_slope_deg)]
        if len(normals) == 0:
            return None


def cap_normals(centres: np.ndarray, radius_deg: float, step_deg: float) -> np.ndarray:
    """Unit vectors on a square grid of `step_deg` within `radius_deg` of each of `centres`
    (B, 3): (B * G, 3)."""
    helpers = np.where(np.abs(centres[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    u = _cross(centres, helpers)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    v = _cross(centres, u)
    steps = np.tan(np.radians(np.arange(-radius_deg, radius_deg + step_deg / 2, step_deg)))
    a, b = (grid.ravel() for grid in np.meshgrid(steps, steps))
    keep = a**2 + b**2 <= np.tan(np.radians(radius_deg)) ** 2 + 1e-12
    a, b = a[keep, None, None], b[keep, None, None]
    normals = (centres + a * u + b * v).reshape(-1, 3)
    return normals / np.linalg.norm(normals, axis=1, keepdims=True)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross products of (B, 3) arrays (np.cross costs more for few rows)."""
    return a[:, [1, 2, 0]] * b[:, [2, 0, 1]] - a[:, [2, 0, 1]] * b[:, [1, 2, 0]]


def _scores(
    offsets: np.ndarray, weights: np.ndarray, bin_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """Per normal, the accumulator's best score and its offset (m), for offsets (N, K) of
    frames voting with weights (N, K).

    A cell's votes are those of two neighbouring offset bins; frames more than a bin below
    the pair count against it, so the plane under the object wins over the one above it.
    """
    low = offsets.min(axis=0)
    bins = ((offsets - low) / bin_m).astype(int)
    width = int(bins.max()) + 3
    cells = bins + np.arange(offsets.shape[1]) * width
    votes = np.bincount(cells.ravel(), weights.ravel(), minlength=width * offsets.shape[1]).reshape(
        -1, width
    )
    pairs = votes[:, :-1] + votes[:, 1:]
    below = np.zeros_like(pairs)
    below[:, 2:] = np.cumsum(votes, axis=1)[:, : width - 3]
    score = pairs - PENETRATION_WEIGHT * below
    best = np.argmax(score, axis=1)
    rows = np.arange(len(score))
    return score[rows, best], low + (best + 1) * bin_m


def refine_plane(
    track: Track, raw: Track, motion: MotionSettings, plane: np.ndarray, candidates: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares fit of the lowest points near `plane`, in narrowing bands: plane, inliers.

    The smoothed `track` chooses the inliers; the fit takes their `raw` poses, which smoothing
    has not drawn towards neighbouring motion.
    """
    inliers = np.zeros_like(candidates)
    for band in REFINE_BANDS:
        heights = plane_heights(track, motion.half_size_m, plane)
        near = candidates & (np.abs(heights) < band * motion.plane_residual_m)
        if near.sum() < 3:
            break
        inliers = near
        plane = _fit(raw, motion.half_size_m, plane, inliers)
    return plane, inliers


def _fit(
    track: Track, half_size_m: np.ndarray, plane: np.ndarray, inliers: np.ndarray
) -> np.ndarray:
    """One weighted least-squares step over the inlier frames.

    Two kinds of evidence fix the normal: the lowest points lie in the plane (each off it by
    about the position noise), and a box lying on a face has that face's axis along the
    normal (off it by about the orientation noise). The normal minimises both misfits, each
    over its noise squared: the smallest eigenvector of C / s_p^2 - A / s_r^2, with C the
    points' scatter and A the sum of the face axes' outer products. Orientation alone settles
    a straight-line slide, which lies on many planes.
    """
    normal = plane[:3]
    positions, matrices = track.positions_m[inliers], track.matrices[inliers]
    cosines = local_normals(matrices, normal[None])[..., 0]
    points = positions - np.outer(np.abs(cosines) @ half_size_m, normal)
    centred = points - points.mean(axis=0)
    faces = matrices[np.arange(len(matrices)), :, np.argmax(np.abs(cosines), axis=1)]
    sigma_m = max(track.noise_m, NOISE_FLOOR_M)
    sigma_rad = max(np.radians(track.noise_deg), NOISE_FLOOR_RAD)
    misfit = centred.T @ centred / sigma_m**2 - faces.T @ faces / sigma_rad**2
    fitted = np.linalg.eigh(misfit)[1][:, 0]
    fitted = fitted if fitted @ normal > 0 else -fitted
    drops = np.abs(local_normals(matrices, fitted[None])[..., 0]) @ half_size_m
    return np.r_[fitted, np.mean(positions @ fitted - drops)]


def slide_residual(
    track: Track, motion: MotionSettings, plane: np.ndarray, first: int, last: int
) -> float | None:
    """RMS height (m) of frames `first`..`last` above `plane` when they slide on it, else None.

    Sliding: the lowest points lie on the plane (RMS and largest height within bounds), the
    box keeps its tilt to the plane (it only turns about the normal) and it moves in the plane
    (its travel along it exceeds twice its travel off it, or it turns).
    """
    span = slice(first, last + 1)
    positions, matrices = track.positions_m[span], track.matrices[span]
    local = local_normals(matrices, plane[None, :3])[..., 0]
    heights = positions @ plane[:3] - np.abs(local) @ motion.half_size_m - plane[3]
    residual = float(np.sqrt(np.mean(heights**2)))
    if residual > motion.plane_residual_m or np.abs(heights).max() > 2 * motion.plane_residual_m:
        return None
    mean = local.mean(axis=0) / np.linalg.norm(local.mean(axis=0))
    tilt_deg = np.degrees(np.arccos(np.clip(local @ mean, -1.0, 1.0)))
    if tilt_deg.max() > motion.tilt_tolerance_deg:
        return None
    shift = positions - positions[0]
    along = np.linalg.norm(shift - np.outer(shift @ plane[:3], plane[:3]), axis=1).max()
    turn_deg = np.degrees(rotation_angles(matrices[0], matrices))
    moves = along > 2 * np.ptp(heights) or turn_deg.max() > motion.tilt_tolerance_deg
    return residual if moves else None


def rotation_angles(reference: np.ndarray, matrices: np.ndarray) -> np.ndarray:
    """Angles (rad) of the rotations taking `reference` (3, 3) to each of `matrices` (N, 3, 3)."""
    traces = np.einsum("ab,fab->f", reference, matrices)
    return np.arccos(np.clip((traces - 1) / 2, -1.0, 1.0))


def run_segment(
    track: Track,
    motion: MotionSettings,
    planes: list[np.ndarray],
    label: int,
    first: int,
    last: int,
) -> Segment:
    """The Segment of a run labelled REST, FREE, a plane index (tested against that plane) or
    MOVING (tested against every plane; the smallest residual wins)."""
    if label == REST:
        return segment_from_run(track, "rest", first, last)
    tried = range(len(planes)) if label == MOVING else [label] if label >= 0 else []
    found = [(slide_residual(track, motion, planes[k], first, last), k) for k in tried]
    found = [(residual, k) for residual, k in found if residual is not None]
    if not found:
        return segment_from_run(track, "unconstrained", first, last)
    residual, k = min(found)
    return segment_from_run(track, "constrained", first, last, planes[k], residual)


HOUGH_PARAMETERS = parameters_of(HoughSettings)


def hough_settings(values: Mapping[str, ParameterValue]) -> HoughSettings:
    """HoughSettings from resolved parameter values (names as in HOUGH_PARAMETERS)."""
    return settings_from(HoughSettings, values)


class SupportSegmenter:
    """What both segmenters share: settings, the cleaned track, its rests and support planes."""

    def __init__(self, **values: ParameterValue) -> None:
        self.settings = motion_settings(values)
        self.hough = hough_settings(values)

    def prepare(
        self, poses: PosePath, box_size_m: Sequence[float], progress: Progress
    ) -> tuple[MotionSettings, Track, np.ndarray, list[np.ndarray]]:
        """The settings for this box (extents in m; zeros follow the centre path), the smoothed
        track, its rest mask and the support planes found on it."""
        motion = replace(self.settings, half_size_m=np.asarray(box_size_m, dtype=float) / 2)
        raw = track_from_poses(poses)
        limits = rest_limits(raw, motion)
        track = smoothed(raw, limits.smoothing_frames, limits.rotation_smoothing_frames)
        progress("segment", 1, 3)
        rest = rest_mask(track, limits)
        planes = find_support_planes(track, raw, rest, motion, self.hough)
        progress("segment", 2, 3)
        return motion, track, rest, planes


def segmentation_of(segments: list[Segment], planes: list[np.ndarray]) -> Segmentation:
    """The Segmentation with planes in the data model's form [n, d], n.x + d = 0 (this module
    works with n.x = d)."""

    def hessian(plane: np.ndarray | None) -> np.ndarray | None:
        return None if plane is None else np.r_[plane[:3], -plane[3]]

    converted = [Segment(s.kind, s.start, s.end, hessian(s.plane), s.residual_m) for s in segments]
    return Segmentation(converted, np.reshape([hessian(p) for p in planes], (-1, 4)))
