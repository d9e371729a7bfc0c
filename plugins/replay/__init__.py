"""Executor `pybullet`: replays a plan in the simulated cell, moved by contact forces only, and
grades the carton's motion against the demonstration. See docs/planning.md."""

from __future__ import annotations

from workbench.api import StageImplementation, hookimpl, lazy
from workbench_plugins.replay.settings import PARAMETERS

WORKBENCH_HOOK_API = 1

PYBULLET = StageImplementation(
    "pybullet",
    lazy("workbench_plugins.replay.executor", "PyBulletExecutor"),  # loads PyBullet
    "replays the plan in PyBullet at 240 Hz, the carton moved by contact forces only",
    PARAMETERS,
)


@hookimpl
def workbench_executors() -> list[StageImplementation]:
    """The default executor, `pybullet`."""
    return [PYBULLET]
