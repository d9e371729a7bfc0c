"""Calibrating cameras from known 3D points, and how good the calibration is.

Usable as a library: `calibrate_cameras` takes N >= 6 known points (any length unit) and
their pixels in any number of cameras; `calibration_quality` reports reprojection error,
3D error on the points and leave-one-out 3D error (in the points' unit), condition numbers,
and warnings when the points are too few, too flat or too small in the images.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from workbench.model import CameraCalibration
from workbench.vision import dlt
from workbench.vision.dlt import CalibrationInputError

FLAT_GRID_RATIO = 0.15  # thickness / extent of the points below which a warning is given
SMALL_IMAGE_FRACTION = 0.05  # image area covered by the points below which a warning is given


def _seen(pixels_px: Mapping[str, np.ndarray]) -> np.ndarray:
    return np.stack([np.all(np.isfinite(pixels), axis=-1) for pixels in pixels_px.values()])


def check_correspondences(points: np.ndarray, pixels_px: Mapping[str, np.ndarray]) -> None:
    """Refuse pixel arrays of the wrong shape and points that fewer than two cameras see."""
    if len(pixels_px) < 2:
        raise CalibrationInputError(f"expected pixels of 2 or more cameras, found {len(pixels_px)}")
    for camera, pixels in pixels_px.items():
        if np.shape(pixels) != (len(points), 2):
            raise CalibrationInputError(
                f"camera '{camera}': expected {len(points)} pixels (u, v), found shape "
                f"{np.shape(pixels)}"
            )
    lonely = np.flatnonzero(_seen(pixels_px).sum(axis=0) < 2)
    if len(lonely):
        raise CalibrationInputError(
            f"points {lonely.tolist()} are seen by fewer than two cameras; every calibration "
            "point must be seen by at least two"
        )


def calibrate_cameras(
    points: np.ndarray, pixels_px: Mapping[str, np.ndarray], refine: bool = True
) -> dict[str, CameraCalibration]:
    """DLT coefficients of every camera from known points [N, 3] and pixels per camera [N, 2]
    (NaN where a camera did not see a point)."""
    points = np.asarray(points, float)
    dlt.check_points(points)
    check_correspondences(points, pixels_px)
    cameras = {}
    for camera, pixels in pixels_px.items():
        seen = np.all(np.isfinite(pixels), axis=-1)
        coefficients = dlt.dlt_from_correspondences(points[seen], pixels[seen], refine)
        residual = dlt.pixels_from_points(coefficients, points[seen]) - pixels[seen]
        rms = float(np.sqrt(np.mean(np.sum(residual**2, axis=-1))))
        cameras[camera] = CameraCalibration(coefficients, rms, int(seen.sum()))
    return cameras


def triangulate(
    cameras: Mapping[str, CameraCalibration], pixels_px: Mapping[str, np.ndarray]
) -> np.ndarray:
    """Points [N, 3] from the pixels [N, 2] of the named cameras."""
    dlts = np.stack([cameras[name].dlt for name in pixels_px])
    return dlt.points_from_pixels(dlts, np.stack(list(pixels_px.values())))


def leave_one_out_errors(
    points: np.ndarray, pixels_px: Mapping[str, np.ndarray], refine: bool = True
) -> np.ndarray:
    """3D error [N] of each point triangulated by cameras calibrated without it."""
    errors = np.empty(len(points))
    for index in range(len(points)):
        keep = np.arange(len(points)) != index
        cameras = calibrate_cameras(
            points[keep], {c: p[keep] for c, p in pixels_px.items()}, refine
        )
        estimate = triangulate(cameras, {c: p[index : index + 1] for c, p in pixels_px.items()})
        errors[index] = np.linalg.norm(estimate[0] - points[index])
    return errors


def calibration_quality(
    points: np.ndarray,
    pixels_px: Mapping[str, np.ndarray],
    cameras: Mapping[str, CameraCalibration],
    image_sizes_px: Mapping[str, tuple[int, int]] | None = None,
    refine: bool = True,
) -> tuple[dict[str, float], list[str]]:
    """Figures (lengths in the points' unit, pixels in px) and warnings of a calibration."""
    figures: dict[str, float] = {}
    warnings: list[str] = []
    for camera, calibration in cameras.items():
        figures[f"{camera}.reprojection_rms_px"] = calibration.reprojection_rms_px
        seen = np.all(np.isfinite(pixels_px[camera]), axis=-1)
        figures[f"{camera}.condition_number"] = dlt.dlt_condition_number(
            points[seen], pixels_px[camera][seen]
        )
        if image_sizes_px is not None:
            _check_image_coverage(camera, pixels_px[camera][seen], image_sizes_px[camera], warnings)
    errors = np.linalg.norm(triangulate(cameras, pixels_px) - points, axis=-1)
    figures["grid_rms"] = float(np.sqrt(np.mean(errors**2)))
    loo = (
        leave_one_out_errors(points, pixels_px, refine) if len(points) > dlt.MIN_POINTS else errors
    )
    figures["leave_one_out_rms"] = float(np.sqrt(np.mean(loo**2)))
    figures["leave_one_out_max"] = float(loo.max())
    spread = np.linalg.svd(points - points.mean(axis=0), compute_uv=False)
    figures["grid_flatness"] = float(spread[2] / spread[0])
    if figures["grid_flatness"] < FLAT_GRID_RATIO:
        warnings.append(
            f"the calibration points are flat (thickness/extent {figures['grid_flatness']:.2f} < "
            f"{FLAT_GRID_RATIO}): depth along the thin direction is poorly determined"
        )
    if len(points) < 15:
        warnings.append(
            f"only {len(points)} calibration points; 27 (a 3x3x3 grid) or more is better"
        )
    return figures, warnings


def _check_image_coverage(
    camera: str, pixels: np.ndarray, size_px: tuple[int, int], warnings: list[str]
) -> None:
    extent = pixels.max(axis=0) - pixels.min(axis=0)
    fraction = float(extent[0] * extent[1] / (size_px[0] * size_px[1]))
    if fraction < SMALL_IMAGE_FRACTION:
        warnings.append(
            f"camera '{camera}': the calibration points cover only {100 * fraction:.1f}% of the "
            f"image; results far from the grid will be less accurate"
        )
