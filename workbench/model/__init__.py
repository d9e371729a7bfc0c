"""The data model: typed records with explicit units, each saved to a documented file.

Every record that is a file has `save(path)` and `load(path)`.
"""

from workbench.model.bundle import BundleMember, TrajectoryBundle
from workbench.model.calibration import (
    Calibration,
    CalibrationQuality,
    CameraCalibration,
    GridObservation,
    RobotCalibration,
)
from workbench.model.codec import Record
from workbench.model.joint_trajectory import RobotTrajectory
from workbench.model.paths import MarkerPath, PosePath
from workbench.model.plan import Carry, Operation, Plan
from workbench.model.program import Program
from workbench.model.replay import (
    GoalError,
    ReplayEvent,
    ReplayResult,
    SegmentDeviation,
    Shortfall,
)
from workbench.model.segments import SEGMENT_KINDS, Segment, Segmentation, Segmentations
from workbench.model.tracks import PixelTracks
from workbench.model.world import World

__all__ = [
    "SEGMENT_KINDS",
    "BundleMember",
    "Calibration",
    "CalibrationQuality",
    "CameraCalibration",
    "Carry",
    "GoalError",
    "GridObservation",
    "MarkerPath",
    "Operation",
    "PixelTracks",
    "Plan",
    "PosePath",
    "Program",
    "Record",
    "ReplayEvent",
    "ReplayResult",
    "RobotCalibration",
    "RobotTrajectory",
    "Segment",
    "SegmentDeviation",
    "Segmentation",
    "Segmentations",
    "Shortfall",
    "TrajectoryBundle",
    "World",
]
