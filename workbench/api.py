"""The public plugin API: everything a plugin author needs, from one module.

A plugin (a default one included) imports this module and the core's shared libraries
(`workbench.vision`, `workbench.segmentation`, `workbench.trajectory`, `workbench.robotics`,
`workbench.simulation`), never another plugin's module. The contract of each stage is the
docstring of its hook (workbench/framework/hookspecs.py). See docs/plugins.md.
"""

from workbench import model
from workbench.errors import (
    DataFileError,
    MalformedOutputError,
    PlanningError,
    PluginError,
    SceneError,
    StageInputError,
    WorkbenchError,
)
from workbench.framework.hookspecs import HOOK_API_VERSION, hookimpl
from workbench.framework.stages import (
    Parameter,
    ParameterValue,
    Progress,
    StageImplementation,
    lazy,
    no_progress,
    parameters_of,
    setting,
    settings_from,
)
from workbench.model import *  # noqa: F403  (every record, as workbench.model lists them)
from workbench.scene import (
    CalibrationRecording,
    CellSpec,
    HandGeometry,
    HandSpec,
    MarkerSpec,
    ObjectSpec,
    Recording,
    RobotMarkerSpec,
    RobotPlacement,
    RobotSpec,
    Scene,
)
from workbench.vision.video import VideoSource

__all__ = [
    "HOOK_API_VERSION",
    "CalibrationRecording",
    "CellSpec",
    "DataFileError",
    "HandGeometry",
    "HandSpec",
    "MalformedOutputError",
    "MarkerSpec",
    "ObjectSpec",
    "Parameter",
    "ParameterValue",
    "PlanningError",
    "PluginError",
    "Progress",
    "Recording",
    "RobotMarkerSpec",
    "RobotPlacement",
    "RobotSpec",
    "Scene",
    "SceneError",
    "StageImplementation",
    "StageInputError",
    "VideoSource",
    "WorkbenchError",
    "hookimpl",
    "lazy",
    "no_progress",
    "parameters_of",
    "setting",
    "settings_from",
]
__all__ += model.__all__
