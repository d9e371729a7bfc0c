"""Lens distortion in DLT calibrations: fitted with the DLT from a robot's grid, kept only
when it helps, saved in calibration.json, used by triangulation, exchanged as OpenCV-style
intrinsics."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from cameras import grid_points

from workbench.model import Calibration, CameraCalibration, RobotCalibration
from workbench.vision import calibrate, dlt, lens
from workbench.vision.lens import LensCamera

PIXEL_SIGMA_PX = 0.1
SIZE_PX = (640, 416)
EYES_M = (np.array([1.0, -0.55, 0.6]), np.array([0.85, 0.65, 0.55]))
TARGET_M = np.array([0.45, 0.0, 0.15])
BARREL = np.array([-0.25, 0.0, 0.0, 0.0, 0.0])


def lens_camera(eye: np.ndarray, distortion: np.ndarray) -> LensCamera:
    """A 520 px camera at `eye` looking at the work centre, z up."""
    forward = (TARGET_M - eye) / np.linalg.norm(TARGET_M - eye)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    rotation = np.stack([right, np.cross(forward, right), forward])
    matrix = np.array([[520.0, 0, 319.5], [0, 520.0, 207.5], [0, 0, 1]])
    return LensCamera(matrix, np.asarray(distortion, float), SIZE_PX, rotation, -rotation @ eye)


def observed(distortion: np.ndarray, points: np.ndarray, seed: int) -> dict[str, np.ndarray]:
    """Noisy pixels of `points` in both cameras through lenses of `distortion`."""
    generator = np.random.default_rng(seed)
    return {
        str(index): lens_camera(eye, distortion).pixels_from_points(points)
        + generator.normal(0, PIXEL_SIGMA_PX, (len(points), 2))
        for index, eye in enumerate(EYES_M)
    }


def fresh_points() -> np.ndarray:
    """Points inside the grid's volume, none of them grid points."""
    return TARGET_M + np.random.default_rng(7).uniform(-0.18, 0.18, (60, 3))


def triangulation_rms_mm(cameras: dict[str, CameraCalibration], distortion: np.ndarray) -> float:
    points = fresh_points()
    found = calibrate.triangulate(cameras, observed(distortion, points, seed=3))
    return 1000.0 * float(np.sqrt(np.mean(np.sum((found - points) ** 2, axis=-1))))


def reprojection_rms(cameras: dict[str, CameraCalibration]) -> float:
    return float(np.sqrt(np.mean([c.reprojection_rms_px**2 for c in cameras.values()])))


@pytest.fixture(scope="module")
def grid() -> np.ndarray:
    return grid_points(3, 0.2)


@pytest.fixture(scope="module")
def undistorted_case(grid: np.ndarray) -> tuple[dict[str, CameraCalibration], dict]:
    return calibrate.calibrate_choosing_lens(grid, observed(np.zeros(5), grid, seed=1))


def test_the_barrel_lenses_bend_the_grid(grid: np.ndarray) -> None:
    """The synthetic lenses matter: k1 = -0.25 moves the grid's outer points by pixels."""
    bent = observed(BARREL, grid, seed=1)["0"] - observed(np.zeros(5), grid, seed=1)["0"]
    assert np.max(np.linalg.norm(bent, axis=-1)) > 3.0


def test_distortion_is_modelled_on_distorting_lenses(grid: np.ndarray, undistorted_case) -> None:
    pixels = observed(BARREL, grid, seed=1)
    plain = calibrate.calibrate_cameras(grid, pixels)
    cameras, loo = calibrate.calibrate_choosing_lens(grid, pixels)
    reference, _ = undistorted_case
    assert all(camera.distortion is not None for camera in cameras.values())
    assert all(abs(camera.distortion[0] - BARREL[0]) < 0.05 for camera in cameras.values())
    assert loo["brown-conrady"].mean() < 0.5 * loo["pinhole"].mean()
    # the plain DLT misses by far more than the noise; the lens model falls back near the
    # undistorted case, in the grid's reprojection and in triangulating fresh points
    assert reprojection_rms(plain) > 5 * reprojection_rms(reference)
    assert reprojection_rms(cameras) < 1.3 * reprojection_rms(reference)
    pinhole_mm = triangulation_rms_mm(reference, np.zeros(5))
    assert triangulation_rms_mm(plain, BARREL) > 3 * pinhole_mm
    assert triangulation_rms_mm(cameras, BARREL) < 1.3 * pinhole_mm


def test_the_plain_dlt_is_kept_on_undistorted_lenses(undistorted_case) -> None:
    cameras, loo = undistorted_case
    assert all(camera.distortion is None for camera in cameras.values())
    assert set(loo) == {"pinhole", "brown-conrady"}


def test_quality_names_the_model_and_both_errors(grid: np.ndarray) -> None:
    pixels = observed(BARREL, grid, seed=1)
    cameras, loo = calibrate.calibrate_choosing_lens(grid, pixels)
    quality = calibrate.calibration_quality(grid, pixels, cameras, loo_by_model=loo)
    assert quality.lens_model == "brown-conrady"
    rms = {model: 1000 * np.sqrt(np.mean(errors**2)) for model, errors in loo.items()}
    assert quality.leave_one_out_rms_mm == pytest.approx(rms["brown-conrady"])
    assert quality.extras["leave_one_out_rms_mm.pinhole"] == pytest.approx(rms["pinhole"])


def test_dlt_decomposes_into_the_cameras_intrinsics_and_pose() -> None:
    camera = lens_camera(EYES_M[0], BARREL)
    calibration = lens.calibration_from_lens(camera)
    matrix, rotation, translation = dlt.intrinsics_from_dlt(calibration.dlt)
    np.testing.assert_allclose(matrix, camera.matrix, atol=1e-9)
    np.testing.assert_allclose(rotation, camera.rotation, atol=1e-12)
    np.testing.assert_allclose(translation, camera.translation_m, atol=1e-12)
    points = fresh_points()
    np.testing.assert_allclose(
        dlt.pixels_from_points(calibration.dlt, points, calibration.distortion),
        camera.pixels_from_points(points),
        atol=1e-9,
    )


def test_triangulation_undistorts_the_pixels_first() -> None:
    cameras = [lens_camera(eye, BARREL) for eye in EYES_M]
    dlts = np.stack([lens.calibration_from_lens(camera).dlt for camera in cameras])
    points = fresh_points()
    pixels = np.stack([camera.pixels_from_points(points) for camera in cameras])
    distortions = np.stack([BARREL, BARREL])
    found = dlt.points_from_pixels(dlts, pixels, distortions=distortions)
    np.testing.assert_allclose(found, points, atol=1e-9)
    assert np.max(np.abs(dlt.points_from_pixels(dlts, pixels) - points)) > 1e-3
    seen = np.ones(pixels.shape[:2], bool)
    residual = dlt.reprojection_residuals(dlts, found, pixels, seen, distortions)
    assert np.max(residual) < 1e-6


def test_distortion_is_saved_and_old_files_load(tmp_path: Path) -> None:
    camera = lens.calibration_from_lens(lens_camera(EYES_M[0], BARREL))
    plain = CameraCalibration(camera.dlt)
    calibration = Calibration(
        "arm", {"0": camera, "1": plain}, {"arm": RobotCalibration(np.eye(4), 0.0)}
    )
    path = tmp_path / "calibration.json"
    calibration.save(path)
    loaded = Calibration.load(path)
    assert loaded == calibration
    np.testing.assert_array_equal(loaded.distortions(["0", "1"]), [BARREL, np.zeros(5)])
    data = json.loads(path.read_text())
    for table in data["cameras"].values():
        del table["distortion"]
    path.write_text(json.dumps(data))
    assert Calibration.load(path).cameras["0"].distortion is None


def test_opencv_intrinsics_round_trip(tmp_path: Path) -> None:
    cameras = {
        str(index): lens.calibration_from_lens(
            lens_camera(eye, BARREL + np.array([0, 0.01, 1e-3, 0, 0]))
        )
        for index, eye in enumerate(EYES_M)
    }
    path = tmp_path / "camera_array.toml"
    lens.export_intrinsics(path, cameras, {name: SIZE_PX for name in cameras})
    exported = lens.read_camera_array(path)
    np.testing.assert_allclose(exported["1"].matrix, lens_camera(EYES_M[1], BARREL).matrix)
    back = lens.import_intrinsics(path)
    points = fresh_points()
    for name, camera in cameras.items():
        np.testing.assert_allclose(back[name].distortion, camera.distortion)
        np.testing.assert_allclose(
            dlt.pixels_from_points(back[name].dlt, points, back[name].distortion),
            dlt.pixels_from_points(camera.dlt, points, camera.distortion),
            atol=1e-9,
        )
