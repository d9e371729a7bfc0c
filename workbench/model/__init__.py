"""The data model: typed records with explicit units, each saved to a documented file."""

from workbench.model.calibration import Calibration, CameraCalibration, RobotCalibration
from workbench.model.codec import Record
from workbench.model.paths import MarkerPath, PosePath
from workbench.model.plan import Operation, Plan
from workbench.model.program import load_program, save_program
from workbench.model.replay import GoalError, ReplayEvent, ReplayResult, SegmentDeviation
from workbench.model.segments import (
    SEGMENT_KINDS,
    BundleMember,
    Segment,
    Segmentation,
    TrajectoryBundle,
    load_segmentations,
    save_segmentations,
)
from workbench.model.tracks import PixelTracks
from workbench.model.world import World

__all__ = [
    "SEGMENT_KINDS",
    "BundleMember",
    "Calibration",
    "CameraCalibration",
    "GoalError",
    "MarkerPath",
    "Operation",
    "PixelTracks",
    "Plan",
    "PosePath",
    "Record",
    "ReplayEvent",
    "ReplayResult",
    "RobotCalibration",
    "Segment",
    "SegmentDeviation",
    "Segmentation",
    "TrajectoryBundle",
    "World",
    "load_program",
    "load_segmentations",
    "save_program",
    "save_segmentations",
]
