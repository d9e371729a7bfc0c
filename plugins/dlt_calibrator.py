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
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from workbench.api import (
    Calibration,
    CalibrationRecording,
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
from workbench.geometry import kabsch, transform_from_rotation_translation, transform_points
from workbench.vision import dlt
from workbench.vision.blobs import COLOUR_PARAMETERS, Blob, ColourMatch, find_blobs, hsv_from_rgb
from workbench.vision.calibrate import (
    calibrate_cameras,
    calibrate_choosing_lens,
    calibration_quality,
    triangulate,
)
from workbench.vision.dlt import CalibrationInputError

WORKBENCH_HOOK_API = 1
MERGED_AREA_RATIO = 1.6  # a marker blob this much larger than usual has merged with another
OUTLIER_FACTOR = 4.0  # a grid point reprojecting this many times the median error is dropped,
OUTLIER_FLOOR_PX = 1.0  # when it is also more than this far off
MIN_ROBOT_POINTS = 3  # a robot's frame is fitted to this many grid points or more
COLLINEAR_RATIO = 0.02  # ... whose second spread is at least this fraction of the first


@dataclass(frozen=True)
class FittedGrid:
    """The points of a robot's grid the fit uses: reported positions [G', 3] (its frame, m)
    and median pixels per camera, every one seen; `notes` name the points left out, and
    `observed` keeps every grid point as seen (saved in calibration.json). `source` is the
    robot.csv the positions come from."""

    robot: str
    source: Path
    points_m: np.ndarray
    pixels_px: dict[str, np.ndarray]
    notes: list[str]
    observed: GridObservation


def grid_points(recording: CalibrationRecording) -> list[np.ndarray]:
    """Rest frames grouped into grid points: runs of consecutive rows with one position."""
    frames, positions = recording.robot_points.frames, recording.robot_points.positions_m
    groups: list[list[int]] = []
    for row in range(len(frames)):
        same = row > 0 and np.allclose(positions[row], positions[row - 1], atol=1e-7)
        if same and frames[row] == frames[row - 1] + 1:
            groups[-1].append(row)
        else:
            groups.append([row])
    return [np.array(group) for group in groups]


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
    ) -> None:
        self.refine = refine
        self.lens_distortion = lens_distortion
        self.colour_tolerances = {
            "hue_tolerance_deg": hue_tolerance_deg,
            "min_saturation": min_saturation,
            "min_value": min_value,
        }
        self.min_area_px = min_area_px
        self.static_tolerance_px = static_tolerance_px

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
        grids = {
            robot: self.observe(recording, colour, progress)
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
        return self._assemble(scene, cameras, transforms, grids, loo)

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

    def observe(
        self, recording: CalibrationRecording, colour: ColourMatch, progress: Progress
    ) -> FittedGrid:
        """The median marker pixel of every grid point in every camera.

        A rest frame where the marker is hidden, or where its blob has merged with another
        (much larger than usual), is not used; a grid point left without any rest frame in
        some camera is dropped with a note. A camera that misses the marker in half of the
        rest frames or more is an error: a wrong colour, or the marker out of view.
        """
        groups = grid_points(recording)
        rest_frames = recording.robot_points.frames
        pixels: dict[str, np.ndarray] = {}
        reasons: dict[int, list[str]] = {}
        for camera, video in recording.videos.items():
            blobs = self._blobs_at(
                video.frames(),
                set(rest_frames.tolist()),
                colour,
                progress,
                f"calibration marker, {recording.name}, {camera}",
            )
            chosen, areas = self._moving_marker(blobs, rest_frames, groups)
            found = np.isfinite(areas)
            if found.mean() <= 0.5:
                first = int(np.flatnonzero(~found)[0])
                raise CalibrationInputError(
                    f"{video.path}: the calibration marker is not found in {int((~found).sum())} "
                    f"of {len(found)} rest frames of camera '{camera}' (first: frame "
                    f"{int(rest_frames[first])}, robot.csv row {first + 2}); check the marker "
                    "colour in scene.toml and that the marker is in view"
                )
            clean = found & (areas <= MERGED_AREA_RATIO * np.nanmedian(areas))
            pixels[camera] = np.full((len(groups), 2), np.nan)
            for index, group in enumerate(groups):
                if clean[group].any():
                    pixels[camera][index] = np.median(chosen[group[clean[group]]], axis=0)
                else:
                    why = "merges with another blob" if found[group].any() else "is hidden"
                    reasons.setdefault(index, []).append(f"{why} in {camera}")
        points = np.stack([recording.robot_points.positions_m[group[0]] for group in groups])
        usable = np.array([index not in reasons for index in range(len(groups))])
        notes = [
            f"robot '{recording.name}': grid point {index} at {points[index].round(4).tolist()} m "
            f"left out: the marker {' and '.join(reasons[index])}"
            for index in sorted(reasons)
        ]
        frames = np.array([rest_frames[group[len(group) // 2]] for group in groups])
        return FittedGrid(
            recording.name,
            recording.folder / "robot.csv",
            points[usable],
            {camera: found[usable] for camera, found in pixels.items()},
            notes,
            GridObservation(points, pixels, frames),
        )

    def _blobs_at(
        self, frames, wanted: set[int], colour: ColourMatch, progress: Progress, label: str
    ) -> dict[int, list[Blob]]:
        found = {}
        last = max(wanted)
        for index, frame in enumerate(frames):
            if index in wanted:
                found[index] = find_blobs(hsv_from_rgb(frame), colour, self.min_area_px)
                progress(label, len(found), len(wanted))
            if index >= last:
                break
        return found

    def _moving_marker(
        self, blobs: dict[int, list[Blob]], rest_frames: np.ndarray, groups: list[np.ndarray]
    ) -> tuple[np.ndarray, np.ndarray]:
        """Pixel and area, per rest frame, of the largest blob that moves with the grid (NaN
        where there is none). Static blobs, such as another robot's marker, stay at one pixel
        over most grid points and are left out."""
        representative = [blobs[int(rest_frames[group[0]])] for group in groups]

        def is_static(blob: Blob) -> bool:
            near = sum(
                any(
                    np.hypot(other.u - blob.u, other.v - blob.v) < self.static_tolerance_px
                    for other in found
                )
                for found in representative
            )
            return len(groups) >= 4 and near > len(groups) / 2

        chosen, areas = np.full((len(rest_frames), 2), np.nan), np.full(len(rest_frames), np.nan)
        for row, frame in enumerate(rest_frames):
            moving = [blob for blob in blobs[int(frame)] if not is_static(blob)]
            if moving:
                chosen[row] = [moving[0].u, moving[0].v]
                areas[row] = moving[0].area_px
        return chosen, areas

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


def grid_error(grid: FittedGrid, problem: str) -> CalibrationInputError:
    """The error for a grid that cannot calibrate: its robot.csv, how many points were usable,
    the `problem` and what to check."""
    total = len(grid.observed.points_m)
    return CalibrationInputError(
        f"{grid.source}: robot '{grid.robot}', {len(grid.points_m)} of its {total} grid points "
        f"usable: {problem}; check the grid in robot.csv (a 3x3x3 grid of 27 points is best) "
        "and that every camera sees the marker at each point"
        + (f" ({len(grid.notes)} left out, e.g. {grid.notes[0]})" if grid.notes else "")
    )


def fit_robot(cameras: Mapping[str, CameraCalibration], grid: FittedGrid) -> np.ndarray:
    """T_ref_from_robot: the Kabsch fit of the reported grid to the triangulated one, from
    three points or more not on one line."""
    points = grid.points_m
    spread = np.linalg.svd(points - points.mean(axis=0), compute_uv=False) if len(points) else []
    if len(points) < MIN_ROBOT_POINTS or spread[1] <= COLLINEAR_RATIO * spread[0]:
        raise grid_error(
            grid,
            f"its frame needs at least {MIN_ROBOT_POINTS} grid points not on one line",
        )
    rotation, translation = kabsch(grid.points_m, triangulate(cameras, grid.pixels_px))
    return transform_from_rotation_translation(rotation, translation)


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
    Parameter("min_area_px", 4, "px", "smallest blob taken for the marker (pixel count)", low=1),
    Parameter(
        "static_tolerance_px",
        2.0,
        "px",
        "a blob this close to one place at most grid points is static (another robot's "
        "marker) and left out",
        above=0,
    ),
    Parameter(
        "lens_distortion",
        True,
        "",
        "fit each camera's lens distortion with its DLT; kept only when it lowers the "
        "leave-one-out error",
    ),
)


DESCRIPTION = "DLT cameras from the robots' hand-marker grids, Kabsch robot frames"


@hookimpl
def workbench_calibrators() -> list[StageImplementation]:
    return [StageImplementation("dlt", DltCalibrator, DESCRIPTION, PARAMETERS)]
