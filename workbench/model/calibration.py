"""Camera and robot calibration: DLT coefficients per camera, transforms between robots."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from workbench.model.codec import Record, array_field
from workbench.vision import dlt


@dataclass(eq=False)
class CameraCalibration(Record):
    """The 11 DLT coefficients L1..L11 of one camera and how well they fit.

    A point (x, y, z) in the reference robot's frame maps to the pixel
    u = (L1 x + L2 y + L3 z + L4) / (L9 x + L10 y + L11 z + 1) and
    v = (L5 x + L6 y + L7 z + L8) / (L9 x + L10 y + L11 z + 1), pixel origin top-left.
    """

    dlt: np.ndarray = array_field(float, (11,))
    reprojection_rms_px: float = float("nan")
    point_count: int = 0

    @property
    def projection_matrix(self) -> np.ndarray:
        """The 3x4 projection matrix whose last element is 1."""
        return dlt.matrix_from_dlt(self.dlt)


@dataclass(eq=False)
class RobotCalibration(Record):
    """Where one robot's base frame lies in the reference robot's base frame."""

    T_ref_from_robot: np.ndarray = array_field(float, (4, 4))
    rms_m: float = float("nan")


@dataclass(eq=False)
class Calibration(Record):
    """All cameras and robots of a cell, in the reference robot's frame (metres)."""

    reference_robot: str
    cameras: dict[str, CameraCalibration]
    robots: dict[str, RobotCalibration]
    quality: dict[str, float]
    warnings: list[str] = field(default_factory=list)

    def check(self) -> None:
        if self.reference_robot not in self.robots:
            raise ValueError(
                f"Calibration.robots: the reference robot '{self.reference_robot}' is missing"
            )

    def dlts(self, cameras: Sequence[str]) -> np.ndarray:
        """The DLT coefficients [C, 11] of the named cameras."""
        return np.stack([self.cameras[name].dlt for name in cameras])

    def pixels_from_points(self, points_m: np.ndarray, camera: str) -> np.ndarray:
        """Project points [..., 3] (reference robot frame) into one camera: pixels [..., 2]."""
        return dlt.pixels_from_points(self.cameras[camera].dlt, points_m)

    def points_from_pixels(
        self, pixels_px: Mapping[str, np.ndarray], seen: Mapping[str, np.ndarray] | None = None
    ) -> np.ndarray:
        """Triangulate pixels [..., 2] of any two or more cameras into points [..., 3].

        `seen` [...] per camera leaves out the pixels a camera did not see; points seen by
        fewer than two cameras are NaN.
        """
        names = list(pixels_px)
        mask = None if seen is None else np.stack([seen[name] for name in names])
        stacked = np.stack([pixels_px[name] for name in names])
        return dlt.points_from_pixels(self.dlts(names), stacked, mask)
