"""Camera and robot calibration: DLT coefficients and lens distortion per camera, transforms
between robots, how well they fit, and the grids the calibrator observed."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from workbench.model.codec import Record, array_field


@dataclass(eq=False)
class CameraCalibration(Record):
    """The 11 DLT coefficients L1..L11 of one camera and how well they fit.

    A point (x, y, z) in the reference robot's frame maps to the pixel
    u = (L1 x + L2 y + L3 z + L4) / (L9 x + L10 y + L11 z + 1) and
    v = (L5 x + L6 y + L7 z + L8) / (L9 x + L10 y + L11 z + 1), pixel origin top-left.

    `distortion` (k1, k2, p1, p2, k3), Brown-Conrady as OpenCV defines it, on the normalised
    coordinates of the intrinsics K the DLT's 3x3 part decomposes into; the DLT then maps to
    undistorted pixels (docs/vision.md). None (as in files written before it) is no distortion.
    """

    dlt: np.ndarray = array_field(float, (11,))
    reprojection_rms_px: float = float("nan")
    point_count: int = 0
    distortion: np.ndarray | None = array_field(float, (5,), optional=True)

    @property
    def lens(self) -> np.ndarray:
        """The distortion coefficients [5], zeros for a camera without distortion."""
        return np.zeros(5) if self.distortion is None else self.distortion


@dataclass(eq=False)
class RobotCalibration(Record):
    """Where one robot's base frame lies in the reference robot's base frame."""

    T_ref_from_robot: np.ndarray = array_field(float, (4, 4))
    rms_m: float = float("nan")


@dataclass(eq=False)
class CalibrationQuality(Record):
    """How good a calibration is, in the same terms for every calibrator.

    `reprojection_rms_px` per camera; `leave_one_out_rms_mm`, the RMS 3D error of each
    calibration point triangulated by cameras calibrated without it (NaN when the calibrator
    does not measure it); `warnings` in words (points left out, a flat or small grid);
    `extras`, the calibrator's own figures by its own names; `lens_model`, "pinhole" or
    "brown-conrady" (lens distortion modelled).
    """

    reprojection_rms_px: dict[str, float] = field(default_factory=dict)
    leave_one_out_rms_mm: float = float("nan")
    warnings: list[str] = field(default_factory=list)
    extras: dict[str, float] = field(default_factory=dict)
    lens_model: str = "pinhole"


@dataclass(eq=False)
class GridObservation(Record):
    """What a calibrator saw of one robot's grid of rest points.

    `points_m` [G, 3] are the positions the robot reported (its own base frame, metres);
    `pixels_px` per camera [G, 2] the marker's pixel at each, NaN where that camera did not
    see it; `frames` [G] one rest frame of each grid point in the calibration videos.
    """

    points_m: np.ndarray = array_field(float, (-1, 3))
    pixels_px: dict[str, np.ndarray]
    frames: np.ndarray = array_field(int, (-1,))

    def __post_init__(self) -> None:
        self.pixels_px = {camera: _pixels(values) for camera, values in self.pixels_px.items()}
        super().__post_init__()

    def check(self) -> None:
        count = len(self.points_m)
        if len(self.frames) != count:
            raise ValueError(
                f"GridObservation.frames: expected {count} frames, found {len(self.frames)}"
            )
        for camera, pixels in self.pixels_px.items():
            if pixels.shape != (count, 2):
                raise ValueError(
                    f"GridObservation.pixels_px['{camera}']: expected shape ({count}, 2), "
                    f"found {pixels.shape}"
                )


def _pixels(values: object) -> np.ndarray:
    """Pixels as a float array; an empty list (as JSON holds no points) as shape (0, 2)."""
    array = np.asarray(values, float)
    return array.reshape(0, 2) if array.size == 0 else array


@dataclass(eq=False)
class Calibration(Record):
    """All cameras and robots of a cell, in the reference robot's frame (metres).

    `grids` holds each robot's observed grid, by robot name, for a calibrator that has one.
    """

    reference_robot: str
    cameras: dict[str, CameraCalibration]
    robots: dict[str, RobotCalibration]
    quality: CalibrationQuality = field(default_factory=CalibrationQuality)
    grids: dict[str, GridObservation] = field(default_factory=dict)

    def check(self) -> None:
        if self.reference_robot not in self.robots:
            raise ValueError(
                f"Calibration.robots: the reference robot '{self.reference_robot}' is missing"
            )
        for name, known, found in (
            ("quality.reprojection_rms_px", self.cameras, self.quality.reprojection_rms_px),
            ("grids", self.robots, self.grids),
        ):
            if unknown := sorted(set(found) - set(known)):
                raise ValueError(
                    f"Calibration.{name}: {unknown} not among the calibration's {sorted(known)}"
                )

    def dlts(self, cameras: Sequence[str]) -> np.ndarray:
        """The DLT coefficients [C, 11] of the named cameras."""
        return np.stack([self.cameras[name].dlt for name in cameras])

    def distortions(self, cameras: Sequence[str]) -> np.ndarray:
        """The distortion coefficients [C, 5] of the named cameras (zeros: none)."""
        return np.stack([self.cameras[name].lens for name in cameras])
