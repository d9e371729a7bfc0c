"""Programming from the demonstrator's hand (second paper): the bundle selector `hand-energy`
and the planner `hand-mimic`. See docs/hand.md."""

from __future__ import annotations

from workbench.api import StageImplementation, hookimpl, lazy
from workbench.robotics.settings import PARAMETERS as PLANNING_PARAMETERS
from workbench.trajectory.selection import PARAMETERS as BUNDLE_PARAMETERS

WORKBENCH_HOOK_API = 1

HAND_ENERGY = StageImplementation(
    "hand-energy",
    lazy("workbench_plugins.hand.bundle", "HandEnergySelector"),
    "one bundle per hand marker; the demonstration of least summed energy whose "
    "gripper-equivalent a robot can follow, its markers kept together",
    BUNDLE_PARAMETERS,
    inputs=("markers",),
)
HAND_MIMIC = StageImplementation(
    "hand-mimic",
    lazy("workbench_plugins.hand.planner", "HandMimicPlanner"),  # loads PyBullet
    "the gripper follows the hand's gripper-equivalent, closing and opening at the detected "
    "grasp and release",
    PLANNING_PARAMETERS,
    inputs=("markers",),
)


@hookimpl
def workbench_bundle_selectors() -> list[StageImplementation]:
    """`hand-energy`: the hand trajectory bundle."""
    return [HAND_ENERGY]


@hookimpl
def workbench_planners() -> list[StageImplementation]:
    """`hand-mimic`: the robot follows the demonstrator's hand."""
    return [HAND_MIMIC]
