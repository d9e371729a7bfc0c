"""Executor `pybullet`: replays a plan in the simulated cell, moved by contact forces only, and
grades the carton's motion against the demonstration. See docs/planning.md."""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

from workbench.framework.hookspecs import hookimpl
from workbench.framework.stages import StageImplementation, parameters_of
from workbench_plugins.replay.settings import ReplaySettings

WORKBENCH_HOOK_API = 1

_DESCRIPTIONS = {
    "finger_force_n": ("N", "force of each finger's motor when closing"),
    "finger_friction": ("", "lateral friction of the fingers (Bullet multiplies the two)"),
    "carton_friction": ("", "lateral friction of the carton (with the fingers: their product)"),
    "table_friction": ("", "lateral friction of the table (with the carton: their product)"),
    "settle_s": ("s", "simulated time after the last operation before grading"),
    "feedback": ("", "pushes correct themselves from the carton's observed pose"),
    "feedback_gain": ("", "share of the observed pose error corrected at each look"),
    "feedback_lead_s": ("s", "pushes aim at the planned pose this far ahead"),
    "feedback_recentre": (
        "",
        "share of the drift of the contact from the plan undone at each look",
    ),
    "regrasp_feedback": (
        "",
        "regrasps and hand-overs steer the carton by its observed pose from grasp to release",
    ),
    "carry_feedback": (
        "",
        "a first pick-and-place carries the carton along the plan with the grasp as it is",
    ),
    "sample_hz": ("Hz", "rate at which the carton's replayed path is recorded"),
}
PARAMETERS = parameters_of(asdict(ReplaySettings()), _DESCRIPTIONS)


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
