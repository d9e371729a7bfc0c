"""What inverse kinematics must achieve, for the planner's waypoints and the bundle selector's
feasibility checks, apart from the PyBullet code that applies them (so that registering a
plugin does not load PyBullet)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class IKLimits:
    """An IK solution's tolerances, checked by forward kinematics, and how it is searched."""

    position_tolerance_m: float = 0.001
    angle_tolerance_deg: float = 0.5
    joint_margin_rad: float = 0.01
    max_iterations: int = 200
    residual_m: float = 1e-5


@dataclass(frozen=True)
class FeasibilityLimits(IKLimits):
    """What a robot must achieve at every checked sample of a bundle member, and how densely
    samples are taken."""

    angle_tolerance_deg: float = 1.0
    min_manipulability: float = 0.007
    step_m: float = 0.01
    step_deg: float = 5.0
