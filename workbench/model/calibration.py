"""Camera and robot calibration: DLT coefficients per camera, transforms between robots."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from workbench.model.codec import Record, array_field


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
        return np.append(self.dlt, 1.0).reshape(3, 4)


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

    def check(self) -> None:
        if self.reference_robot not in self.robots:
            raise ValueError(
                f"Calibration.robots: the reference robot '{self.reference_robot}' is missing"
            )
