"""The default segmenters: `hough-plane` (3D Hough transform of the support planes) and
`velocity-breaks` (break points of the speed profile). See docs/segmentation.md."""

from __future__ import annotations

from workbench.hookspecs import hookimpl
from workbench.stages import StageImplementation
from workbench_plugins.segmentation.breaks import BREAK_PARAMETERS, VelocityBreaksSegmenter
from workbench_plugins.segmentation.hough import HoughPlaneSegmenter
from workbench_plugins.segmentation.motion import MOTION_PARAMETERS
from workbench_plugins.segmentation.planes import HOUGH_PARAMETERS

WORKBENCH_HOOK_API = 1


@hookimpl
def workbench_segmenters() -> list[StageImplementation]:
    """The two default segmenters, selectable by name."""
    return [
        StageImplementation(
            "hough-plane",
            HoughPlaneSegmenter,
            "slides where the box touches a 3D-Hough support plane, rests where it stands still",
            MOTION_PARAMETERS + HOUGH_PARAMETERS,
        ),
        StageImplementation(
            "velocity-breaks",
            VelocityBreaksSegmenter,
            "primitives between minima of the smoothed speed, each tested against the planes",
            MOTION_PARAMETERS + HOUGH_PARAMETERS + BREAK_PARAMETERS,
        ),
    ]
