"""Rigid transforms: the Kabsch fit between point sets, and 4x4 homogeneous matrices."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def transform_from_rotation_translation(
    rotation: np.ndarray, translation: np.ndarray
) -> np.ndarray:
    """The 4x4 homogeneous matrix of a 3x3 rotation and a translation."""
    transform = np.eye(4)
    transform[:3, :3] = rotation
    transform[:3, 3] = translation
    return transform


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
