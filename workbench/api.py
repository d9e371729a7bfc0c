"""The public plugin API: everything a plugin author needs, from one module.

A plugin (a default one included) imports this module and the core's shared libraries
(`workbench.vision`, `workbench.segmentation`, `workbench.trajectory`, `workbench.robotics`,
`workbench.simulation`), never another plugin's module. The contract of each stage is the
docstring of its hook (workbench/framework/hookspecs.py). See docs/plugins.md.
"""

from workbench.errors import (
    DataFileError,
    PlanningError,
    PluginError,
    SceneError,
    WorkbenchError,
)
from workbench.framework.hookspecs import HOOK_API_VERSION, hookimpl
from workbench.framework.stages import (
    Parameter,
    ParameterValue,
    Progress,
    StageImplementation,
    no_progress,
    parameters_of,
)
from workbench.model import (
    BundleMember,
    Calibration,
    CalibrationQuality,
    CameraCalibration,
    GoalError,
    GridObservation,
    MarkerPath,
    Operation,
    PixelTracks,
    Plan,
    PosePath,
    ReplayEvent,
    ReplayResult,
    RobotCalibration,
    Segment,
    Segmentation,
    SegmentDeviation,
    TrajectoryBundle,
    World,
)
from workbench.scene import (
    CalibrationRecording,
    CellSpec,
    MarkerSpec,
    ObjectSpec,
    Recording,
    RobotPlacement,
    RobotSpec,
    Scene,
)
from workbench.vision.video import VideoSource

__all__ = [
    "HOOK_API_VERSION",
    "BundleMember",
    "Calibration",
    "CalibrationQuality",
    "CalibrationRecording",
    "CameraCalibration",
    "CellSpec",
    "DataFileError",
    "GoalError",
    "GridObservation",
    "MarkerPath",
    "MarkerSpec",
    "ObjectSpec",
    "Operation",
    "Parameter",
    "ParameterValue",
    "PixelTracks",
    "Plan",
    "PlanningError",
    "PluginError",
    "PosePath",
    "Progress",
    "Recording",
    "ReplayEvent",
    "ReplayResult",
    "RobotCalibration",
    "RobotPlacement",
    "RobotSpec",
    "Scene",
    "SceneError",
    "Segment",
    "SegmentDeviation",
    "Segmentation",
    "StageImplementation",
    "TrajectoryBundle",
    "VideoSource",
    "WorkbenchError",
    "World",
    "hookimpl",
    "no_progress",
    "parameters_of",
]
