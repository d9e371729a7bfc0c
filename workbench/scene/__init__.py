"""The scene: a demonstration's folder read once, into validated spec objects."""

from workbench.scene.load import (
    ROBOT_CSV_HEADER,
    CalibrationRecording,
    Recording,
    RobotPoints,
    Scene,
    VideoOpener,
    load_scene,
)
from workbench.scene.specs import (
    CellSpec,
    HandGeometry,
    HandSpec,
    MarkerSpec,
    ObjectSpec,
    RobotMarkerSpec,
    RobotPlacement,
    RobotSpec,
)

__all__ = [
    "ROBOT_CSV_HEADER",
    "CalibrationRecording",
    "CellSpec",
    "HandGeometry",
    "HandSpec",
    "MarkerSpec",
    "ObjectSpec",
    "Recording",
    "RobotMarkerSpec",
    "RobotPlacement",
    "RobotPoints",
    "RobotSpec",
    "Scene",
    "VideoOpener",
    "load_scene",
]
