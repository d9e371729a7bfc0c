"""Rigid transforms and sampled paths: the Kabsch fit between point sets, 4x4 homogeneous
matrices and poses, and the minimum-jerk bridge across the gaps of a sampled path."""

from __future__ import annotations

from collections.abc import Callable
from itertools import pairwise

import numpy as np
from scipy.spatial.transform import Rotation

END_FIT_FRAMES = 4
"""A gap end's velocity is the slope of a line fitted to this many known frames nearest to it
on its side, no farther from it than the gap is long."""

MONOTONE_RATIO = 2.0
"""An end's velocity times the gap's length is at most this many times the change across the
gap, in the same direction: the bridge then never overshoots."""


def transform_from_rotation_translation(
    rotation: np.ndarray, translation: np.ndarray
) -> np.ndarray:
    """The 4x4 homogeneous matrix of a 3x3 rotation and a translation."""
    transform = np.eye(4)
    transform[:3, :3] = rotation
    transform[:3, 3] = translation
    return transform


def matrix_from_pose(positions_m: np.ndarray, quaternions_xyzw: np.ndarray) -> np.ndarray:
    """4x4 homogeneous matrices [..., 4, 4] of positions [..., 3] and quaternions [..., 4]
    (x, y, z, w); NaN in, NaN out."""
    positions_m = np.asarray(positions_m, float)
    quaternions_xyzw = np.asarray(quaternions_xyzw, float)
    batch = positions_m.shape[:-1]
    matrices = np.zeros((*batch, 4, 4))
    matrices[..., 3, 3] = 1.0
    flat = quaternions_xyzw.reshape(-1, 4)
    known = np.all(np.isfinite(flat), axis=1)
    rotations = np.full((len(flat), 3, 3), np.nan)
    if known.any():
        rotations[known] = Rotation.from_quat(flat[known]).as_matrix()
    matrices[..., :3, :3] = rotations.reshape(*batch, 3, 3)
    matrices[..., :3, 3] = positions_m
    return matrices


def pose_from_matrix(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions [..., 3] and quaternions [..., 4] (x, y, z, w) of 4x4 matrices [..., 4, 4]."""
    T = np.asarray(T, float)
    quaternions = Rotation.from_matrix(T[..., :3, :3].reshape(-1, 3, 3)).as_quat()
    return T[..., :3, 3].copy(), quaternions.reshape(*T.shape[:-2], 4)


def transform_points(transform: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a 4x4 transform to points [..., 3]."""
    return points @ transform[:3, :3].T + transform[:3, 3]


def kabsch(
    source: np.ndarray, target: np.ndarray, weights: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Rotation R and translation t minimising sum w |R source + t - target|^2.

    Batched: source and target [..., N, 3], weights [..., N] (0 leaves a point out).
    Needs 3 or more non-collinear points with weight in every batch element.
    """
    weights = np.ones(source.shape[:-1]) if weights is None else weights
    total = weights.sum(axis=-1, keepdims=True)[..., None]
    source_centre = (weights[..., None] * source).sum(axis=-2, keepdims=True) / total
    target_centre = (weights[..., None] * target).sum(axis=-2, keepdims=True) / total
    covariance = np.einsum(
        "...n,...ni,...nj->...ij", weights, source - source_centre, target - target_centre
    )
    u, _, vt = np.linalg.svd(covariance)
    sign = np.sign(np.linalg.det(np.swapaxes(vt, -1, -2) @ np.swapaxes(u, -1, -2)))
    correction = np.ones(u.shape[:-1])
    correction[..., -1] = sign
    rotation = np.swapaxes(vt, -1, -2) @ (correction[..., None] * np.swapaxes(u, -1, -2))
    translation = target_centre[..., 0, :] - np.einsum(
        "...ij,...j->...i", rotation, source_centre[..., 0, :]
    )
    return rotation, translation


def rotation_angle_deg(rotation_a: np.ndarray, rotation_b: np.ndarray) -> np.ndarray:
    """Angle (degrees) of the rotation taking `rotation_a` to `rotation_b` (3x3, batched)."""
    relative = np.swapaxes(rotation_a, -1, -2) @ rotation_b
    return np.degrees(Rotation.from_matrix(relative.reshape(-1, 3, 3)).magnitude()).reshape(
        relative.shape[:-2]
    )


def tilt_deg(rotation_a: np.ndarray, rotation_b: np.ndarray) -> float:
    """Angle (degrees) between the vertical as seen in two orientations' frames (3x3, object
    to world): 0 when both rest on the same face, whatever their turn about the vertical."""
    return float(np.degrees(np.arccos(np.clip(rotation_a[2] @ rotation_b[2], -1.0, 1.0))))


def bridged_values(values: np.ndarray, known: np.ndarray) -> np.ndarray:
    """Values [F, D] of every frame from the `known` frames (at least one): each gap between
    known frames bridged by the minimum-jerk path between the values and velocities at its
    ends, the frames before the first and after the last known one holding its value."""
    return _bridged(values, known, _bridge)


def bridged_rotations(quaternions_xyzw: np.ndarray, known: np.ndarray) -> np.ndarray:
    """Quaternions [F, 4] of every frame from the `known` frames (at least one), bridged as
    `bridged_values` bridges values: each gap's rotation vectors relative to its first end."""
    return _bridged(quaternions_xyzw, known, _turns)


def _bridged(
    values: np.ndarray, known: np.ndarray, bridge: Callable[..., np.ndarray]
) -> np.ndarray:
    """Every frame's value: the nearest known one, each gap filled by `bridge`."""
    frames = np.flatnonzero(known)
    filled = values[_nearest(frames, len(known))]
    for before, after in pairwise(frames):
        if after - before > 1:
            filled[before + 1 : after] = bridge(values, frames, before, after)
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
