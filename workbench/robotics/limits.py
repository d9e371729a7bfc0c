"""The feasibility limits of the bundle selector, apart from the PyBullet code that applies them
(so that registering the plugin does not load PyBullet)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class FeasibilityLimits:
    """What a robot must achieve at every checked sample, and how densely samples are taken."""

    position_tolerance_m: float = 0.001
    angle_tolerance_deg: float = 1.0
    joint_margin_rad: float = 0.01
    min_manipulability: float = 0.007
    max_iterations: int = 200
    residual_m: float = 1e-5
    step_m: float = 0.01
    step_deg: float = 5.0
