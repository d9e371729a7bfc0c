"""Calibrating cameras from known 3D points, how good the calibration is, and using it.

Usable as a library: `calibrate_cameras` takes N >= 6 known points (any length unit) and
their pixels in any number of cameras (with `lens`, each camera's distortion is fitted
jointly with its DLT); `calibration_quality` reports, for points in metres, reprojection
error, leave-one-out 3D error, and as extras the 3D error on the points and condition
numbers, with warnings when the points are too few, too flat or too small in the images.
`calibrate_choosing_lens` fits both models and keeps the distortion only when it lowers the
leave-one-out error. `pixels_of` projects points through a `Calibration`, `points_of`
triangulates.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from workbench.model import Calibration, CalibrationQuality, CameraCalibration
from workbench.vision import dlt
from workbench.vision.dlt import CalibrationInputError

FLAT_GRID_RATIO = 0.15  # thickness / extent of the points below which a warning is given
SMALL_IMAGE_FRACTION = 0.05  # image area covered by the points below which a warning is given
LENS_GAIN = 0.9  # distortion is kept when it brings the leave-one-out error below this fraction
PINHOLE, BROWN_CONRADY = "pinhole", "brown-conrady"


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
    points: np.ndarray,
    pixels_px: Mapping[str, np.ndarray],
    refine: bool = True,
    lens: bool = False,
) -> dict[str, CameraCalibration]:
    """DLT coefficients of every camera from known points [N, 3] and pixels per camera [N, 2]
    (NaN where a camera did not see a point); with `lens`, each camera's distortion too
    (`dlt.lens_dlt_from_correspondences`)."""
    points = np.asarray(points, float)
    dlt.check_points(points)
    check_correspondences(points, pixels_px)
    cameras = {}
    for camera, pixels in pixels_px.items():
        seen = np.all(np.isfinite(pixels), axis=-1)
        if lens:
            coefficients, distortion = dlt.lens_dlt_from_correspondences(points[seen], pixels[seen])
        else:
            coefficients = dlt.dlt_from_correspondences(points[seen], pixels[seen], refine)
            distortion = None
        residual = dlt.pixels_from_points(coefficients, points[seen], distortion) - pixels[seen]
        rms = float(np.sqrt(np.mean(np.sum(residual**2, axis=-1))))
        cameras[camera] = CameraCalibration(coefficients, rms, int(seen.sum()), distortion)
    return cameras


def triangulate(
    cameras: Mapping[str, CameraCalibration],
    pixels_px: Mapping[str, np.ndarray],
    seen: Mapping[str, np.ndarray] | None = None,
) -> np.ndarray:
    """Points [..., 3] from the pixels [..., 2] of the named cameras (two or more).

    `seen` [...] per camera leaves out the pixels a camera did not see; points seen by
    fewer than two cameras are NaN.
    """
    names = list(pixels_px)
    mask = None if seen is None else np.stack([seen[name] for name in names])
    dlts = np.stack([cameras[name].dlt for name in names])
    distortions = np.stack([cameras[name].lens for name in names])
    pixels = np.stack([pixels_px[name] for name in names])
    return dlt.points_from_pixels(dlts, pixels, mask, distortions)


def leave_one_out_errors(
    points: np.ndarray,
    pixels_px: Mapping[str, np.ndarray],
    refine: bool = True,
    lens: bool = False,
) -> np.ndarray:
    """3D error [N] of each point triangulated by cameras calibrated without it."""
    errors = np.empty(len(points))
    for index in range(len(points)):
        keep = np.arange(len(points)) != index
        cameras = calibrate_cameras(
            points[keep], {c: p[keep] for c, p in pixels_px.items()}, refine, lens
        )
        estimate = triangulate(cameras, {c: p[index : index + 1] for c, p in pixels_px.items()})
        errors[index] = np.linalg.norm(estimate[0] - points[index])
    return errors


def calibration_quality(
    points_m: np.ndarray,
    pixels_px: Mapping[str, np.ndarray],
    cameras: Mapping[str, CameraCalibration],
    image_sizes_px: Mapping[str, tuple[int, int]] | None = None,
    refine: bool = True,
    loo_by_model: Mapping[str, np.ndarray] | None = None,
) -> CalibrationQuality:
    """The quality of cameras calibrated on points [N, 3] (metres) and their pixels.

    `loo_by_model`: the leave-one-out errors [N] already computed per lens model
    (`calibrate_choosing_lens`), each model's RMS then an extra
    `leave_one_out_rms_mm.<model>`.

    Extras: per camera its DLT condition number (`<camera>.condition_number`); the 3D RMS on
    the points (`grid_rms_mm`), the largest leave-one-out error (`leave_one_out_max_mm`) and
    the points' thickness over extent (`grid_flatness`).
    """
    extras: dict[str, float] = {}
    warnings: list[str] = []
    for camera in cameras:
        seen = np.all(np.isfinite(pixels_px[camera]), axis=-1)
        extras[f"{camera}.condition_number"] = dlt.dlt_condition_number(
            points_m[seen], pixels_px[camera][seen]
        )
        if image_sizes_px is not None:
            _check_image_coverage(camera, pixels_px[camera][seen], image_sizes_px[camera], warnings)
    errors = np.linalg.norm(triangulate(cameras, pixels_px) - points_m, axis=-1)
    extras["grid_rms_mm"] = 1000.0 * _rms(errors)
    lens = any(dlt.has_distortion(camera.distortion) for camera in cameras.values())
    loo_by_model = loo_by_model or {}
    for model, model_errors in loo_by_model.items():
        extras[f"leave_one_out_rms_mm.{model}"] = 1000.0 * _rms(model_errors)
    if (model := BROWN_CONRADY if lens else PINHOLE) in loo_by_model:
        loo = loo_by_model[model]
    elif len(points_m) > dlt.MIN_POINTS:
        loo = leave_one_out_errors(points_m, pixels_px, refine, lens)
    else:
        loo = errors
    extras["leave_one_out_max_mm"] = 1000.0 * float(loo.max())
    spread = np.linalg.svd(points_m - points_m.mean(axis=0), compute_uv=False)
    extras["grid_flatness"] = float(spread[2] / spread[0])
    if extras["grid_flatness"] < FLAT_GRID_RATIO:
        warnings.append(
            f"the calibration points are flat (thickness/extent {extras['grid_flatness']:.2f} < "
            f"{FLAT_GRID_RATIO}): depth along the thin direction is poorly determined"
        )
    if len(points_m) < 15:
        warnings.append(
            f"only {len(points_m)} calibration points; 27 (a 3x3x3 grid) or more is better"
        )
    return CalibrationQuality(
        reprojection_rms_px={name: camera.reprojection_rms_px for name, camera in cameras.items()},
        leave_one_out_rms_mm=1000.0 * _rms(loo),
        lens_model=BROWN_CONRADY if lens else PINHOLE,
        warnings=warnings,
        extras=extras,
    )


def calibrate_choosing_lens(
    points_m: np.ndarray, pixels_px: Mapping[str, np.ndarray], refine: bool = True
) -> tuple[dict[str, CameraCalibration], dict[str, np.ndarray]]:
    """The cameras, with lens distortion when it brings the leave-one-out error below
    LENS_GAIN times the plain DLT's, and each model's leave-one-out errors [N] by name
    (PINHOLE, BROWN_CONRADY; none when too few points: the plain DLT is kept)."""
    if len(points_m) <= dlt.MIN_POINTS + 5:  # 16 coefficients from 2 (N - 1) residuals
        return calibrate_cameras(points_m, pixels_px, refine), {}
    fitted, loo = {}, {}
    for model, lens in ((PINHOLE, False), (BROWN_CONRADY, True)):
        fitted[model] = calibrate_cameras(points_m, pixels_px, refine, lens)
        loo[model] = leave_one_out_errors(points_m, pixels_px, refine, lens)
    better = _rms(loo[BROWN_CONRADY]) < LENS_GAIN * _rms(loo[PINHOLE])
    return fitted[BROWN_CONRADY if better else PINHOLE], loo


def _rms(errors: np.ndarray) -> float:
    return float(np.sqrt(np.mean(errors**2)))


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


def projection_matrix(camera: CameraCalibration) -> np.ndarray:
    """The camera's 3x4 projection matrix, whose last element is 1."""
    return dlt.matrix_from_dlt(camera.dlt)


def pixels_of(calibration: Calibration, camera: str, points_m: np.ndarray) -> np.ndarray:
    """Project points [..., 3] (reference robot frame) into one camera, through its lens
    distortion: pixels [..., 2]."""
    found = calibration.cameras[camera]
    return dlt.pixels_from_points(found.dlt, points_m, found.distortion)


def points_of(
    calibration: Calibration,
    pixels_px: Mapping[str, np.ndarray],
    seen: Mapping[str, np.ndarray] | None = None,
) -> np.ndarray:
    """Triangulate pixels [..., 2] of any two or more cameras into points [..., 3] (see
    `triangulate`)."""
    return triangulate(calibration.cameras, pixels_px, seen)
