"""Planner `pick-push`: pushes for constrained segments, pick-and-place for unconstrained ones,
transit motions between them, regrasps and hand-overs. See docs/planning.md."""

from __future__ import annotations

from typing import Any

from workbench.api import StageImplementation, hookimpl
from workbench.robotics.settings import PARAMETERS

WORKBENCH_HOOK_API = 1


def _planner(**parameters: Any) -> Any:
    from workbench_plugins.planning.pickpush import PickPushPlanner  # loads PyBullet

    return PickPushPlanner(**parameters)


@hookimpl
def workbench_planners() -> list[StageImplementation]:
    """The default planner, `pick-push`."""
    return [
        StageImplementation(
            "pick-push",
            _planner,
            "pushes for constrained segments, pick-and-place for unconstrained ones, with "
            "transits, regrasps and hand-overs",
            PARAMETERS,
        )
    ]
