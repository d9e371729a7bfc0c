"""The executor's physics settings, apart from the PyBullet code that uses them."""

from __future__ import annotations

from dataclasses import dataclass

from workbench.api import parameters_of, setting

SENSING_MODES = ("vision", "exact")  # what the feedback may see: see sensing.py


@dataclass(frozen=True)
class ReplaySettings:
    """Physics settings of the replay."""

    finger_force_n: float = setting(40.0, "N", "force of each finger's motor when closing", above=0)
    finger_friction: float = setting(
        1.0, "", "lateral friction of the fingers (Bullet multiplies the two)", low=0
    )
    carton_friction: float = setting(
        1.0, "", "lateral friction of the carton (with the fingers: their product)", low=0
    )
    table_friction: float = setting(
        0.3, "", "lateral friction of the table (with the carton: their product)", low=0
    )
    settle_s: float = setting(
        1.0, "s", "simulated time after the last operation before grading", low=0
    )
    feedback: bool = setting(True, "", "pushes correct themselves from the carton's observed pose")
    feedback_gain: float = setting(
        0.4, "", "share of the observed pose error corrected at each look", low=0, high=1
    )
    feedback_lead_s: float = setting(
        0.3, "s", "pushes aim at the planned pose this far ahead", low=0
    )
    feedback_recentre: float = setting(
        0.15,
        "",
        "share of the drift of the contact from the plan undone at each look",
        low=0,
        high=1,
    )
    regrasp_feedback: bool = setting(
        True,
        "",
        "regrasps and hand-overs steer the carton by its observed pose from grasp to release",
    )
    carry_feedback: bool = setting(
        True,
        "",
        "a first pick-and-place carries the carton along the plan with the grasp as it is",
    )
    feedback_sensing: str = setting(
        "exact",
        "",
        "what the feedback sees of the carton: 'vision' (the vision stage's measured noise, "
        "latency and losses, docs/planning.md) or 'exact' (the simulator's pose)",
        choices=SENSING_MODES,
    )
    sensing_seed: int = setting(0, "", "seed of the vision sensing's noise and losses", low=0)
    sample_hz: float = setting(
        30.0, "Hz", "rate at which the carton's replayed path is recorded", above=0
    )
    segment_tolerance_mm: float = setting(
        3.0,
        "mm",
        "a segment ending farther than this from its demonstrated pose falls short",
        above=0,
    )
    segment_tolerance_deg: float = setting(
        2.0,
        "deg",
        "a segment ending turned more than this from its demonstrated pose falls short",
        above=0,
        high=180,
    )


PARAMETERS = parameters_of(ReplaySettings)
