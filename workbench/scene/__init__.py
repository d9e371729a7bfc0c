"""The scene: a demonstration's folder read once, into validated spec objects."""

from workbench.scene.load import PLUGINS, Scene, load_scene
from workbench.scene.names import run_folder_name
from workbench.scene.recordings import (
    ROBOT_CSV_HEADER,
    CalibrationRecording,
    Recording,
    RobotPoints,
    VideoOpener,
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
    "PLUGINS",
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
    "run_folder_name",
]
