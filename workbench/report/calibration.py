"""Calibration figures: each robot's grid as the calibrator observed it against the saved
calibration's reprojection, the residuals, and the robot frames.

The grid comes from `calibration.json`'s `grids` (what the calibrator saw); a calibration
without them (an older run, a calibrator that saves none) gives no grid figures.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from workbench.geometry import transform_points
from workbench.model import Calibration
from workbench.report.drawing import Picture, axes_3d, equal_aspect, image_axes, png, video_frame
from workbench.report.runs import RunView
from workbench.vision.calibrate import pixels_of

NO_GRIDS = (
    "calibration.json holds no observed grids (an older run, or a calibrator that saves none)"
)


@dataclass(frozen=True)
class GridView:
    """A robot's grid points (reference frame, m), observed and reprojected pixels per camera
    (NaN where the camera did not see the point)."""

    robot: str
    points_m: np.ndarray
    observed_px: dict[str, np.ndarray]
    reprojected_px: dict[str, np.ndarray]

    def residuals_px(self, camera: str) -> np.ndarray:
        return np.linalg.norm(self.reprojected_px[camera] - self.observed_px[camera], axis=-1)


def calibration_grids(calibration: Calibration) -> list[GridView]:
    """The saved grid observations, mapped into the reference frame and reprojected by the
    saved calibration."""
    grids = []
    for robot, grid in calibration.grids.items():
        if robot not in calibration.robots:
            continue
        points = transform_points(calibration.robots[robot].T_ref_from_robot, grid.points_m)
        observed = {camera: np.asarray(found, float) for camera, found in grid.pixels_px.items()}
        reprojected = {camera: pixels_of(calibration, camera, points) for camera in observed}
        grids.append(GridView(robot, points, observed, reprojected))
    return grids


def grid_on_frame(image: np.ndarray | None, grid: GridView, camera: str) -> Figure:
    """The grid's observed pixels (o) and reprojections (+) over a frame of the same camera
    (a demonstration's first: the cameras do not move); without one, on blank axes."""
    rms = float(np.sqrt(np.nanmean(grid.residuals_px(camera) ** 2)))
    title = f"{grid.robot}, {camera}: o observed, + reprojected (RMS {rms:.2f} px)"
    if image is None:
        figure, axes = plt.subplots(figsize=(5.0, 4.0))
        axes.set_title(title, fontsize=9)
        axes.invert_yaxis()
        axes.set_aspect("equal")
    else:
        figure, axes = image_axes(image, title)
    observed, reprojected = grid.observed_px[camera], grid.reprojected_px[camera]
    axes.plot(observed[:, 0], observed[:, 1], "o", mfc="none", color="cyan", markersize=7)
    axes.plot(reprojected[:, 0], reprojected[:, 1], "+", color="red", markersize=7)
    return figure


def residual_bars(grids: list[GridView]) -> Figure:
    """Reprojection residual (px) of every grid point, per robot and camera."""
    figure, axes = plt.subplots(figsize=(6, 2.4))
    offset = 0
    for grid in grids:
        cameras = list(grid.observed_px)
        width = 0.8 / len(cameras)
        for index, camera in enumerate(cameras):
            residuals = grid.residuals_px(camera)
            x = offset + np.arange(len(residuals)) + index * width
            axes.bar(x, residuals, width=width, label=f"{grid.robot} {camera}")
        offset += len(grid.points_m) + 1
    axes.set_xlabel("grid point")
    axes.set_ylabel("residual (px)")
    axes.set_title("reprojection residual per grid point", fontsize=9)
    axes.legend(fontsize=7)
    return figure


def robot_frames(calibration: Calibration, grids: list[GridView]) -> Figure:
    """Each robot's base frame (x red, y green, z blue) and grid in the reference frame."""
    figure, axes = axes_3d(f"robot frames in the reference frame ({calibration.reference_robot})")
    everything = [np.zeros((1, 3))]
    for grid in grids:
        axes.scatter(*grid.points_m.T, s=6, label=f"{grid.robot} grid")
        everything.append(grid.points_m)
    length = 0.1
    for robot, entry in calibration.robots.items():
        transform = entry.T_ref_from_robot
        origin = transform[:3, 3]
        for axis, colour in zip(range(3), ("red", "green", "blue"), strict=True):
            tip = origin + length * transform[:3, axis]
            axes.plot(*np.stack([origin, tip]).T, color=colour, linewidth=2)
        axes.text(*origin, f" {robot}", fontsize=8)
        everything.append(origin[None])
    equal_aspect(axes, np.concatenate(everything))
    if grids:
        axes.legend(fontsize=7)
    return figure


def _background(view: RunView, camera: str) -> np.ndarray | None:
    """The first frame of the first demonstration filmed by `camera`, if any."""
    demos = [d for d, demo in view.scene.demonstrations.items() if camera in demo.videos]
    return video_frame(view.scene, demos[0], camera, 0) if demos else None


def calibration_pictures(view: RunView, grids: list[GridView]) -> list[Picture]:
    """Grid observations vs reprojections per robot and camera, residuals, robot frames."""
    backgrounds: dict[str, np.ndarray | None] = {}
    pictures = []
    for grid in grids:
        for camera in grid.observed_px:
            if camera not in backgrounds:
                backgrounds[camera] = _background(view, camera) if view.scene else None
            figure = grid_on_frame(backgrounds[camera], grid, camera)
            pictures.append((png(figure), f"figure: calibration grid {grid.robot} {camera}"))
    if grids:
        pictures.append((png(residual_bars(grids)), "figure: calibration residuals"))
    pictures.append((png(robot_frames(view.calibration, grids)), "figure: robot frames"))
    return pictures


def calibration_rows(calibration: Calibration) -> list[dict[str, Any]]:
    """The calibration's figures: the quality every calibrator reports (reprojection RMS per
    camera, leave-one-out RMS), each robot's frame fit, and the calibrator's own extras as
    it names them."""
    quality = calibration.quality
    rows = [
        {"item": f"camera {name}", "figure": "reprojection RMS (px)", "value": rms_px}
        for name, rms_px in quality.reprojection_rms_px.items()
    ]
    rows.append(
        {
            "item": "cameras",
            "figure": "leave-one-out RMS (mm)",
            "value": quality.leave_one_out_rms_mm,
        }
    )
    rows += [
        {"item": f"robot {name}", "figure": "grid fit RMS (mm)", "value": 1000 * robot.rms_m}
        for name, robot in calibration.robots.items()
    ]
    rows += [
        {"item": "calibrator", "figure": key, "value": value}
        for key, value in quality.extras.items()
    ]
    return [dict(row, value=round(float(row["value"]), 4)) for row in rows]
