"""Executor `pybullet`: replays a plan in the simulated cell, moved by contact forces only, and
grades the carton's motion against the demonstration. See docs/planning.md."""

from __future__ import annotations

from typing import Any

from workbench.api import StageImplementation, hookimpl
from workbench_plugins.replay.settings import PARAMETERS

WORKBENCH_HOOK_API = 1


def _executor(**parameters: Any) -> Any:
    from workbench_plugins.replay.executor import PyBulletExecutor  # loads PyBullet

    return PyBulletExecutor(**parameters)


@hookimpl
def workbench_executors() -> list[StageImplementation]:
    """The default executor, `pybullet`."""
    return [
        StageImplementation(
            "pybullet",
            _executor,
            "replays the plan in PyBullet at 240 Hz, the carton moved by contact forces only",
            PARAMETERS,
        )
    ]
