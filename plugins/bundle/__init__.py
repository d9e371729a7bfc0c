"""The default bundle selector `energy`: of several demonstrations of one task, the cheapest
one the robot can follow. See docs/bundle.md."""

from __future__ import annotations

from workbench.api import StageImplementation, hookimpl
from workbench.trajectory.selection import DESCRIPTION, PARAMETERS, EnergySelector

WORKBENCH_HOOK_API = 1


@hookimpl
def workbench_bundle_selectors() -> list[StageImplementation]:
    """`energy`: the demonstration of least energy that the robot can follow."""
    return [
        StageImplementation(
            "energy",
            EnergySelector,
            DESCRIPTION,
            PARAMETERS,
        )
    ]
