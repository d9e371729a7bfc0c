"""Calibrating cameras from views of a ChArUco board, and grading them by its geometry.

A *view* is one pose of the board, seen by one or more cameras: a mapping camera name ->
corner pixels [corners, 2] (NaN where not found). `calibrate_board`:

1. per camera, intrinsics and Brown-Conrady distortion (k1, k2, p1, p2, k3) by OpenCV's
   `calibrateCamera` on the views that camera sees;
2. each camera's pose relative to the first (the reference) from the board poses of the
   views both see (rotations averaged, translations by median);
3. a joint least-squares refinement (scipy) of every camera's intrinsics and distortion,
   every other camera's pose and every view's board pose, on all corners' reprojection
   residuals. The reference camera sits at the origin; the board's known square size fixes
   the metric scale.

`corner_distance_errors` grades triangulated corners by the board's
known corner-to-corner distances.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property

import cv2
import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from workbench.geometry import transform_from_rotation_translation
from workbench.vision.charuco import Board
from workbench.vision.dlt import CalibrationInputError
from workbench.vision.lens import LensCamera

MIN_CORNERS = 6  # corners a camera must see in a view for the view to count
MIN_VIEWS = 5  # views a camera must see to be calibrated
INTRINSICS = 9  # fx, fy, cx, cy, k1, k2, p1, p2, k3
POSE = 6  # rotation vector, translation (m)
JACOBIAN_STEP = 1e-7  # forward-difference step, relative to the parameter (at least 1)

View = Mapping[str, np.ndarray]


@dataclass
class BoardCalibration:
    """Cameras calibrated on a board (the first camera at the origin), each camera's
    reprojection RMS (px) over its corners after the joint refinement, and how many views
    each camera saw and how many views two or more cameras saw."""

    cameras: dict[str, LensCamera]
    rms_px: dict[str, float]
    views_per_camera: dict[str, int]
    shared_views: int


def _seen(pixels_px: np.ndarray) -> np.ndarray:
    return np.all(np.isfinite(pixels_px), axis=-1)


def _counts(pixels_px: np.ndarray) -> int:
    return int(_seen(pixels_px).sum())


def sees_board(view: View, camera: str) -> bool:
    """Whether `camera` sees MIN_CORNERS or more corners in a view."""
    return camera in view and _counts(view[camera]) >= MIN_CORNERS


def usable_views(views: Sequence[View], camera: str) -> list[int]:
    """Indices of the views in which `camera` sees MIN_CORNERS or more corners."""
    return [index for index, view in enumerate(views) if sees_board(view, camera)]


def _pose_matrix(rvec: np.ndarray, tvec: np.ndarray) -> np.ndarray:
    rotation = Rotation.from_rotvec(np.ravel(rvec)).as_matrix()
    return transform_from_rotation_translation(rotation, np.ravel(tvec))


def _pose_vector(pose: np.ndarray) -> np.ndarray:
    return np.concatenate([Rotation.from_matrix(pose[:3, :3]).as_rotvec(), pose[:3, 3]])


def intrinsics_from_views(
    board: Board, views: Sequence[View], camera: str, size_px: tuple[int, int]
) -> tuple[LensCamera, dict[int, np.ndarray]]:
    """A camera's K and distortion by `cv2.calibrateCamera` on the views it sees, and the
    board pose T_camera_from_board [4, 4] of each of those views, by view index."""
    used = usable_views(views, camera)
    if len(used) < MIN_VIEWS:
        raise CalibrationInputError(
            f"camera {camera}: the board is seen with {MIN_CORNERS} or more corners in "
            f"{len(used)} views; {MIN_VIEWS} or more are needed to calibrate it"
        )
    corners = board.corners_m
    objects, images = [], []
    for index in used:
        seen = _seen(views[index][camera])
        objects.append(corners[seen].astype(np.float32).reshape(-1, 1, 3))
        images.append(views[index][camera][seen].astype(np.float32).reshape(-1, 1, 2))
    _, matrix, distortions, rvecs, tvecs = cv2.calibrateCamera(
        objects, images, tuple(size_px), None, None
    )
    poses = {
        index: _pose_matrix(rvec, tvec)
        for index, rvec, tvec in zip(used, rvecs, tvecs, strict=True)
    }
    return LensCamera(matrix, distortions.ravel()[:5], tuple(size_px)), poses


def relative_pose(
    poses_ref: Mapping[int, np.ndarray], poses_cam: Mapping[int, np.ndarray], camera: str
) -> np.ndarray:
    """T_camera_from_reference [4, 4] from the board poses of the views both cameras see."""
    shared = sorted(set(poses_ref) & set(poses_cam))
    if not shared:
        raise CalibrationInputError(
            f"camera {camera} sees the board in no view the reference camera also sees; "
            "the cameras' relative pose needs views of the board seen by both"
        )
    relatives = [poses_cam[index] @ np.linalg.inv(poses_ref[index]) for index in shared]
    pose = np.eye(4)
    pose[:3, :3] = Rotation.from_matrix([r[:3, :3] for r in relatives]).mean().as_matrix()
    pose[:3, 3] = np.median([r[:3, 3] for r in relatives], axis=0)
    return pose


def distorted_pixels(intrinsics: np.ndarray, points_cam: np.ndarray) -> np.ndarray:
    """Pixels [N, 2] of camera-frame points [N, 3] through (fx, fy, cx, cy, k1, k2, p1, p2,
    k3): OpenCV's Brown-Conrady model."""
    fx, fy, cx, cy, k1, k2, p1, p2, k3 = intrinsics
    x = points_cam[:, 0] / points_cam[:, 2]
    y = points_cam[:, 1] / points_cam[:, 2]
    r2 = x * x + y * y
    radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    return np.column_stack([fx * xd + cx, fy * yd + cy])


@dataclass
class _Problem:
    """The joint refinement's observations, per camera: view index, corner id, pixel."""

    board: Board
    cameras: list[str]
    view_count: int
    observations: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]

    def slices(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        count = len(self.cameras)
        intrinsics = x[: count * INTRINSICS].reshape(count, INTRINSICS)
        extrinsics = x[count * INTRINSICS : count * INTRINSICS + (count - 1) * POSE]
        poses = x[count * INTRINSICS + (count - 1) * POSE :]
        return intrinsics, extrinsics.reshape(-1, POSE), poses.reshape(-1, POSE)

    def camera_residuals(self, x: np.ndarray, index: int) -> np.ndarray:
        intrinsics, extrinsics, poses = self.slices(x)
        views, ids, pixels = self.observations[self.cameras[index]]
        rotations = Rotation.from_rotvec(poses[views, :3])
        points = rotations.apply(self.board.corners_m[ids]) + poses[views, 3:]
        if index:
            extrinsic = extrinsics[index - 1]
            points = Rotation.from_rotvec(extrinsic[:3]).apply(points) + extrinsic[3:]
        return distorted_pixels(intrinsics[index], points) - pixels

    def residuals(self, x: np.ndarray) -> np.ndarray:
        parts = [self.camera_residuals(x, index).ravel() for index in range(len(self.cameras))]
        return np.concatenate(parts)

    @cached_property
    def size(self) -> int:
        """The number of parameters."""
        count = len(self.cameras)
        return count * INTRINSICS + (count - 1) * POSE + self.view_count * POSE

    @cached_property
    def pattern(self) -> np.ndarray:
        """Which parameters each residual depends on: [residuals, parameters] bool."""
        count, size = len(self.cameras), self.size
        blocks = []
        for index, camera in enumerate(self.cameras):
            views = self.observations[camera][0]
            block = np.zeros((len(views), size), bool)
            block[:, index * INTRINSICS : (index + 1) * INTRINSICS] = True
            if index:
                first = count * INTRINSICS + (index - 1) * POSE
                block[:, first : first + POSE] = True
            pose_first = count * INTRINSICS + (count - 1) * POSE + views * POSE
            block[np.arange(len(views))[:, None], pose_first[:, None] + np.arange(POSE)] = True
            blocks.append(np.repeat(block, 2, axis=0))
        return np.concatenate(blocks)

    @cached_property
    def groups(self) -> list[np.ndarray]:
        """Parameters that share no residual, to be differenced together: the k-th
        intrinsic of every camera, the k-th pose component of every camera, of every view."""
        count, size = len(self.cameras), self.size
        extrinsics = count * INTRINSICS
        poses = extrinsics + (count - 1) * POSE
        groups = [np.arange(k, extrinsics, INTRINSICS) for k in range(INTRINSICS)]
        groups += [np.arange(extrinsics + k, poses, POSE) for k in range(POSE)]
        groups += [np.arange(poses + k, size, POSE) for k in range(POSE)]
        return [group for group in groups if len(group)]

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        """The residuals' Jacobian [residuals, parameters] by forward differences, the
        parameters of each group (`groups`) stepped at once."""
        base = self.residuals(x)
        pattern = self.pattern
        jacobian = np.zeros((len(base), len(x)))
        for group in self.groups:
            steps = JACOBIAN_STEP * np.maximum(1.0, np.abs(x[group]))
            shifted = x.copy()
            shifted[group] += steps
            change = self.residuals(shifted) - base
            for column, step in zip(group, steps, strict=True):
                rows = pattern[:, column]
                jacobian[rows, column] = change[rows] / step
        return jacobian


def _observations(views: Sequence[View], camera: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    used = usable_views(views, camera)
    view_of, ids, pixels = [], [], []
    for index in used:
        seen = np.flatnonzero(_seen(views[index][camera]))
        view_of.append(np.full(len(seen), index))
        ids.append(seen)
        pixels.append(views[index][camera][seen])
    return np.concatenate(view_of), np.concatenate(ids), np.concatenate(pixels)


def _intrinsic_vector(camera: LensCamera) -> np.ndarray:
    k = camera.matrix
    return np.concatenate([[k[0, 0], k[1, 1], k[0, 2], k[1, 2]], camera.distortions])


def _initial_board_poses(
    views: Sequence[View],
    poses: Mapping[str, Mapping[int, np.ndarray]],
    relatives: Mapping[str, np.ndarray],
) -> np.ndarray:
    """T_reference_from_board of every view, from the first camera that sees it."""
    vectors = []
    for index in range(len(views)):
        camera = next(name for name in relatives if index in poses[name])
        vectors.append(_pose_vector(np.linalg.inv(relatives[camera]) @ poses[camera][index]))
    return np.concatenate(vectors)


def calibrate_board(
    board: Board,
    views: Sequence[View],
    sizes_px: Mapping[str, tuple[int, int]],
    max_evaluations: int | None = None,
) -> BoardCalibration:
    """Cameras (intrinsics, distortion, poses; the first of `sizes_px` at the origin) from
    views of the board, refined jointly (see the module's docstring); `max_evaluations`
    bounds the refinement's residual evaluations (None: scipy's default)."""
    cameras = list(sizes_px)
    views = [{name: view[name] for name in cameras if sees_board(view, name)} for view in views]
    views = [view for view in views if view]
    initial = {name: intrinsics_from_views(board, views, name, sizes_px[name]) for name in cameras}
    poses = {name: initial[name][1] for name in cameras}
    relatives = {name: relative_pose(poses[cameras[0]], poses[name], name) for name in cameras}
    problem = _Problem(
        board, cameras, len(views), {name: _observations(views, name) for name in cameras}
    )
    start = np.concatenate(
        [_intrinsic_vector(initial[name][0]) for name in cameras]
        + [_pose_vector(relatives[name]) for name in cameras[1:]]
        + [_initial_board_poses(views, poses, relatives)]
    )
    fit = least_squares(
        problem.residuals,
        start,
        jac=problem.jacobian,
        method="lm",
        x_scale="jac",
        max_nfev=max_evaluations,
    )
    return _calibration_from_fit(problem, fit.x, sizes_px, views)


def _calibration_from_fit(
    problem: _Problem,
    x: np.ndarray,
    sizes_px: Mapping[str, tuple[int, int]],
    views: Sequence[View],
) -> BoardCalibration:
    intrinsics, extrinsics, _ = problem.slices(x)
    cameras, rms = {}, {}
    for index, name in enumerate(problem.cameras):
        fx, fy, cx, cy = intrinsics[index, :4]
        pose = (
            _pose_matrix(extrinsics[index - 1, :3], extrinsics[index - 1, 3:])
            if index
            else np.eye(4)
        )
        cameras[name] = LensCamera(
            np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1]]),
            intrinsics[index, 4:].copy(),
            tuple(sizes_px[name]),
            pose[:3, :3],
            pose[:3, 3],
        )
        residual = problem.camera_residuals(x, index)
        rms[name] = float(np.sqrt(np.mean(np.sum(residual**2, axis=1))))
    per_camera = {name: len(usable_views(views, name)) for name in problem.cameras}
    shared = sum(1 for view in views if len(view) >= 2)
    return BoardCalibration(cameras, rms, per_camera, shared)


def corner_distance_errors(board: Board, points_m: np.ndarray) -> np.ndarray:
    """Errors (m) of the distances between every pair of triangulated corners [corners, 3]
    of one view (NaN where not triangulated) against the board's known distances."""
    found = np.flatnonzero(np.all(np.isfinite(points_m), axis=1))
    first, second = np.triu_indices(len(found), k=1)
    a, b = found[first], found[second]
    known = np.linalg.norm(board.corners_m[a] - board.corners_m[b], axis=1)
    return np.linalg.norm(points_m[a] - points_m[b], axis=1) - known
