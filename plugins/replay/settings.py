"""The executor's physics settings, apart from the PyBullet code that uses them."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ReplaySettings:
    """Physics settings of the replay."""

    finger_force_n: float = 40.0
    finger_friction: float = 1.0
    carton_friction: float = 1.0
    table_friction: float = 0.3
    settle_s: float = 1.0
    feedback: bool = True
    feedback_gain: float = 0.4
    feedback_lead_s: float = 0.3
    feedback_recentre: float = 0.15
    regrasp_feedback: bool = True
    carry_feedback: bool = True
    sample_hz: float = 30.0
