"""DLT calibration, projection and triangulation against known cameras."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from cameras import EYES_M, grid_points, projection_matrix

from workbench.model import Calibration, CameraCalibration, RobotCalibration
from workbench.vision import calibrate, dlt

PIXEL_SIGMA_PX = 0.3


@pytest.fixture(scope="module")
def cameras() -> np.ndarray:
    return np.stack([dlt.dlt_from_matrix(projection_matrix(eye)) for eye in EYES_M])


def project(dlts: np.ndarray, points: np.ndarray) -> np.ndarray:
    return np.stack([dlt.pixels_from_points(coefficients, points) for coefficients in dlts])


def test_calibration_recovers_each_camera(cameras: np.ndarray) -> None:
    generator = np.random.default_rng(1)
    grid = grid_points()
    pixels = project(cameras, grid) + generator.normal(0, PIXEL_SIGMA_PX, (3, len(grid), 2))
    test_points = grid_points(4, 0.12)
    for truth, observed in zip(cameras, pixels, strict=True):
        estimate = dlt.dlt_from_correspondences(grid, observed)
        residual = dlt.pixels_from_points(estimate, grid) - observed
        assert np.sqrt(np.mean(np.sum(residual**2, -1))) < 1.5 * PIXEL_SIGMA_PX
        moved = dlt.pixels_from_points(estimate, test_points) - dlt.pixels_from_points(
            truth, test_points
        )
        assert np.abs(moved).max() < 1.0


def test_noise_free_calibration_is_exact(cameras: np.ndarray) -> None:
    grid = grid_points()
    estimate = dlt.dlt_from_correspondences(grid, project(cameras[:1], grid)[0], refine=False)
    np.testing.assert_allclose(estimate, cameras[0], rtol=1e-7, atol=1e-9)


def test_triangulation_from_any_subset_of_cameras(cameras: np.ndarray) -> None:
    points = grid_points(5, 0.2)
    pixels = project(cameras, points)
    np.testing.assert_allclose(dlt.points_from_pixels(cameras, pixels), points, atol=1e-9)
    np.testing.assert_allclose(
        dlt.points_from_pixels(cameras[[0, 2]], pixels[[0, 2]]), points, atol=1e-9
    )
    seen = np.ones(pixels.shape[:2], bool)
    seen[0, :10] = False  # camera 0 misses the first points: the other two still place them
    seen[1:, 10:12] = False  # only camera 0 sees these: no point
    estimate = dlt.points_from_pixels(cameras, pixels, seen)
    np.testing.assert_allclose(estimate[:10], points[:10], atol=1e-9)
    assert np.isnan(estimate[10:12]).all()
    np.testing.assert_allclose(estimate[12:], points[12:], atol=1e-9)


def test_a_calibration_projects_and_triangulates(cameras: np.ndarray) -> None:
    names = ("cam0", "cam1", "cam2")
    calibration = Calibration(
        "left",
        {name: CameraCalibration(row) for name, row in zip(names, cameras, strict=True)},
        {"left": RobotCalibration(np.eye(4))},
    )
    points = grid_points(4, 0.2).reshape(8, 8, 3)
    pixels = {name: calibrate.pixels_of(calibration, name, points) for name in names}
    np.testing.assert_array_equal(pixels["cam1"], project(cameras[1:2], points)[0])
    seen = {name: np.ones((8, 8), bool) for name in names}
    seen["cam0"][0] = seen["cam1"][0] = False  # only cam2 sees the first row: no point there
    estimate = calibrate.points_of(calibration, pixels, seen)
    assert np.isnan(estimate[0]).all()
    np.testing.assert_allclose(estimate[1:], points[1:], atol=1e-9)
    pair = {name: pixels[name] for name in ("cam2", "cam0")}
    np.testing.assert_allclose(calibrate.points_of(calibration, pair), points, atol=1e-9)


def test_projection_matrix_from_dlt() -> None:
    matrix = calibrate.projection_matrix(CameraCalibration(np.arange(1.0, 12.0)))
    assert matrix.shape == (3, 4)
    assert matrix[2, 3] == 1.0
    assert matrix[1, 0] == 5.0


def test_triangulation_is_batched_over_frames_and_markers(cameras: np.ndarray) -> None:
    points = grid_points(4, 0.2).reshape(8, 8, 3)
    pixels = project(cameras, points)
    assert pixels.shape == (3, 8, 8, 2)
    np.testing.assert_allclose(dlt.points_from_pixels(cameras, pixels), points, atol=1e-9)


def test_triangulation_matches_opencv_accuracy(cameras: np.ndarray) -> None:
    generator = np.random.default_rng(2)
    points = grid_points(6, 0.2)
    noisy = project(cameras[:2], points) + generator.normal(0, 0.5, (2, len(points), 2))
    ours = dlt.points_from_pixels(cameras[:2], noisy)
    matrices = [dlt.matrix_from_dlt(coefficients) for coefficients in cameras[:2]]
    theirs = cv2.triangulatePoints(matrices[0], matrices[1], noisy[0].T, noisy[1].T)
    theirs = (theirs[:3] / theirs[3]).T
    ours_rms = np.sqrt(np.mean(np.sum((ours - points) ** 2, -1)))
    theirs_rms = np.sqrt(np.mean(np.sum((theirs - points) ** 2, -1)))
    assert ours_rms <= 1.05 * theirs_rms


def test_covariance_predicts_the_scatter(cameras: np.ndarray) -> None:
    generator = np.random.default_rng(3)
    point = np.array([0.5, 0.05, 0.2])
    trials = 2000
    pixels = project(cameras[:2], point)[:, None] + generator.normal(0, 0.5, (2, trials, 2))
    scatter = dlt.points_from_pixels(cameras[:2], pixels)
    seen = np.ones((2,), bool)
    predicted = dlt.triangulation_covariance(cameras[:2], point, seen, 0.5)
    empirical = np.cov(scatter.T)
    np.testing.assert_allclose(np.sqrt(np.diag(empirical)), np.sqrt(np.diag(predicted)), rtol=0.1)


def test_reprojection_residuals(cameras: np.ndarray) -> None:
    points = grid_points()
    pixels = project(cameras, points)
    pixels[0, 0] += [3.0, 4.0]
    seen = np.ones(pixels.shape[:2], bool)
    residual = dlt.reprojection_residuals(cameras, points, pixels, seen)
    assert residual[0] == pytest.approx(5.0 / np.sqrt(3))
    assert residual[1:].max() < 1e-9


@pytest.mark.parametrize(
    ("points", "message"),
    [
        (grid_points()[:5], "at least 6 points, found 5"),
        (np.c_[grid_points()[:, :2], np.full(27, 0.2)], "coplanar"),
        (np.c_[np.linspace(0, 1, 8), np.linspace(0, 2, 8), np.linspace(1, 3, 8)], "coplanar"),
        (np.where(np.arange(27)[:, None] == 3, np.nan, grid_points()), "finite"),
    ],
    ids=["too few", "plane", "line", "nan"],
)
def test_unusable_points_are_refused(cameras: np.ndarray, points: np.ndarray, message: str) -> None:
    pixels = project(cameras[:1], np.nan_to_num(points))[0]
    with pytest.raises(dlt.CalibrationInputError, match=message):
        dlt.dlt_from_correspondences(points, pixels)


def test_dltdv_csv_round_trip(cameras: np.ndarray, tmp_path: Path) -> None:
    heights = [416, 416, 240]
    path = tmp_path / "cal_DLTcoefs.csv"
    dlt.write_dltdv_csv(path, list(cameras), heights)
    table = np.loadtxt(path, delimiter=",")
    assert table.shape == (11, 3)
    loaded = dlt.read_dltdv_csv(path, heights)
    np.testing.assert_allclose(np.stack(loaded), cameras, rtol=1e-12)
    # In DLTdv's convention the top-left pixel centre (0, 0) is (1, height).
    point = grid_points()[:1]
    ours = dlt.pixels_from_points(cameras[0], point)
    theirs = dlt.pixels_from_points(table[:, 0], point)
    np.testing.assert_allclose(theirs, [[ours[0, 0] + 1, heights[0] - ours[0, 1]]])
    with pytest.raises(dlt.CalibrationInputError, match="expected 11 rows x 2 cameras"):
        dlt.read_dltdv_csv(path, heights[:2])
