"""A robot's hand-marker grid as the cameras see it: the marker's pixel at each rest point.

Each robot rests its hand marker at the points of a grid; robot.csv gives the positions it
reports (`CalibrationRecording.robot_points`). `GridObserver.observe` finds the marker in
every rest frame with the tracker's colour-blob detector and takes the median pixel per grid
point (`FittedGrid`); `fit_robot` fits a robot's frame to the grid triangulated by
calibrated cameras (Kabsch). The `dlt` calibrator calibrates the cameras on such a grid; the
`charuco` calibrator ties board-calibrated cameras to the robot with it.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from workbench.framework.stages import Parameter, Progress
from workbench.geometry import kabsch, transform_from_rotation_translation
from workbench.model import CameraCalibration, GridObservation
from workbench.scene import CalibrationRecording
from workbench.vision.blobs import Blob, ColourMatch, find_blobs, hsv_from_rgb
from workbench.vision.calibrate import triangulate
from workbench.vision.colour import WhiteBalance
from workbench.vision.dlt import CalibrationInputError

MERGED_AREA_RATIO = 1.6  # a marker blob this much larger than usual has merged with another
MIN_ROBOT_POINTS = 3  # a robot's frame is fitted to this many grid points or more
COLLINEAR_RATIO = 0.02  # ... whose second spread is at least this fraction of the first

GRID_PARAMETERS = (
    Parameter("min_area_px", 4, "px", "smallest blob taken for the marker (pixel count)", low=1),
    Parameter(
        "static_tolerance_px",
        2.0,
        "px",
        "a blob this close to one place at most grid points is static (another robot's "
        "marker) and left out",
        above=0,
    ),
)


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


class GridObserver:
    """Finds a hand marker's grid in a calibration recording: blobs of at least
    `min_area_px` pixels, those that stay within `static_tolerance_px` of one place at most
    grid points (another robot's marker) left out."""

    def __init__(self, min_area_px: int, static_tolerance_px: float) -> None:
        self.min_area_px = min_area_px
        self.static_tolerance_px = static_tolerance_px

    def observe(
        self,
        recording: CalibrationRecording,
        colour: ColourMatch,
        progress: Progress,
        balances: Mapping[str, WhiteBalance] | None = None,
    ) -> FittedGrid:
        """The median marker pixel of every grid point in every camera, each camera's frames
        corrected by its white balance in `balances` (none: taken as they are).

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
            balance = (balances or {}).get(camera, WhiteBalance())
            blobs = self._blobs_at(
                map(balance.corrected, video.frames()),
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
        self,
        frames: Iterable[np.ndarray],
        wanted: set[int],
        colour: ColourMatch,
        progress: Progress,
        label: str,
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
    """T_ref_from_robot: the Kabsch fit of the reported grid to the one the cameras
    triangulate (`fit_robot_to`)."""
    return fit_robot_to(triangulate(cameras, grid.pixels_px), grid)


def fit_robot_to(triangulated_m: np.ndarray, grid: FittedGrid) -> np.ndarray:
    """The transform taking the grid's reported points onto `triangulated_m` [G', 3] (the
    same points in the cameras' frame), by Kabsch, from three points or more not on one
    line."""
    points = grid.points_m
    spread = np.linalg.svd(points - points.mean(axis=0), compute_uv=False) if len(points) else []
    if len(points) < MIN_ROBOT_POINTS or spread[1] <= COLLINEAR_RATIO * spread[0]:
        raise grid_error(
            grid,
            f"its frame needs at least {MIN_ROBOT_POINTS} grid points not on one line",
        )
    rotation, translation = kabsch(grid.points_m, triangulated_m)
    return transform_from_rotation_translation(rotation, translation)
