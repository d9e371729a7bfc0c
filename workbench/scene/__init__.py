"""The scene: a demonstration's folder read once, into validated spec objects."""

from workbench.scene.load import (
    ROBOT_CSV_HEADER,
    CalibrationRecording,
    CellSpec,
    MarkerSpec,
    ObjectSpec,
    Recording,
    RobotPlacement,
    RobotPoints,
    RobotSpec,
    Scene,
    VideoOpener,
    load_scene,
)

__all__ = [
    "ROBOT_CSV_HEADER",
    "CalibrationRecording",
    "CellSpec",
    "MarkerSpec",
    "ObjectSpec",
    "Recording",
    "RobotPlacement",
    "RobotPoints",
    "RobotSpec",
    "Scene",
    "VideoOpener",
    "load_scene",
]
