"""Planner `pick-push`: pushes for constrained segments, pick-and-place for unconstrained ones,
transit motions between them, regrasps and hand-overs. See docs/planning.md."""

from __future__ import annotations

from workbench.api import StageImplementation, hookimpl, lazy
from workbench.robotics.settings import PARAMETERS

WORKBENCH_HOOK_API = 1

PICK_PUSH = StageImplementation(
    "pick-push",
    lazy("workbench_plugins.planning.pickpush", "PickPushPlanner"),  # loads PyBullet
    "pushes for constrained segments, pick-and-place for unconstrained ones, with transits, "
    "regrasps and hand-overs",
    PARAMETERS,
)


@hookimpl
def workbench_planners() -> list[StageImplementation]:
    """The default planner, `pick-push`."""
    return [PICK_PUSH]
