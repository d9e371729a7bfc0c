"""Calibrator `charuco`: cameras with lens distortion from a ChArUco board recording.

The board's corners are found in every frame of `calibration/board/` (OpenCV's aruco
module); frames are paired by their capture times (`timestamps.csv`, else frame index over
`cameras.fps`; the parameters count frames of the median interval), the second camera's
time offset estimated; each camera's intrinsics and
distortion and the cameras' relative pose come from the joint least-squares refinement over
all views (`workbench.vision.board_recording`), in metres by the board's square size.

The cameras are tied to the reference robot (`[calibration.board] tie`) by its hand-marker
grid (`grid`: the marker's pixels at the grid points of its calibration recording,
triangulated by the board-calibrated cameras, Kabsch-fitted to the positions the robot
reported; every other robot's grid gives its transform alike) or by the board lying at a
documented pose in the robot's frame in one frame of the first camera's video (`pose`).
The result is the `calibration.json` every later stage reads: per camera the DLT of
K [R | t] and its distortion.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import cv2
import numpy as np

from workbench.api import (
    Calibration,
    CalibrationQuality,
    CameraCalibration,
    GridObservation,
    Parameter,
    Progress,
    RobotCalibration,
    Scene,
    SceneError,
    StageImplementation,
    hookimpl,
)
from workbench.geometry import transform_from_rotation_translation, transform_points
from workbench.vision.blobs import COLOUR_PARAMETERS, ColourMatch
from workbench.vision.board_recording import (
    RecordingCalibration,
    calibrate_recording,
    shared_view_errors,
)
from workbench.vision.calibrate import BROWN_CONRADY
from workbench.vision.charuco import Board, detect_corners
from workbench.vision.dlt import CalibrationInputError
from workbench.vision.grid import GRID_PARAMETERS, FittedGrid, GridObserver, fit_robot_to
from workbench.vision.lens import LensCamera, calibration_from_lens, points_from_pixels

WORKBENCH_HOOK_API = 1
MIN_POSE_CORNERS = 6  # corners the first camera must see in the pose frame


class Tie(NamedTuple):
    """How the cameras' frame (the first camera's) sits in the reference robot's:
    T_first_from_ref, each robot's calibration, the grids observed, figures and warnings
    (grid points left out)."""

    T_first_from_ref: np.ndarray
    robots: dict[str, RobotCalibration]
    grids: dict[str, GridObservation]
    extras: dict[str, float]
    warnings: list[str]


class CharucoCalibrator:
    """The `charuco` calibrator."""

    def __init__(
        self,
        max_skew_frames: float,
        max_offset_frames: float,
        hue_tolerance_deg: float,
        min_saturation: float,
        min_value: float,
        min_area_px: int,
        static_tolerance_px: float,
    ) -> None:
        self.max_skew_frames = max_skew_frames
        self.max_offset_frames = max_offset_frames
        self.colour_tolerances = {
            "hue_tolerance_deg": hue_tolerance_deg,
            "min_saturation": min_saturation,
            "min_value": min_value,
        }
        self.observer = GridObserver(min_area_px, static_tolerance_px)

    def calibrate(self, scene: Scene, progress: Progress) -> Calibration:
        """Calibrate the scene's two cameras on its board recording, in the reference
        robot's frame."""
        check_scene(scene)
        result, pixels = self._calibrated(scene, progress)
        if scene.board.tie == "pose":
            tie = pose_tie(scene, result, pixels)
        else:
            tie = self._grid_tie(scene, result, progress)
        return assemble(scene.reference_robot, scene.board.board, result, tie)

    def _grid_tie(self, scene: Scene, result: RecordingCalibration, progress: Progress) -> Tie:
        """The tie by the robots' grids: each robot's frame Kabsch-fitted, in the first
        camera's frame, to its grid triangulated by the board-calibrated cameras."""
        colour = ColourMatch.from_rgb(scene.calibration_marker.color_rgb, **self.colour_tolerances)
        cameras = result.calibration.cameras
        transforms, rms, grids, extras, notes = {}, {}, {}, {}, []
        for robot, recording in scene.calibrations.items():
            grid = self.observer.observe(recording, colour, progress)
            if robot == scene.reference_robot:
                grid = first_points(grid, scene.board.grid_points)
            transforms[robot], rms[robot] = fit_to_cameras(cameras, grid)
            grids[robot] = grid.observed
            notes += grid.notes
            extras[f"{robot}.grid_rms_mm"] = 1000.0 * rms[robot]
            extras[f"{robot}.grid_points"] = float(len(grid.points_m))
        T_first_from_ref = transforms[scene.reference_robot]
        robots = {
            robot: RobotCalibration(np.linalg.inv(T_first_from_ref) @ transform, rms[robot])
            for robot, transform in transforms.items()
        }
        return Tie(T_first_from_ref, robots, grids, extras, notes)

    def _calibrated(
        self, scene: Scene, progress: Progress
    ) -> tuple[RecordingCalibration, dict[str, np.ndarray]]:
        """The board calibration of the scene's board recording, in the first camera's
        frame, and the corner pixels [frames, corners, 2] found per camera."""
        recording = scene.board_recording
        pixels = {}
        for index, (camera, video) in enumerate(recording.videos.items()):
            progress("board corners", index, len(recording.videos))
            pixels[camera] = detect_corners(scene.board.board, video)
        times = recording.times_s or {
            camera: np.arange(recording.frame_count) / scene.fps for camera in pixels
        }
        steps = np.diff(times[scene.camera_names[0]])
        interval_s = float(np.median(steps)) if len(steps) else 1.0 / scene.fps
        sizes = {camera: tuple(video.size_px) for camera, video in recording.videos.items()}
        progress("board calibration", 0, 1)
        result = calibrate_recording(
            scene.board.board,
            pixels,
            times,
            sizes,
            self.max_skew_frames * interval_s,
            self.max_offset_frames * interval_s,
        )
        return result, pixels


def first_points(grid: FittedGrid, count: int | None) -> FittedGrid:
    """The grid's first `count` usable points (None: all)."""
    if count is None:
        return grid
    pixels = {camera: found[:count] for camera, found in grid.pixels_px.items()}
    return dataclasses.replace(grid, points_m=grid.points_m[:count], pixels_px=pixels)


def fit_to_cameras(cameras: dict[str, LensCamera], grid: FittedGrid) -> tuple[np.ndarray, float]:
    """The robot's frame in the cameras' frame (4x4), Kabsch-fitted to its grid triangulated
    by `cameras` (distortion removed), and the fit's RMS (m)."""
    seen = points_from_pixels(
        [cameras[name] for name in grid.pixels_px], list(grid.pixels_px.values())
    )
    transform = fit_robot_to(seen, grid)
    errors = np.linalg.norm(seen - transform_points(transform, grid.points_m), axis=-1)
    return transform, float(np.sqrt(np.mean(errors**2)))


def pose_tie(scene: Scene, result: RecordingCalibration, pixels: dict[str, np.ndarray]) -> Tie:
    """The tie by the board's documented pose in the first camera's `pose_frame`."""
    first, spec = scene.camera_names[0], scene.board
    camera = result.calibration.cameras[first]
    T_first_from_board = board_pose(spec.board, camera, pixels[first], spec.pose_frame, first)
    T_first_from_ref = T_first_from_board @ np.linalg.inv(spec.T_ref_from_board)
    robots = {scene.reference_robot: RobotCalibration(np.eye(4), float("nan"))}
    return Tie(T_first_from_ref, robots, {}, {}, [])


def check_scene(scene: Scene) -> None:
    """Refuse a scene without a board section and recording, of other than two cameras, or
    of several robots to tie by the board's pose."""
    if scene.board is None or scene.board_recording is None:
        raise SceneError(
            scene.root / "scene.toml",
            "the `charuco` calibrator needs a [calibration.board] section (the board and its "
            "pose in the reference robot's frame) and a calibration/board/ recording "
            "(docs/calibration-board.md)",
            field="calibration.board",
        )
    if len(scene.camera_names) != 2:
        raise SceneError(
            scene.root / "scene.toml",
            f"the `charuco` calibrator calibrates two cameras, found {list(scene.camera_names)}",
            field="cameras.names",
        )
    if scene.board.tie == "pose" and len(scene.robots) != 1:
        raise SceneError(
            scene.root / "scene.toml",
            "the board's pose ties the cameras to one robot, found robots "
            f'{sorted(scene.robots)}: tie them by the robots\' grids (tie = "grid")',
            field="calibration.board.tie",
        )


def board_pose(
    board: Board, camera: LensCamera, pixels_px: np.ndarray, frame: int, name: str
) -> np.ndarray:
    """T_camera_from_board (4x4) of the board in one frame of a camera's video (PnP)."""
    if frame >= len(pixels_px):
        raise CalibrationInputError(
            f"[calibration.board] pose_frame: expected a frame of the board video of camera "
            f"'{name}' (0..{len(pixels_px) - 1}), found {frame}"
        )
    seen = np.all(np.isfinite(pixels_px[frame]), axis=-1)
    if seen.sum() < MIN_POSE_CORNERS:
        raise CalibrationInputError(
            f"[calibration.board] pose_frame: camera '{name}' sees {int(seen.sum())} of the "
            f"board's corners in frame {frame}, expected {MIN_POSE_CORNERS} or more: choose "
            "a frame where the board lies at its documented pose in full view"
        )
    _, rvec, tvec = cv2.solvePnP(
        board.corners_m[seen], pixels_px[frame][seen], camera.matrix, camera.distortions
    )
    return transform_from_rotation_translation(cv2.Rodrigues(rvec)[0], tvec.ravel())


def assemble(
    reference: str, board_spec: Board, result: RecordingCalibration, tie: Tie
) -> Calibration:
    """The calibration: each camera re-expressed in the reference robot's frame as a DLT
    and its distortion; the board calibration's figures in the quality (the corner-distance
    errors of the views both cameras see, triangulated, in `extras`)."""
    board = result.calibration
    cameras = {}
    for name, camera in board.cameras.items():
        rotation = camera.rotation @ tie.T_first_from_ref[:3, :3]
        translation = camera.rotation @ tie.T_first_from_ref[:3, 3] + camera.translation_m
        moved = LensCamera(camera.matrix, camera.distortions, camera.size_px, rotation, translation)
        found = calibration_from_lens(moved)
        count = int(
            sum(np.isfinite(view[name][:, 0]).sum() for view in result.views if name in view)
        )
        cameras[name] = CameraCalibration(found.dlt, board.rms_px[name], count, found.distortion)
    errors_m, _ = shared_view_errors(board_spec, board.cameras, result.views)
    extras = {
        "corner_distance_rms_mm": 1000.0 * float(np.sqrt(np.mean(errors_m**2))),
        "corner_distance_max_mm": 1000.0 * float(np.max(errors_m)),
        "time_offset_s": result.offset_s,
        "frame_pairs": float(len(result.pairs)),
        "shared_views": float(board.shared_views),
        **tie.extras,
    }
    extras |= {f"{name}.views": float(count) for name, count in board.views_per_camera.items()}
    quality = CalibrationQuality(
        reprojection_rms_px=dict(board.rms_px),
        warnings=tie.warnings,
        extras=extras,
        lens_model=BROWN_CONRADY,
    )
    return Calibration(reference, cameras, tie.robots, quality, tie.grids)


PARAMETERS = (
    Parameter(
        "max_skew_frames",
        0.5,
        "frames",
        "two cameras' frames further apart in time than this are not paired",
        above=0,
    ),
    Parameter(
        "max_offset_frames",
        1.0,
        "frames",
        "the second camera's time offset is searched within this (0: the stamps as they are)",
        low=0,
    ),
    *COLOUR_PARAMETERS,
    *GRID_PARAMETERS,
)

DESCRIPTION = "cameras with lens distortion from a ChArUco board recording, tied to the robot"


@hookimpl
def workbench_calibrators() -> list[StageImplementation]:
    return [StageImplementation("charuco", CharucoCalibrator, DESCRIPTION, PARAMETERS)]
