"""ChArUco board calibration (workbench.vision.charuco, board_calibration, board_recording,
lens): on a real two-webcam recording (tests/fixtures/real/caliscope_charuco_2cam, graded by
the board's known corner distances and against caliscope's own calibration), on a simulated
board seen by two known cameras, and on bad input."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from workbench.errors import DataFileError
from workbench.vision.board_calibration import calibrate_board, distorted_pixels
from workbench.vision.board_recording import (
    RecordingCalibration,
    calibrate_recording,
    estimate_time_offset,
    shared_view_errors,
    views_from_recording,
)
from workbench.vision.charuco import (
    Board,
    board_from_mapping,
    check_frame_times,
    detect_corners,
    paired_frames,
    pixels_at_times,
    read_board,
    read_timestamps,
)
from workbench.vision.dlt import CalibrationInputError
from workbench.vision.lens import (
    LensCamera,
    camera_from_dict,
    camera_to_dict,
    points_from_pixels,
    read_camera_array,
    write_camera_array,
)

REAL = Path(__file__).parent / "fixtures" / "real" / "caliscope_charuco_2cam"
SIZES = {"0": (1280, 720), "1": (1280, 720)}
CALISCOPE_RMS_PX = {"0": 0.541, "1": 0.401}  # caliscope's own figures (camera_array.toml)
MAX_SKEW_S = 0.09  # about half the recording's frame interval (6 fps)
MAX_OFFSET_S = 0.17  # about one frame interval
BOARD = Board(4, 5, 0.054, 0.75, "DICT_4X4_1000")


@pytest.fixture(scope="module")
def recording() -> tuple[Board, dict[str, np.ndarray], dict[str, np.ndarray]]:
    """The real recording's board, corner pixels per camera and capture times per camera."""
    board = read_board(REAL / "board.toml")
    pixels = {name: detect_corners(board, REAL / f"cam_{name}.mp4") for name in SIZES}
    times = read_timestamps(REAL / "timestamps.csv")
    for name in SIZES:
        check_frame_times(times[name], pixels[name], name)
    return board, pixels, times


@pytest.fixture(scope="module")
def calibrated(recording) -> RecordingCalibration:
    board, pixels, times = recording
    return calibrate_recording(board, pixels, times, SIZES, MAX_SKEW_S, MAX_OFFSET_S)


def _rms(values: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(values))))


def test_real_corner_distances_within_1mm_and_no_worse_than_caliscope(recording, calibrated):
    board = recording[0]
    ours, views = shared_view_errors(board, calibrated.calibration.cameras, calibrated.views)
    caliscope = read_camera_array(REAL / "camera_array.toml")
    reference, _ = shared_view_errors(board, caliscope, calibrated.views)
    assert views >= 20 and len(ours) == len(reference) > 1000
    assert _rms(ours) < 0.001
    assert _rms(ours) <= _rms(reference)


def test_real_reprojection_no_worse_than_caliscope(calibrated):
    for name, rms in calibrated.calibration.rms_px.items():
        assert rms <= CALISCOPE_RMS_PX[name], name
    assert calibrated.calibration.views_per_camera == {"0": 46, "1": 25}


def test_real_timestamps_pair_the_frames_and_their_offset_is_found(recording, calibrated):
    board, pixels, times = recording
    assert {name: len(t) for name, t in times.items()} == {"0": 111, "1": 111}
    skew = times["0"][calibrated.pairs[:, 0]] - times["1"][calibrated.pairs[:, 1]]
    assert len(calibrated.pairs) >= 100
    assert np.all(np.abs(skew - calibrated.offset_s) <= MAX_SKEW_S)
    # the second camera's stamps run about 0.1 s late against the first camera's
    assert -0.15 < calibrated.offset_s < -0.08
    as_stamped = calibrate_recording(board, pixels, times, SIZES, MAX_SKEW_S)
    for name, rms in calibrated.calibration.rms_px.items():
        assert rms < 0.7 * as_stamped.calibration.rms_px[name]


def test_caliscope_camera_array_reads_and_round_trips(tmp_path):
    cameras = read_camera_array(REAL / "camera_array.toml")
    assert list(cameras) == ["0", "1"]
    assert cameras["0"].matrix[0, 0] == pytest.approx(903.550124089999)
    assert cameras["0"].distortions[0] == pytest.approx(-0.3320992998866297)
    write_camera_array(tmp_path / "camera_array.toml", cameras)
    again = read_camera_array(tmp_path / "camera_array.toml")
    for name, camera in cameras.items():
        assert camera_to_dict(again[name]) == camera_to_dict(camera)


# A simulated board seen by two known cameras with known distortion.


def _looking_at(
    matrix: np.ndarray, distortions: list[float], centre_m: list[float], target_m: list[float]
) -> LensCamera:
    """A 1280x720 camera at `centre_m` looking at `target_m` (image y down)."""
    z = np.subtract(target_m, centre_m) / np.linalg.norm(np.subtract(target_m, centre_m))
    x = np.cross([0.0, 1.0, 0.0], z)
    x /= np.linalg.norm(x)
    rotation = np.stack([x, np.cross(z, x), z])
    return LensCamera(
        matrix, np.array(distortions), (1280, 720), rotation, -rotation @ np.array(centre_m)
    )


TRUE_CAMERAS = {
    "0": LensCamera(
        np.array([[900.0, 0, 630], [0, 905, 370], [0, 0, 1]]),
        np.array([-0.3, 0.1, 0.001, -0.001, 0.0]),
        (1280, 720),
    ),
    "1": _looking_at(
        np.array([[760.0, 0, 640], [0, 762, 360], [0, 0, 1]]),
        [0.08, -0.15, 0.0, 0.002, 0.0],
        [0.3, 0.02, 0.05],
        [0.0, 0.0, 0.8],
    ),
}
VOLUME_M = ([-0.3, -0.2, 0.6], [0.3, 0.2, 1.0])  # where the simulated board's centre lies


def _simulated_views(
    noise_px: float, count: int = 40, seed: int = 7
) -> list[dict[str, np.ndarray]]:
    """Views of BOARD at random poses in front of both cameras, pixels with Gaussian noise;
    corners outside a camera's image are NaN."""
    rng = np.random.default_rng(seed)
    corners = BOARD.corners_m - BOARD.corners_m.mean(axis=0)
    views = []
    for _ in range(count):
        tilt = Rotation.from_euler("xyz", rng.uniform(-30, 30, 3), degrees=True)
        rotation = (tilt * Rotation.from_euler("x", 180, degrees=True)).as_matrix()
        points = corners @ rotation.T + rng.uniform(*VOLUME_M)
        view = {}
        for name, camera in TRUE_CAMERAS.items():
            pixels = camera.pixels_from_points(points) + rng.normal(0, noise_px, (len(points), 2))
            inside = np.all((pixels >= 0) & (pixels < camera.size_px), axis=1)
            view[name] = np.where(inside[:, None], pixels, np.nan)
        views.append(view)
    return views


def test_simulated_calibration_recovers_the_cameras():
    calibration = calibrate_board(BOARD, _simulated_views(0.1), SIZES)
    for name, truth in TRUE_CAMERAS.items():
        fitted = calibration.cameras[name]
        assert calibration.rms_px[name] < 0.15
        np.testing.assert_allclose(fitted.matrix, truth.matrix, rtol=0.01, atol=0.5)
        np.testing.assert_allclose(fitted.distortions[:2], truth.distortions[:2], atol=0.02)
        np.testing.assert_allclose(fitted.translation_m, truth.translation_m, atol=0.003)
        angle = Rotation.from_matrix(fitted.rotation @ truth.rotation.T).magnitude()
        assert np.degrees(angle) < 0.2
    # fresh views' corners triangulated through the fitted cameras keep the board's geometry
    # about as well as through the true cameras (whose error is the pixel noise's alone)
    fresh = _simulated_views(0.1, seed=8)
    errors, views = shared_view_errors(BOARD, calibration.cameras, fresh)
    floor, _ = shared_view_errors(BOARD, TRUE_CAMERAS, fresh)
    assert views > 20 and _rms(errors) < 1.2 * _rms(floor) < 0.0003


def _moving_board_pixels(
    times_s: np.ndarray, camera: LensCamera, noise_px: float, seed: int
) -> np.ndarray:
    """Corner pixels [frames, corners, 2] of BOARD moving smoothly (about 0.15 m/s, 20 deg/s)
    in front of the cameras, seen by `camera` at `times_s`."""
    rng = np.random.default_rng(seed)
    corners = BOARD.corners_m - BOARD.corners_m.mean(axis=0)
    pixels = []
    for t in times_s:
        angles = 30 * np.sin([0.7 * t, 0.5 * t + 1, 0.3 * t])
        rotation = Rotation.from_euler("xyz", angles, degrees=True) * Rotation.from_euler(
            "x", 180, degrees=True
        )
        centre = [0.22 * np.sin(0.6 * t), 0.12 * np.sin(0.9 * t), 0.8 + 0.15 * np.sin(0.4 * t)]
        points = rotation.apply(corners) + centre
        pixels.append(camera.pixels_from_points(points) + rng.normal(0, noise_px, (12, 2)))
    return np.stack(pixels)


def test_simulated_time_offset_is_recovered():
    frames = np.arange(24) / 6.0
    exposures = {"0": frames, "1": frames + 0.05}  # the second camera exposes 0.05 s later
    pixels = {
        name: _moving_board_pixels(exposures[name], TRUE_CAMERAS[name], 0.1, seed)
        for seed, name in enumerate(SIZES)
    }
    stamps = {"0": frames, "1": exposures["1"] + 0.08}  # and stamps its frames 0.08 s late
    found = estimate_time_offset(BOARD, pixels, stamps, SIZES, MAX_OFFSET_S)
    assert found == pytest.approx(-0.08, abs=0.01)


def test_distorted_pixels_match_opencv():
    camera = TRUE_CAMERAS["0"]
    points = np.random.default_rng(3).uniform([-0.3, -0.2, 0.5], [0.3, 0.2, 1.0], (50, 3))
    k = camera.matrix
    intrinsics = np.concatenate([[k[0, 0], k[1, 1], k[0, 2], k[1, 2]], camera.distortions])
    np.testing.assert_allclose(
        distorted_pixels(intrinsics, points), camera.pixels_from_points(points), atol=1e-6
    )


def test_triangulation_removes_the_distortion():
    points = np.random.default_rng(4).uniform([-0.2, -0.15, 0.6], [0.3, 0.15, 1.0], (30, 3))
    cameras = list(TRUE_CAMERAS.values())
    pixels = [camera.pixels_from_points(points) for camera in cameras]
    pixels[1][0] = np.nan  # a point one camera missed cannot be triangulated
    found = points_from_pixels(cameras, pixels)
    assert np.all(np.isnan(found[0]))
    np.testing.assert_allclose(found[1:], points[1:], atol=1e-6)


def test_frames_pair_by_time_and_pixels_interpolate():
    times_a = np.array([0.0, 0.1, 0.2, 0.3])
    times_b = np.array([0.02, 0.13, 0.5])
    assert paired_frames(times_a, times_b, 0.04).tolist() == [[0, 0], [1, 1]]
    pixels = np.array([[[0.0, 0.0]], [[10.0, 20.0]], [[np.nan, np.nan]]])
    moved = pixels_at_times(np.array([0.0, 1.0, 2.0]), pixels, np.array([0.25, 1.5, 3.0]))
    np.testing.assert_allclose(moved[0], [[2.5, 5.0]])
    assert np.all(np.isnan(moved[1:]))


def test_views_from_recording_keep_unpaired_frames_alone():
    pixels = {"a": np.zeros((3, 12, 2)), "b": np.ones((2, 12, 2))}
    times = {"a": np.array([0.0, 1.0, 2.0]), "b": np.array([0.01, 5.0])}
    views, pairs = views_from_recording(pixels, times, 0.1, interpolate=False)
    assert pairs.tolist() == [[0, 0]]
    assert [sorted(view) for view in views] == [["a", "b"], ["a"], ["a"], ["b"]]


# Bad input.


def test_board_file_missing_a_field_names_file_and_field(tmp_path):
    file = tmp_path / "board.toml"
    file.write_text('columns = 4\nrows = 5\nmarker_fraction = 0.75\ndictionary = "DICT_4X4_50"\n')
    with pytest.raises(DataFileError, match=r"board\.toml: missing field 'square_size_m'"):
        read_board(file)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"dictionary": "DICT_9X9_1"}, "field 'dictionary': expected an OpenCV predefined"),
        ({"columns": "four"}, "field 'columns': expected int"),
        ({"marker_fraction": 1.5}, "0 < marker_fraction < 1"),
        ({"inverted": "yes"}, "field 'inverted': expected true or false"),
    ],
)
def test_board_fields_are_checked(change, message):
    fields = {
        "columns": 4,
        "rows": 5,
        "square_size_m": 0.054,
        "marker_fraction": 0.75,
        "dictionary": "DICT_4X4_1000",
    }
    with pytest.raises(DataFileError, match=message):
        board_from_mapping(fields | change, "board.toml")


def test_video_without_the_board_is_refused(tmp_path):
    video = tmp_path / "cam0.mp4"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), 6, (160, 120))
    for _ in range(3):
        writer.write(np.full((120, 160, 3), 128, np.uint8))
    writer.release()
    with pytest.raises(CalibrationInputError, match=r"cam0\.mp4: no frame of 3 shows 4 or more"):
        detect_corners(BOARD, video)


def test_too_few_views_to_calibrate_are_refused():
    views = _simulated_views(0.0, count=4)
    with pytest.raises(CalibrationInputError, match="in 4 views; 5 or more are needed"):
        calibrate_board(BOARD, views, SIZES)


def test_views_no_camera_pair_shares_are_refused():
    views = [{"0": view["0"]} for view in _simulated_views(0.0, 8)]
    views += [{"1": view["1"]} for view in _simulated_views(0.0, 8)]
    with pytest.raises(CalibrationInputError, match="no view the reference camera also sees"):
        calibrate_board(BOARD, views, SIZES)


def test_bad_timestamps_and_camera_files_are_refused(tmp_path):
    stamps = tmp_path / "timestamps.csv"
    stamps.write_text("sync_index,frame_time\n0,0.1\n")
    with pytest.raises(DataFileError, match=r"expected a header .* missing cam_id"):
        read_timestamps(stamps)
    stamps.write_text("sync_index,cam_id,frame_time\n0,0,soon\n")
    with pytest.raises(DataFileError, match="line 2: expected an integer sync_index"):
        read_timestamps(stamps)
    stamps.write_text("sync_index,cam_id,frame_time\n0,0,2.0\n1,0,1.0\n")
    with pytest.raises(DataFileError, match="frame_time does not increase with sync_index"):
        read_timestamps(stamps)
    with pytest.raises(DataFileError, match="expected one per video frame"):
        check_frame_times(np.zeros(3), np.zeros((4, 12, 2)), "0")
    with pytest.raises(DataFileError, match="missing field 'distortions'"):
        camera_from_dict({"size": [640, 480], "matrix": np.eye(3).tolist()})
