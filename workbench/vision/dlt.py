"""Direct linear transformation (DLT): calibrate cameras, project points, triangulate pixels.

A camera is 11 DLT coefficients L1..L11 mapping a 3D point (any length unit) to a pixel:
u = (L1 x + L2 y + L3 z + L4) / (L9 x + L10 y + L11 z + 1),
v = (L5 x + L6 y + L7 z + L8) / (L9 x + L10 y + L11 z + 1).
Pixels have their origin at the image's top-left corner, u to the right, v down, integer
coordinates at pixel centres. Every function here is vectorised over points (and frames).

Lens distortion: a camera may add Brown-Conrady distortion (k1, k2, p1, p2, k3, OpenCV's
model) to the DLT. The DLT's 3x3 part decomposes (RQ) into intrinsics K and a rotation R,
its last column gives the translation t (`intrinsics_from_dlt`); the distortion acts on the
normalised coordinates K^-1 (u, v, 1) of the *undistorted* pixel the 11 coefficients map a
point to. A measured pixel is undistorted (`undistorted_pixels`) before the linear
triangulation; a projection is distorted after the DLT (`pixels_from_points`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import cv2
import numpy as np
from scipy.optimize import least_squares

from workbench.errors import StageInputError
from workbench.io import write_text

MIN_POINTS = 6
COPLANARITY_LIMIT = 0.02  # smallest / largest spread of the points below this is "flat"
UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-10)
LENS_PRIOR_PX = 1.0  # the pull (px) towards zero of each distortion coefficient of 1


class CalibrationInputError(StageInputError):
    """The points given cannot determine a camera (too few, coplanar, not seen)."""


def matrix_from_dlt(dlt: np.ndarray) -> np.ndarray:
    """The 3x4 projection matrix of 11 DLT coefficients (last element 1)."""
    return np.append(np.asarray(dlt, float), 1.0).reshape(3, 4)


def dlt_from_matrix(matrix: np.ndarray) -> np.ndarray:
    """The 11 DLT coefficients of a 3x4 projection matrix (scaled so its last element is 1;
    a matrix whose last element is 0, the frame's origin in the camera's principal plane,
    has none)."""
    matrix = np.asarray(matrix, float)
    if abs(matrix[2, 3]) <= 1e-12 * np.abs(matrix).max():
        raise CalibrationInputError(
            "the frame's origin lies in a camera's principal plane (the plane through its "
            "centre parallel to the image), where a DLT cannot put it"
        )
    return (matrix / matrix[2, 3]).ravel()[:11]


def intrinsics_from_dlt(dlt: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """K [3, 3] (positive diagonal, K[2, 2] = 1), R [3, 3] (a rotation) and t [3] of a DLT,
    whose matrix is K [R | t] up to scale (x_cam = R x + t): the RQ decomposition of its
    3x3 part, row by row (Gram-Schmidt from the last row)."""
    matrix = matrix_from_dlt(dlt)
    matrix = matrix * np.sign(np.linalg.det(matrix[:, :3])) / np.linalg.norm(matrix[2, :3])
    m1, m2, r3 = matrix[:, :3]
    v0 = m2 @ r3
    fy = np.linalg.norm(m2 - v0 * r3)
    r2 = (m2 - v0 * r3) / fy
    u0, skew = m1 @ r3, m1 @ r2
    fx = np.linalg.norm(m1 - u0 * r3 - skew * r2)
    r1 = (m1 - u0 * r3 - skew * r2) / fx
    upper = np.array([[fx, skew, u0], [0.0, fy, v0], [0.0, 0.0, 1.0]])
    return upper, np.stack([r1, r2, r3]), np.linalg.solve(upper, matrix[:, 3])


def dlt_from_intrinsics(
    matrix: np.ndarray, rotation: np.ndarray, translation: np.ndarray
) -> np.ndarray:
    """The 11 DLT coefficients of the camera K [R | t] (inverse of `intrinsics_from_dlt`)."""
    return dlt_from_matrix(np.asarray(matrix, float) @ np.c_[rotation, translation])


def distort_normalised(rays: np.ndarray, distortion: np.ndarray) -> np.ndarray:
    """Brown-Conrady distortion (k1, k2, p1, p2, k3) of normalised coordinates [..., 2]."""
    k1, k2, p1, p2, k3 = np.asarray(distortion, float)
    x, y = rays[..., 0], rays[..., 1]
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    return np.stack(
        [
            x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x),
            y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y,
        ],
        axis=-1,
    )


def undistort_normalised(rays: np.ndarray, distortion: np.ndarray) -> np.ndarray:
    """Normalised coordinates [..., 2] whose distortion gives `rays` (`cv2.undistortPoints`,
    iterated to convergence: its default of 5 fixed iterations leaves errors of pixels towards
    the corners of a strongly distorted image). NaN stays NaN."""
    flat = np.asarray(rays, float).reshape(-1, 2)
    found = np.full_like(flat, np.nan)
    finite = np.all(np.isfinite(flat), axis=-1)
    if finite.any():
        found[finite] = cv2.undistortPoints(
            flat[finite].reshape(-1, 1, 2),
            np.eye(3),
            np.asarray(distortion, float),
            criteria=UNDISTORT_CRITERIA,
        ).reshape(-1, 2)
    return found.reshape(np.shape(rays))


def _through_lens(
    dlt: np.ndarray,
    distortion: np.ndarray,
    pixels: np.ndarray,
    mapping: Callable[[np.ndarray, np.ndarray], np.ndarray],
) -> np.ndarray:
    """Pixels [..., 2] taken to normalised coordinates by the DLT's K, mapped, and back."""
    (fx, skew, u0), (_, fy, v0), _ = intrinsics_from_dlt(dlt)[0]
    y = (pixels[..., 1] - v0) / fy
    rays = np.stack([(pixels[..., 0] - u0 - skew * y) / fx, y], axis=-1)
    mapped = mapping(rays, distortion)
    return np.stack(
        [fx * mapped[..., 0] + skew * mapped[..., 1] + u0, fy * mapped[..., 1] + v0], axis=-1
    )


def has_distortion(distortion: np.ndarray | None) -> bool:
    """Whether distortion coefficients (None: none) bend anything."""
    return distortion is not None and bool(np.any(np.asarray(distortion) != 0))


def distorted_pixels(dlt: np.ndarray, distortion: np.ndarray, pixels: np.ndarray) -> np.ndarray:
    """Where a lens with `distortion` puts the undistorted pixels [..., 2] of a DLT camera."""
    return _through_lens(dlt, distortion, np.asarray(pixels, float), distort_normalised)


def undistorted_pixels(
    dlt: np.ndarray, distortion: np.ndarray | None, pixels: np.ndarray
) -> np.ndarray:
    """The undistorted pixels [..., 2] (those the DLT maps points to) of measured ones."""
    pixels = np.asarray(pixels, float)
    if not has_distortion(distortion):
        return pixels
    return _through_lens(dlt, distortion, pixels, undistort_normalised)


def undistorted_all(
    dlts: np.ndarray, distortions: np.ndarray | None, pixels: np.ndarray
) -> np.ndarray:
    """Every camera's measured pixels [C, ..., 2] undistorted (distortions [C, 5] or None)."""
    if distortions is None:
        return np.asarray(pixels, float)
    return np.stack(
        [undistorted_pixels(*camera) for camera in zip(dlts, distortions, pixels, strict=True)]
    )


def pixels_from_points(
    dlt: np.ndarray, points: np.ndarray, distortion: np.ndarray | None = None
) -> np.ndarray:
    """Project points [..., 3] through one camera's DLT, then its distortion (if any), to
    pixels [..., 2]."""
    matrix = matrix_from_dlt(dlt)
    homogeneous = points @ matrix[:, :3].T + matrix[:, 3]
    pixels = homogeneous[..., :2] / homogeneous[..., 2:3]
    return distorted_pixels(dlt, distortion, pixels) if has_distortion(distortion) else pixels


def check_points(points: np.ndarray, what: str = "calibration points") -> None:
    """Refuse fewer than 6 finite points, or points (nearly) on one plane or line."""
    points = np.asarray(points, float)
    if points.ndim != 2 or points.shape[1] != 3:
        raise CalibrationInputError(
            f"{what}: expected an array of shape (N, 3), found {points.shape}"
        )
    if len(points) < MIN_POINTS:
        raise CalibrationInputError(
            f"{what}: expected at least {MIN_POINTS} points, found {len(points)}"
        )
    if not np.all(np.isfinite(points)):
        raise CalibrationInputError(f"{what}: expected finite coordinates, found NaN or inf")
    spread = np.linalg.svd(points - points.mean(axis=0), compute_uv=False)
    if spread[0] == 0 or spread[2] / spread[0] < COPLANARITY_LIMIT:
        raise CalibrationInputError(
            f"{what}: the points are (nearly) coplanar (thickness/extent "
            f"{spread[2] / max(spread[0], 1e-300):.3g}, need >= {COPLANARITY_LIMIT}); a DLT "
            "camera needs points spread in all three directions"
        )


def _normaliser(values: np.ndarray) -> np.ndarray:
    """Hartley's similarity: centroid to the origin, mean distance sqrt(dimension)."""
    dimension = values.shape[1]
    centre = values.mean(axis=0)
    scale = np.sqrt(dimension) / np.mean(np.linalg.norm(values - centre, axis=1))
    transform = np.eye(dimension + 1)
    transform[:dimension, :dimension] *= scale
    transform[:dimension, dimension] = -scale * centre
    return transform


def _normalised_system(
    points: np.ndarray, pixels: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The DLT equations A p = 0 in Hartley-normalised coordinates, and the two normalisers."""
    point_norm, pixel_norm = _normaliser(points), _normaliser(pixels)
    x = np.c_[points, np.ones(len(points))] @ point_norm.T
    uv = np.c_[pixels, np.ones(len(pixels))] @ pixel_norm.T
    zeros = np.zeros_like(x)
    rows_u = np.hstack([x, zeros, -uv[:, :1] * x])
    rows_v = np.hstack([zeros, x, -uv[:, 1:2] * x])
    return np.vstack([rows_u, rows_v]), point_norm, pixel_norm


def _linear_matrix(points: np.ndarray, pixels: np.ndarray) -> np.ndarray:
    """Homogeneous least-squares solution (3x4) of the DLT equations, Hartley-normalised."""
    system, point_norm, pixel_norm = _normalised_system(points, pixels)
    _, _, vt = np.linalg.svd(system)
    return np.linalg.inv(pixel_norm) @ vt[-1].reshape(3, 4) @ point_norm


def dlt_condition_number(points: np.ndarray, pixels: np.ndarray) -> float:
    """Condition number of the normalised DLT system (large: badly determined camera)."""
    singular = np.linalg.svd(_normalised_system(points, pixels)[0], compute_uv=False)
    return float(singular[0] / singular[-2])


def _checked(points: np.ndarray, pixels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    points, pixels = np.asarray(points, float), np.asarray(pixels, float)
    check_points(points)
    if pixels.shape != (len(points), 2) or not np.all(np.isfinite(pixels)):
        raise CalibrationInputError(
            f"pixels: expected {len(points)} finite (u, v) pairs, found shape {pixels.shape}"
        )
    return points, pixels


def dlt_from_correspondences(
    points: np.ndarray, pixels: np.ndarray, refine: bool = True
) -> np.ndarray:
    """The 11 DLT coefficients of a camera from N >= 6 non-coplanar points and their pixels.

    Linear least squares with Hartley normalisation, then (if `refine`) a Levenberg-Marquardt
    refinement of the reprojection error in pixels.
    """
    points, pixels = _checked(points, pixels)
    dlt = dlt_from_matrix(_linear_matrix(points, pixels))
    if refine:
        dlt = least_squares(
            lambda coefficients: (pixels_from_points(coefficients, points) - pixels).ravel(),
            dlt,
            method="lm",
            x_scale="jac",
        ).x
    return dlt


def lens_dlt_from_correspondences(
    points: np.ndarray, pixels: np.ndarray, prior_px: float = LENS_PRIOR_PX
) -> tuple[np.ndarray, np.ndarray]:
    """The DLT [11] and distortion (k1, k2, p1, p2, k3) of a camera, fitted jointly to N >= 6
    points and their pixels by Levenberg-Marquardt from the plain DLT.

    Each coefficient is regularised: a residual of `prior_px` times it joins the pixel
    residuals, so the few points of a robot's grid settle the strong terms and leave the
    weakly determined ones (k2, k3 on a small grid) near zero.
    """
    points, pixels = _checked(points, pixels)
    start = np.r_[dlt_from_correspondences(points, pixels), np.zeros(5)]

    def residuals(x: np.ndarray) -> np.ndarray:
        reprojected = pixels_from_points(x[:11], points, x[11:])
        return np.r_[(reprojected - pixels).ravel(), prior_px * x[11:]]

    solution = least_squares(residuals, start, method="lm", x_scale="jac").x
    return solution[:11], solution[11:]


def triangulation_system(dlts: np.ndarray, pixels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The linear equations A x = b of each camera's pixel (the first paper's eq. 3).

    dlts [C, 11], pixels [C, N, 2] -> A [2C, 3, N], b [2C, N]: per camera the u row
    (L1 - u L9, L2 - u L10, L3 - u L11) x = u - L4, then the v row alike.
    """
    dlts = np.asarray(dlts, float)
    rows = np.stack([dlts[:, 0:3], dlts[:, 4:7]], axis=1).reshape(-1, 3)  # [2C, 3]
    last = np.repeat(dlts[:, 8:11], 2, axis=0)  # [2C, 3]
    constants = np.stack([dlts[:, 3], dlts[:, 7]], axis=1).reshape(-1)  # [2C]
    measured = np.moveaxis(pixels, -1, 1).reshape(len(rows), -1)  # [2C, N]
    a = rows[:, :, None] - measured[:, None, :] * last[:, :, None]
    return a, measured - constants[:, None]


def points_from_pixels(
    dlts: np.ndarray,
    pixels: np.ndarray,
    seen: np.ndarray | None = None,
    distortions: np.ndarray | None = None,
) -> np.ndarray:
    """Triangulate pixels [C, ..., 2] of C cameras into points [..., 3] by linear least squares.

    `seen` [C, ...] selects the cameras used for each point; a point seen by fewer than two
    cameras is NaN. Each camera's equations are weighted by its projective depth, so the
    residual minimised approximates reprojection error in pixels. With `distortions` [C, 5]
    the pixels are undistorted first.
    """
    dlts = np.asarray(dlts, float)
    pixels = undistorted_all(dlts, distortions, pixels)
    shape = pixels.shape[1:-1]
    flat = pixels.reshape(len(dlts), -1, 2)
    finite = np.all(np.isfinite(flat), axis=-1)
    seen = finite if seen is None else np.asarray(seen, bool).reshape(finite.shape) & finite
    a, b = triangulation_system(dlts, np.where(seen[..., None], flat, 0.0))
    weight = np.repeat(seen.astype(float), 2, axis=0)  # [2C, N]
    points = _weighted_least_squares(a, b, weight)
    depth = np.repeat(_projective_depth(dlts, points), 2, axis=0)
    points = _weighted_least_squares(a, b, weight / np.where(np.abs(depth) > 1e-12, depth, 1.0))
    points[seen.sum(axis=0) < 2] = np.nan
    return points.reshape(*shape, 3)


def _weighted_least_squares(a: np.ndarray, b: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """x [N, 3] minimising sum_k (w_k (a_k . x - b_k))^2, for a [K, 3, N], b and w [K, N]."""
    a = a * weight[:, None, :]
    b = b * weight
    normal = {(i, j): (a[:, i] * a[:, j]).sum(axis=0) for i in range(3) for j in range(i, 3)}
    right = [(a[:, i] * b).sum(axis=0) for i in range(3)]
    return _solve_symmetric_3x3(normal, right)


def _solve_symmetric_3x3(m: dict[tuple[int, int], np.ndarray], r: list[np.ndarray]) -> np.ndarray:
    """Solve batched symmetric 3x3 systems by the adjugate (NaN where singular)."""
    c00 = m[1, 1] * m[2, 2] - m[1, 2] ** 2
    c01 = m[0, 2] * m[1, 2] - m[0, 1] * m[2, 2]
    c02 = m[0, 1] * m[1, 2] - m[0, 2] * m[1, 1]
    c11 = m[0, 0] * m[2, 2] - m[0, 2] ** 2
    c12 = m[0, 1] * m[0, 2] - m[0, 0] * m[1, 2]
    c22 = m[0, 0] * m[1, 1] - m[0, 1] ** 2
    determinant = m[0, 0] * c00 + m[0, 1] * c01 + m[0, 2] * c02
    with np.errstate(divide="ignore", invalid="ignore"):
        inverse = np.where(np.abs(determinant) > 1e-300, 1.0 / determinant, np.nan)
    x = (c00 * r[0] + c01 * r[1] + c02 * r[2]) * inverse
    y = (c01 * r[0] + c11 * r[1] + c12 * r[2]) * inverse
    z = (c02 * r[0] + c12 * r[1] + c22 * r[2]) * inverse
    return np.stack([x, y, z], axis=-1)


def _projective_depth(dlts: np.ndarray, points: np.ndarray) -> np.ndarray:
    """L9 x + L10 y + L11 z + 1 of every camera for points [..., 3] -> [C, ...]."""
    return np.moveaxis(np.nan_to_num(points) @ dlts[:, 8:11].T, -1, 0) + 1.0


def triangulation_covariance(
    dlts: np.ndarray, points: np.ndarray, seen: np.ndarray, pixel_sigma_px: float
) -> np.ndarray:
    """Covariance [..., 3, 3] of triangulated points, from isotropic pixel noise (px) on the
    undistorted pixels."""
    shape = points.shape[:-1]
    flat = points.reshape(-1, 3)
    a, _ = triangulation_system(dlts, pixels_from_all(dlts, flat))
    depth = np.repeat(_projective_depth(dlts, flat), 2, axis=0)
    weight = np.repeat(np.asarray(seen, float).reshape(len(dlts), -1), 2, axis=0) / depth
    weighted = a * weight[:, None, :]
    information = np.einsum("kin,kjn->nij", weighted, weighted)
    with np.errstate(invalid="ignore"):
        covariance = pixel_sigma_px**2 * np.linalg.pinv(information)
    return covariance.reshape(*shape, 3, 3)


def pixel_jacobians(dlts: np.ndarray, points: np.ndarray) -> np.ndarray:
    """d(u, v) / d(x, y, z) [N, 2, 3] of points [N, 3], each in its own camera of `dlts` [N, 11]
    (undistorted pixels)."""
    matrices = np.stack([matrix_from_dlt(coefficients) for coefficients in dlts])
    homogeneous = np.einsum("nij,nj->ni", matrices[:, :, :3], points) + matrices[:, :, 3]
    pixels = homogeneous[:, :2] / homogeneous[:, 2:]
    rows = matrices[:, :2, :3] - pixels[:, :, None] * matrices[:, 2:3, :3]
    return rows / homogeneous[:, 2, None, None]


def pixels_from_all(
    dlts: np.ndarray, points: np.ndarray, distortions: np.ndarray | None = None
) -> np.ndarray:
    """Project points [..., 3] through every camera (and its distortions [C, 5], if given):
    pixels [C, ..., 2]."""
    lenses = [None] * len(dlts) if distortions is None else distortions
    return np.stack(
        [
            pixels_from_points(dlt, np.nan_to_num(points), lens)
            for dlt, lens in zip(dlts, lenses, strict=True)
        ]
    )


def reprojection_residuals(
    dlts: np.ndarray,
    points: np.ndarray,
    pixels: np.ndarray,
    seen: np.ndarray,
    distortions: np.ndarray | None = None,
) -> np.ndarray:
    """RMS reprojection error (px) over the cameras that saw each point: [...] (measured
    pixels, through the `distortions` [C, 5] when given)."""
    errors = np.linalg.norm(pixels_from_all(dlts, points, distortions) - pixels, axis=-1)
    squared = np.where(seen, errors, 0.0) ** 2
    counts = seen.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        rms = np.sqrt(squared.sum(axis=0) / counts)
    rms[counts == 0] = np.nan
    return rms


def dlt_from_dltdv(coefficients: np.ndarray, image_height_px: int) -> np.ndarray:
    """Convert DLTdv/easyWand coefficients (pixel origin bottom-left, first pixel centre at
    (1, 1)) to ours (origin top-left, first pixel centre at (0, 0))."""
    to_ours = np.array([[1.0, 0.0, -1.0], [0.0, -1.0, image_height_px], [0.0, 0.0, 1.0]])
    return dlt_from_matrix(to_ours @ matrix_from_dlt(coefficients))


def dltdv_from_dlt(dlt: np.ndarray, image_height_px: int) -> np.ndarray:
    """Convert our coefficients to the DLTdv/easyWand convention (inverse of dlt_from_dltdv)."""
    to_dltdv = np.array([[1.0, 0.0, 1.0], [0.0, -1.0, image_height_px], [0.0, 0.0, 1.0]])
    return dlt_from_matrix(to_dltdv @ matrix_from_dlt(dlt))


def write_dltdv_csv(
    path: Path, dlts: Sequence[np.ndarray], image_heights_px: Sequence[int]
) -> None:
    """Write coefficients as DLTdv/easyWand exchange them: 11 rows, one column per camera
    (the undistorted model: a camera's distortion is not part of the file)."""
    columns = [
        dltdv_from_dlt(dlt, height) for dlt, height in zip(dlts, image_heights_px, strict=True)
    ]
    rows = np.column_stack(columns).tolist()
    write_text(path, "".join(",".join(repr(value) for value in row) + "\n" for row in rows))


def read_dltdv_csv(path: Path, image_heights_px: Sequence[int]) -> list[np.ndarray]:
    """Read a DLTdv/easyWand coefficient file (11 rows, a column per camera) as our DLTs."""
    try:
        table = np.loadtxt(path, delimiter=",", ndmin=2)
    except (OSError, ValueError) as error:
        raise CalibrationInputError(
            f"{path}: not an 11-row DLT coefficient table ({error})"
        ) from None
    if table.shape != (11, len(image_heights_px)):
        raise CalibrationInputError(
            f"{path}: expected 11 rows x {len(image_heights_px)} cameras, found {table.shape}"
        )
    return [
        dlt_from_dltdv(table[:, index], height) for index, height in enumerate(image_heights_px)
    ]
