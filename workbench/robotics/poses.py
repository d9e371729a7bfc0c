"""Object and tool poses as 4x4 transforms: averaged, interpolated, thinned, laid flat."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from workbench.geometry import transform_from_rotation_translation


def mean_transform(transforms: np.ndarray) -> np.ndarray:
    """The mean pose of a run of poses [K, 4, 4] (median position, mean rotation)."""
    rotation = Rotation.from_matrix(transforms[:, :3, :3]).mean().as_matrix()
    return transform_from_rotation_translation(rotation, np.median(transforms[:, :3, 3], axis=0))


def interpolate(start: np.ndarray, end: np.ndarray, step_m: float, step_deg: float) -> np.ndarray:
    """Poses [K, 4, 4] from `start` to `end` (both included), at most `step_m` and `step_deg`
    apart."""
    distance = np.linalg.norm(end[:3, 3] - start[:3, 3])
    rotations = Rotation.from_matrix(np.stack([start[:3, :3], end[:3, :3]]))
    angle = np.degrees((rotations[0].inv() * rotations[1]).magnitude())
    count = max(int(np.ceil(max(distance / step_m, angle / step_deg))), 1) + 1
    fractions = np.linspace(0.0, 1.0, count)
    result = np.tile(np.eye(4), (count, 1, 1))
    result[:, :3, :3] = Slerp([0.0, 1.0], rotations)(fractions).as_matrix()
    result[:, :3, 3] = start[:3, 3] + fractions[:, None] * (end[:3, 3] - start[:3, 3])
    return result


def thinned(transforms: np.ndarray, step_m: float, step_deg: float) -> np.ndarray:
    """Indices of poses kept so that consecutive kept poses are about `step_m` or `step_deg`
    apart; the first and last are always kept."""
    kept = [0]
    for index in range(1, len(transforms)):
        last = transforms[kept[-1]]
        moved = np.linalg.norm(transforms[index, :3, 3] - last[:3, 3])
        relative = last[:3, :3].T @ transforms[index, :3, :3]
        turned = np.degrees(Rotation.from_matrix(relative).magnitude())
        if moved >= step_m or turned >= step_deg:
            kept.append(index)
    if kept[-1] != len(transforms) - 1:
        kept.append(len(transforms) - 1)
    return np.array(kept)


def resting_on(
    T_ref_from_object: np.ndarray, size_m: np.ndarray, plane: np.ndarray, lift_m: float
) -> np.ndarray:
    """The pose nearest `T_ref_from_object` in which the box rests on the plane: the face
    pointing most downwards turned flat onto it, the box `lift_m` above it."""
    up = plane[:3]
    rotation = T_ref_from_object[:3, :3]
    down_in_object = rotation.T @ -up
    axis = int(np.argmax(np.abs(down_in_object)))
    face = np.zeros(3)
    face[axis] = np.sign(down_in_object[axis])
    turn, _ = Rotation.align_vectors([-up], [rotation @ face])
    flat = turn.as_matrix() @ rotation
    position = T_ref_from_object[:3, 3]
    height = position @ up + plane[3]
    position = position + up * (size_m[axis] / 2 + lift_m - height)
    return transform_from_rotation_translation(flat, position)
