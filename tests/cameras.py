"""Synthetic pinhole cameras for tests: true projection matrices looking at a work area."""

from __future__ import annotations

import numpy as np

WORK_CENTRE_M = np.array([0.45, 0.0, 0.15])
EYES_M = (np.array([1.3, -0.9, 0.9]), np.array([1.1, 1.0, 0.8]), np.array([0.0, -1.2, 1.1]))


def projection_matrix(
    eye: np.ndarray,
    target: np.ndarray = WORK_CENTRE_M,
    focal_px: float = 520.0,
    size_px: tuple[int, int] = (640, 416),
) -> np.ndarray:
    """The 3x4 matrix of a camera at `eye` looking at `target`, z up, pixel centres integer."""
    forward = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    rotation = np.stack([right, down, forward])
    intrinsics = np.array(
        [[focal_px, 0, (size_px[0] - 1) / 2], [0, focal_px, (size_px[1] - 1) / 2], [0, 0, 1]]
    )
    return intrinsics @ np.c_[rotation, -rotation @ eye]


def grid_points(n: int = 3, half_extent_m: float = 0.15) -> np.ndarray:
    """An n x n x n grid around the work centre."""
    axis = np.linspace(-half_extent_m, half_extent_m, n)
    return np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), -1).reshape(-1, 3) + WORK_CENTRE_M
