"""The `charuco` calibrator: a scene's board recording to calibration.json, on the real
two-webcam recording (tests/fixtures/real/caliscope_charuco_2cam) and on a rendered board
whose tie to the robot's frame is checked against the true cameras."""

from __future__ import annotations

import copy
import shutil
import tomllib
from pathlib import Path

import cv2
import numpy as np
import pytest
import tomli_w
from scenes import SETTINGS
from scipy.spatial.transform import Rotation

from workbench.framework.cli import main
from workbench.geometry import transform_from_rotation_translation
from workbench.model import Calibration
from workbench.vision import calibrate, dlt
from workbench.vision.board_calibration import corner_distance_errors
from workbench.vision.board_recording import shared_views, views_from_recording
from workbench.vision.charuco import Board, detect_corners, read_board, read_timestamps
from workbench.vision.lens import LensCamera, import_intrinsics

REAL = Path(__file__).parent / "fixtures" / "real" / "caliscope_charuco_2cam"
CALISCOPE_RMS_PX = {"cam_0": 0.541, "cam_1": 0.401}
SYNTHETIC_SIZE_PX = (640, 480)
SYNTHETIC_FRAMES = 30
BOARD = Board(5, 7, 0.04, 0.75, "DICT_4X4_50")
T_REF_FROM_BOARD = transform_from_rotation_translation(
    Rotation.from_euler("xyz", [180.0, 0.0, 30.0], degrees=True).as_matrix(),
    np.array([0.35, -0.1, 0.0]),
)


def blank_frames(folder: Path, count: int, size_px: tuple[int, int]) -> None:
    folder.mkdir(parents=True)
    for index in range(count):
        cv2.imwrite(str(folder / f"{index:06d}.png"), np.zeros((size_px[1], size_px[0], 3)))


def write_board_scene(
    root: Path, cameras: list[str], size_px: tuple[int, int], board: dict, fps: float
) -> Path:
    """A one-robot scene of blank robot calibration and demonstration videos of `size_px`,
    `[calibration.board]` as given; the board recording is the caller's."""
    settings = copy.deepcopy(SETTINGS)
    settings["cameras"] = {"names": cameras, "fps": fps}
    settings["calibration"]["board"] = board
    root.mkdir(parents=True)
    (root / "scene.toml").write_text(tomli_w.dumps(settings), encoding="utf-8")
    for camera in cameras:
        blank_frames(root / "calibration" / "left" / camera, 4, size_px)
        blank_frames(root / "demonstrations" / "demo1" / camera, 2, size_px)
    (root / "calibration" / "left" / "robot.csv").write_text(
        "frame,x,y,z\n1,0.4,0.0,0.2\n3,0.5,0.1,0.25\n", encoding="utf-8"
    )
    (root / "calibration" / "board").mkdir()
    return root


def calibrated(root: Path, out: Path, *options: str) -> Calibration:
    assert (
        main(["calibrate", str(root), "--out", str(out), "--calibrator", "charuco", *options]) == 0
    )
    return Calibration.load(out / "calibration.json")


# ---- The real recording ---------------------------------------------------------------------


@pytest.fixture(scope="module")
def real_scene(tmp_path_factory) -> Path:
    """The real recording as a scene's calibration/board/, its first camera's first frame
    showing the board taken as the robot's frame."""
    board = read_board(REAL / "board.toml")
    first = detect_corners(board, REAL / "cam_0.mp4")
    frame = int(np.flatnonzero(np.isfinite(first[..., 0]).sum(axis=1) >= 6)[0])
    root = tmp_path_factory.mktemp("real") / "scene"
    section = {"file": "board.toml", "tie": "pose", "pose_frame": frame}
    section["pose_translation"] = [0.0, 0.0, 0.0]
    write_board_scene(root, ["cam_0", "cam_1"], (1280, 720), section, fps=6.0)
    shutil.copy(REAL / "board.toml", root / "board.toml")
    for name in ("cam_0.mp4", "cam_1.mp4", "timestamps.csv"):
        (root / "calibration" / "board" / name).symlink_to(REAL / name)
    return root


@pytest.fixture(scope="module")
def real_calibration(real_scene: Path, tmp_path_factory) -> Calibration:
    return calibrated(real_scene, tmp_path_factory.mktemp("real_run") / "run")


def test_real_board_corners_reproduce_the_board_within_1mm(real_calibration: Calibration):
    board = read_board(REAL / "board.toml")
    names = ["cam_0", "cam_1"]
    pixels = {name: detect_corners(board, REAL / f"{name}.mp4") for name in names}
    stamps = read_timestamps(REAL / "timestamps.csv")
    times = {name: stamps[name[-1]] for name in names}
    offset = real_calibration.quality.extras["time_offset_s"]
    views, _ = views_from_recording(pixels, times, 0.5 * np.median(np.diff(times["cam_0"])), offset)
    caliscope = import_intrinsics(REAL / "camera_array.toml")  # its DLTs and distortions
    caliscope = {name: caliscope[name[-1]] for name in names}
    rms = {}
    for which, cameras in (("ours", real_calibration.cameras), ("caliscope", caliscope)):
        errors = [
            corner_distance_errors(board, calibrate.triangulate(cameras, view))
            for view in shared_views(views, names)
        ]
        assert len(errors) >= 20
        rms[which] = float(np.sqrt(np.mean(np.concatenate(errors) ** 2)))
    assert rms["ours"] < 0.001
    assert rms["ours"] <= rms["caliscope"]
    # the stamps are read and used: cam_1 runs about 0.1 s late against cam_0
    assert -0.15 < offset < -0.08


def test_real_reprojection_no_worse_than_caliscope(real_calibration: Calibration):
    for name, rms in CALISCOPE_RMS_PX.items():
        assert real_calibration.cameras[name].reprojection_rms_px <= rms
        assert real_calibration.cameras[name].distortion is not None
    assert real_calibration.quality.lens_model == "brown-conrady"


# ---- A rendered board, tied to the robot by its documented pose ----------------------------


def looking_at(eye: list[float], target: list[float], k1: float) -> LensCamera:
    """A 640x480 camera of 560 px focal length at `eye` (robot frame) looking at `target`."""
    forward = np.subtract(target, eye) / np.linalg.norm(np.subtract(target, eye))
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    rotation = np.stack([right, np.cross(forward, right), forward])
    matrix = np.array([[560.0, 0, 319.5], [0, 560.0, 239.5], [0, 0, 1]])
    return LensCamera(
        matrix, np.array([k1, 0, 0, 0, 0]), SYNTHETIC_SIZE_PX, rotation, -rotation @ np.asarray(eye)
    )


TRUE_CAMERAS = {
    "cam0": looking_at([0.9, -0.5, 0.55], [0.35, -0.05, 0.1], -0.12),
    "cam1": looking_at([0.9, 0.45, 0.6], [0.35, -0.05, 0.1], -0.05),
}


def board_poses() -> list[np.ndarray]:
    """T_ref_from_board per frame: the documented pose first, then tilted and moved ones."""
    generator = np.random.default_rng(4)
    poses = [T_REF_FROM_BOARD]
    for _ in range(SYNTHETIC_FRAMES - 1):
        tilt = Rotation.from_euler("xyz", generator.uniform(-25, 25, 3), degrees=True)
        rotation = Rotation.from_matrix(T_REF_FROM_BOARD[:3, :3]) * tilt
        shift = T_REF_FROM_BOARD[:3, 3] + generator.uniform([-0.06, -0.06, 0.0], [0.06, 0.06, 0.2])
        poses.append(transform_from_rotation_translation(rotation.as_matrix(), shift))
    return poses


def render(camera: LensCamera, T_ref_from_board: np.ndarray) -> np.ndarray:
    """The board as `camera` sees it (distortion included), on a grey background: sampled
    at twice the resolution, then averaged down."""
    scale, margin = 3000.0, 40  # board image pixels per metre, white margin (px)
    board_px = np.array([BOARD.columns, BOARD.rows]) * BOARD.square_size_m * scale
    image = BOARD.opencv_board.generateImage(
        tuple(np.round(board_px).astype(int) + 2 * margin), marginSize=margin
    )
    width, height = SYNTHETIC_SIZE_PX
    # the centres of the 2 x 2 sub-pixels of every pixel
    u, v = np.meshgrid(np.arange(2 * width) / 2 - 0.25, np.arange(2 * height) / 2 - 0.25)
    rays = cv2.undistortPoints(
        np.stack([u.ravel(), v.ravel()], -1).reshape(-1, 1, 2), camera.matrix, camera.distortions
    ).reshape(-1, 2)
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = camera.rotation, camera.translation_m
    plane = (pose @ T_ref_from_board)[:3][:, [0, 1, 3]]  # board (x, y, 1) -> camera ray
    board_xy = np.linalg.solve(plane, np.c_[rays, np.ones(len(rays))].T).T
    in_front = board_xy[:, 2:] > 0  # rays that meet the board's plane in front of the camera
    # board point x lies at x * scale + margin from the image's edge: pixel index - 0.5
    board_xy = np.where(in_front, board_xy[:, :2] / board_xy[:, 2:] * scale + margin - 0.5, -9.0)
    maps = board_xy.reshape(2 * height, 2 * width, 2).astype(np.float32)
    fine = cv2.remap(image, maps[..., 0], maps[..., 1], cv2.INTER_LINEAR, borderValue=128)
    seen = cv2.resize(fine, SYNTHETIC_SIZE_PX, interpolation=cv2.INTER_AREA)
    return cv2.cvtColor(seen, cv2.COLOR_GRAY2BGR)


GRID_M = np.stack(
    np.meshgrid([0.28, 0.35, 0.42], [-0.18, -0.1, -0.02], [0.05, 0.2], indexing="ij"), -1
).reshape(-1, 3)
BOARD_FIELDS = {
    "columns": 5,
    "rows": 7,
    "square_size_m": 0.04,
    "marker_fraction": 0.75,
    "dictionary": "DICT_4X4_50",
}
POSE_TIE = {
    "tie": "pose",
    "pose_frame": 0,
    "pose_translation": T_REF_FROM_BOARD[:3, 3].tolist(),
    "pose_rotation_rpy_deg": [180.0, 0.0, 30.0],
}


def write_marker_grid(folder: Path) -> None:
    """The robot's calibration recording: its magenta hand marker resting two frames at each
    point of GRID_M, drawn where each true camera sees it, and robot.csv."""
    shutil.rmtree(folder)
    for name, camera in TRUE_CAMERAS.items():
        (folder / name).mkdir(parents=True)
        for index, pixel in enumerate(camera.pixels_from_points(GRID_M)):
            image = np.zeros((SYNTHETIC_SIZE_PX[1], SYNTHETIC_SIZE_PX[0], 3), np.uint8)
            centre = tuple(int(value) for value in np.round(pixel * 16))
            cv2.circle(image, centre, 6 * 16, (255, 0, 255), -1, cv2.LINE_AA, shift=4)
            for frame in (2 * index, 2 * index + 1):
                cv2.imwrite(str(folder / name / f"{frame:06d}.png"), image)
    rows = [
        f"{frame},{x},{y},{z}" for i, (x, y, z) in enumerate(GRID_M) for frame in (2 * i, 2 * i + 1)
    ]
    (folder / "robot.csv").write_text("frame,x,y,z\n" + "\n".join(rows) + "\n", encoding="utf-8")


@pytest.fixture(scope="module")
def synthetic_scene(tmp_path_factory) -> Path:
    """A rendered board recording of the true cameras and the robot's marker grid."""
    root = tmp_path_factory.mktemp("synthetic") / "scene"
    write_board_scene(root, list(TRUE_CAMERAS), SYNTHETIC_SIZE_PX, BOARD_FIELDS, fps=10.0)
    write_marker_grid(root / "calibration" / "left")
    for name, camera in TRUE_CAMERAS.items():
        folder = root / "calibration" / "board" / name
        folder.mkdir()
        for index, pose in enumerate(board_poses()):
            cv2.imwrite(str(folder / f"{index:06d}.png"), render(camera, pose))
    return root


def tied(root: Path, out: Path, tie: dict) -> Calibration:
    """The calibration of the synthetic scene with `[calibration.board]` tied by `tie`."""
    settings = tomllib.loads((root / "scene.toml").read_text(encoding="utf-8"))
    settings["calibration"]["board"] = {**BOARD_FIELDS, **tie}
    (root / "scene.toml").write_text(tomli_w.dumps(settings), encoding="utf-8")
    return calibrated(root, out, "--set", "calibrator.max_offset_frames=0")


@pytest.fixture(scope="module")
def synthetic_calibration(synthetic_scene: Path, tmp_path_factory) -> Calibration:
    return tied(synthetic_scene, tmp_path_factory.mktemp("pose_run") / "run", POSE_TIE)


@pytest.fixture(scope="module")
def grid_tied_calibration(synthetic_scene: Path, tmp_path_factory) -> Calibration:
    grid_tie = {"tie": "grid", "grid_points": 8}
    return tied(synthetic_scene, tmp_path_factory.mktemp("grid_run") / "run", grid_tie)


def assert_in_the_robots_frame(calibration: Calibration) -> None:
    """Points of the robot's frame project where the true cameras put them, their lenses
    included, and triangulate back onto themselves."""
    probe = np.random.default_rng(2).uniform([0.2, -0.25, 0.0], [0.5, 0.1, 0.3], (50, 3))
    for name, camera in TRUE_CAMERAS.items():
        found = calibration.cameras[name]
        truth = camera.pixels_from_points(probe)
        pixels = calibrate.pixels_of(calibration, name, probe)
        error = np.linalg.norm(pixels - truth, axis=-1)
        pinhole = np.linalg.norm(dlt.pixels_from_points(found.dlt, probe) - truth, axis=-1)
        assert np.sqrt(np.mean(error**2)) < 0.5, name
        # the distortion modelled matters: far more for cam0's k1 of -0.12 than cam1's -0.05
        gain = 0.6 if camera.distortions[0] < -0.1 else 1.0
        assert np.sqrt(np.mean(error**2)) < gain * np.sqrt(np.mean(pinhole**2)), name
        assert found.reprojection_rms_px < 0.5
        _, rotation, translation = dlt.intrinsics_from_dlt(found.dlt)
        centre = -rotation.T @ translation
        assert np.linalg.norm(centre + camera.rotation.T @ camera.translation_m) < 0.01, name
    truth = {name: camera.pixels_from_points(probe) for name, camera in TRUE_CAMERAS.items()}
    points = calibrate.triangulate(calibration.cameras, truth)
    assert np.sqrt(np.mean(np.sum((points - probe) ** 2, axis=-1))) < 0.001


def test_synthetic_board_tied_by_its_documented_pose(synthetic_calibration: Calibration):
    assert_in_the_robots_frame(synthetic_calibration)


def test_synthetic_board_tied_by_the_robots_marker_at_a_few_grid_points(
    grid_tied_calibration: Calibration,
):
    assert_in_the_robots_frame(grid_tied_calibration)
    assert grid_tied_calibration.quality.extras["left.grid_points"] == 8
    assert grid_tied_calibration.quality.extras["left.grid_rms_mm"] < 1.0
    np.testing.assert_allclose(
        grid_tied_calibration.robots["left"].T_ref_from_robot, np.eye(4), atol=1e-12
    )
    assert len(grid_tied_calibration.grids["left"].points_m) == len(GRID_M)
