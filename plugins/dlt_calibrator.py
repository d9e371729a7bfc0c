"""Calibrator `dlt`: cameras and robot frames from the robots' hand-marker grids.

Each robot rests its hand marker at the points of a grid; robot.csv gives the positions it
reports, and the marker's pixel at each grid point is the median over its rest frames of the
blob detector the tracker uses. The reference robot's grid calibrates every camera (DLT,
Hartley-normalised linear least squares, then refined). Every other robot's grid, seen by
the same cameras, gives its transform to the reference frame (Kabsch on triangulated vs
reported positions), and a joint refinement of all cameras and transforms follows.

With `lens_distortion`, each camera's Brown-Conrady distortion is fitted jointly with its
DLT on the reference grid, and kept only when it lowers the leave-one-out error
(`calibrate.calibrate_choosing_lens`); the quality's `lens_model` says which was kept.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Callable, Mapping

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from workbench.api import (
    Calibration,
    CameraCalibration,
    Parameter,
    Progress,
    RobotCalibration,
    Scene,
    SceneError,
    StageImplementation,
    hookimpl,
)
from workbench.geometry import transform_from_rotation_translation, transform_points
from workbench.vision import dlt
from workbench.vision.blobs import COLOUR_PARAMETERS, ColourMatch
from workbench.vision.calibrate import (
    calibrate_cameras,
    calibrate_choosing_lens,
    calibration_quality,
    triangulate,
)
from workbench.vision.colour import WhiteBalance, white_balance_of_frames
from workbench.vision.dlt import CalibrationInputError
from workbench.vision.grid import (
    GRID_PARAMETERS,
    FittedGrid,
    GridObserver,
    fit_robot,
    grid_error,
)
from workbench.vision.sync import offsets_of_recording, offsets_to_extras

WORKBENCH_HOOK_API = 1
OUTLIER_FACTOR = 4.0  # a grid point reprojecting this many times the median error is dropped,
OUTLIER_FLOOR_PX = 1.0  # when it is also more than this far off


class DltCalibrator:
    """The `dlt` calibrator."""

    def __init__(
        self,
        refine: bool,
        hue_tolerance_deg: float,
        min_saturation: float,
        min_value: float,
        min_area_px: int,
        static_tolerance_px: float,
        lens_distortion: bool,
        start_offsets: bool,
        colour_frames: int,
        neutral_gain_tolerance: float,
    ) -> None:
        self.refine = refine
        self.lens_distortion = lens_distortion
        self.start_offsets = start_offsets
        self.min_area_px = min_area_px
        self.colour_frames = colour_frames
        self.neutral_gain_tolerance = neutral_gain_tolerance
        self.colour_tolerances = {
            "hue_tolerance_deg": hue_tolerance_deg,
            "min_saturation": min_saturation,
            "min_value": min_value,
        }
        self.observer = GridObserver(min_area_px, static_tolerance_px)

    def calibrate(self, scene: Scene, progress: Progress) -> Calibration:
        """Calibrate every camera and robot of the scene."""
        if scene.demonstrated_at_a_bench:
            raise SceneError(
                scene.root / "scene.toml",
                "the demonstrations were filmed at a separate bench, whose cameras must be "
                "calibrated in the bench's own frame; the `dlt` calibrator calibrates cameras in "
                "the reference robot's frame, from its hand marker, so it cannot calibrate them. "
                "Calibrate the bench's cameras, put that calibration.json in the run folder "
                "beside the tracks (`workbench track SCENE --out RUN` writes them), then go on "
                "with `workbench reconstruct RUN`",
                field="demonstration",
            )
        colour = ColourMatch.from_rgb(scene.calibration_marker.color_rgb, **self.colour_tolerances)
        balances = self._white_balances(scene)
        grids = {
            robot: self.observer.observe(recording, colour, progress, balances)
            for robot, recording in scene.calibrations.items()
        }
        reference = scene.reference_robot
        cameras, loo = self._reference_cameras(grids, reference)
        transforms = {reference: np.eye(4)}
        for robot, grid in grids.items():
            if robot != reference:
                grids[robot] = without_outliers(grid, lambda g: (cameras, fit_robot(cameras, g)))
                transforms[robot] = fit_robot(cameras, grids[robot])
        if len(grids) > 1 and self.refine:
            cameras, transforms = refine_jointly(cameras, transforms, grids, reference)
        calibration = self._assemble(scene, cameras, transforms, grids, loo)
        if self.start_offsets:
            recording = scene.calibrations[reference]
            offsets = offsets_of_recording(recording, colour, scene.fps, self.min_area_px)
            calibration.quality.extras.update(offsets_to_extras(offsets))
        return calibration

    def _white_balances(self, scene: Scene) -> dict[str, WhiteBalance]:
        """Each camera's white balance, fitted by the blobs of the scene's known colours (the
        object's, the hand's and the calibration marker's; one colour alone would fix only a
        ratio of the gains) in `colour_frames` frames spread over each calibration recording
        (the marker under the light of every grid point) and the first `colour_frames` of each
        demonstration."""
        known = [
            *(marker.color_rgb for marker in (*scene.object.markers, *scene.hand_markers)),
            scene.calibration_marker.color_rgb,
        ]
        return {
            camera: white_balance_of_frames(
                self._colour_samples(scene, camera),
                known,
                self.min_area_px,
                self.neutral_gain_tolerance,
            )
            for camera in scene.camera_names
        }

    def _colour_samples(self, scene: Scene, camera: str) -> list[np.ndarray]:
        """A camera's frames the white balance is fitted from (see `_white_balances`)."""
        samples = []
        for recording in scene.calibrations.values():
            step = max(1, recording.frame_count // self.colour_frames)
            samples += itertools.islice(recording.videos[camera].frames(), 0, None, step)
        for recording in scene.demonstrations.values():
            samples += itertools.islice(recording.videos[camera].frames(), self.colour_frames)
        return samples

    def _reference_cameras(
        self, grids: dict[str, FittedGrid], reference: str
    ) -> tuple[dict[str, CameraCalibration], dict[str, np.ndarray]]:
        """The cameras from the reference grid, its outliers left out (the grid replaced in
        `grids`), and the lens models' leave-one-out errors. Outliers are found through the
        plain DLT, and again through the distorting model when that one is chosen (a plain DLT
        of a distorting lens misses most at the grid's edges)."""
        observed = grids[reference]
        for lens in (False, True):
            grid = without_outliers(
                observed, lambda g, lens=lens: (self._cameras(g, lens), np.eye(4))
            )
            grids[reference] = grid
            if not self.lens_distortion:
                return self._cameras(grid), {}
            try:
                cameras, loo = calibrate_choosing_lens(grid.points_m, grid.pixels_px, self.refine)
            except CalibrationInputError as error:
                raise grid_error(grid, str(error)) from None
            if lens or all(camera.distortion is None for camera in cameras.values()):
                break
        return cameras, loo

    def _cameras(self, grid: FittedGrid, lens: bool = False) -> dict[str, CameraCalibration]:
        """The cameras calibrated on the grid; a grid that cannot determine them (too few
        points, or flat) is an error naming its robot.csv and what to check."""
        try:
            return calibrate_cameras(grid.points_m, grid.pixels_px, self.refine, lens)
        except CalibrationInputError as error:
            raise grid_error(grid, str(error)) from None

    def _assemble(
        self,
        scene: Scene,
        cameras: dict[str, CameraCalibration],
        transforms: dict[str, np.ndarray],
        grids: Mapping[str, FittedGrid],
        loo_by_model: Mapping[str, np.ndarray],
    ) -> Calibration:
        reference = grids[scene.reference_robot]
        sizes = {
            name: video.size_px
            for name, video in scene.calibrations[scene.reference_robot].videos.items()
        }
        quality = calibration_quality(
            reference.points_m, reference.pixels_px, cameras, sizes, self.refine, loo_by_model
        )
        robots = {}
        for robot, grid in grids.items():
            in_reference = transform_points(transforms[robot], grid.points_m)
            errors = np.linalg.norm(triangulate(cameras, grid.pixels_px) - in_reference, axis=-1)
            rms = float(np.sqrt(np.mean(errors**2)))
            robots[robot] = RobotCalibration(transforms[robot], rms)
            quality.extras[f"{robot}.grid_rms_mm"] = 1000.0 * rms
            quality.extras[f"{robot}.grid_points"] = float(len(grid.points_m))
        notes = [note for grid in grids.values() for note in grid.notes]
        quality.warnings = notes + quality.warnings
        observed = {robot: grid.observed for robot, grid in grids.items()}
        return Calibration(scene.reference_robot, cameras, robots, quality, observed)


def reprojection_errors(
    cameras: Mapping[str, CameraCalibration], T_ref_from_robot: np.ndarray, grid: FittedGrid
) -> np.ndarray:
    """Largest reprojection error (px) over the cameras of each grid point [G]."""
    points = transform_points(T_ref_from_robot, grid.points_m)
    return np.max(
        [
            np.linalg.norm(
                dlt.pixels_from_points(cameras[camera].dlt, points, cameras[camera].distortion)
                - pixels,
                axis=-1,
            )
            for camera, pixels in grid.pixels_px.items()
        ],
        axis=0,
    )


def without_outliers(
    grid: FittedGrid,
    fit: Callable[[FittedGrid], tuple[Mapping[str, CameraCalibration], np.ndarray]],
) -> FittedGrid:
    """The grid less the points that reproject far worse than the others (a partly hidden
    marker's centroid is off), each with a note. `fit` gives the cameras and the robot's
    transform for a grid; it is redone after each of up to three rounds."""
    for _ in range(3):
        errors = reprojection_errors(*fit(grid), grid)
        limit = max(OUTLIER_FLOOR_PX, OUTLIER_FACTOR * float(np.median(errors)))
        bad = errors > limit
        if not bad.any() or len(grid.points_m) - bad.sum() < 2 * dlt.MIN_POINTS:
            return grid
        notes = [
            f"robot '{grid.robot}': grid point at {grid.points_m[index].round(4).tolist()} m left "
            f"out: it reprojects {errors[index]:.2f} px off (limit {limit:.2f} px); the marker "
            "is probably partly hidden"
            for index in np.flatnonzero(bad)
        ]
        grid = dataclasses.replace(
            grid,
            points_m=grid.points_m[~bad],
            pixels_px={camera: pixels[~bad] for camera, pixels in grid.pixels_px.items()},
            notes=grid.notes + notes,
        )
    return grid


def refine_jointly(
    cameras: dict[str, CameraCalibration],
    transforms: dict[str, np.ndarray],
    grids: Mapping[str, FittedGrid],
    reference: str,
) -> tuple[dict[str, CameraCalibration], dict[str, np.ndarray]]:
    """Refine every camera's DLT and every robot's transform together by reprojection error
    (each camera's distortion kept as it is)."""
    names = list(cameras)
    lenses = [cameras[name].distortion for name in names]
    others = [robot for robot in grids if robot != reference]

    def unpack(x: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        dlts = x[: 11 * len(names)].reshape(len(names), 11)
        poses = x[11 * len(names) :].reshape(len(others), 6)
        found = {reference: np.eye(4)}
        for robot, pose in zip(others, poses, strict=True):
            rotation = Rotation.from_rotvec(pose[:3]).as_matrix()
            found[robot] = transform_from_rotation_translation(rotation, pose[3:])
        return dlts, found

    def residuals(x: np.ndarray) -> np.ndarray:
        dlts, found = unpack(x)
        parts = []
        for robot, grid in grids.items():
            points = transform_points(found[robot], grid.points_m)
            for index, camera in enumerate(names):
                reprojected = dlt.pixels_from_points(dlts[index], points, lenses[index])
                parts.append((reprojected - grid.pixels_px[camera]).ravel())
        return np.concatenate(parts)

    start = [cameras[name].dlt for name in names]
    for robot in others:
        start.append(Rotation.from_matrix(transforms[robot][:3, :3]).as_rotvec())
        start.append(transforms[robot][:3, 3])
    solution = least_squares(residuals, np.concatenate(start), x_scale="jac").x
    dlts, found = unpack(solution)
    refined = {}
    for index, name in enumerate(names):
        errors = []
        for robot, grid in grids.items():
            points = transform_points(found[robot], grid.points_m)
            reprojected = dlt.pixels_from_points(dlts[index], points, lenses[index])
            errors.append(reprojected - grid.pixels_px[name])
        stacked = np.concatenate(errors)
        rms = float(np.sqrt(np.mean(np.sum(stacked**2, axis=-1))))
        refined[name] = CameraCalibration(dlts[index], rms, len(stacked), lenses[index])
    return refined, found


PARAMETERS = (
    Parameter("refine", True, "", "refine the linear DLT by least squares on reprojection error"),
    *COLOUR_PARAMETERS,
    *GRID_PARAMETERS,
    Parameter(
        "lens_distortion",
        True,
        "",
        "fit each camera's lens distortion with its DLT; kept only when it lowers the "
        "leave-one-out error",
    ),
    Parameter(
        "start_offsets",
        True,
        "",
        "estimate each camera's start offset from the calibration recording's timestamps or "
        "its marker's moves (the reconstruction pairs the cameras' pixels by them)",
    ),
    Parameter(
        "colour_frames",
        10,
        "frames",
        "frames of each recording whose blobs fit each camera's white balance",
        low=1,
    ),
    Parameter(
        "neutral_gain_tolerance",
        0.08,
        "",
        "white-balance gains within this fraction of 1 are taken as 1",
        low=0,
    ),
)


DESCRIPTION = "DLT cameras from the robots' hand-marker grids, Kabsch robot frames"


@hookimpl
def workbench_calibrators() -> list[StageImplementation]:
    return [StageImplementation("dlt", DltCalibrator, DESCRIPTION, PARAMETERS)]
