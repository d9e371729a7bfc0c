"""The default segmenters: `hough-plane` (3D Hough transform of the support planes) and
`velocity-breaks` (break points of the speed profile). See docs/segmentation.md."""

from __future__ import annotations

from workbench.api import StageImplementation, hookimpl
from workbench.segmentation import breaks, hough

WORKBENCH_HOOK_API = 1


@hookimpl
def workbench_segmenters() -> list[StageImplementation]:
    """The two default segmenters, selectable by name."""
    return [
        StageImplementation(
            "hough-plane",
            hough.HoughPlaneSegmenter,
            "slides where the box touches a 3D-Hough support plane, rests where it stands still",
            hough.PARAMETERS,
        ),
        StageImplementation(
            "velocity-breaks",
            breaks.VelocityBreaksSegmenter,
            "primitives between minima of the smoothed speed, each tested against the planes",
            breaks.PARAMETERS,
        ),
    ]
