"""What inverse kinematics must achieve, for the planner's waypoints and the bundle selector's
feasibility checks, apart from the PyBullet code that applies them (so that registering a
plugin does not load PyBullet)."""

from __future__ import annotations

from dataclasses import dataclass

from workbench.framework.stages import setting


@dataclass(frozen=True)
class IKLimits:
    """An IK solution's tolerances, checked by forward kinematics, and how it is searched."""

    position_tolerance_m: float = setting(
        0.001, "m", "largest IK position error (checked by FK)", above=0
    )
    angle_tolerance_deg: float = setting(
        0.5, "deg", "largest IK orientation error (checked by FK)", above=0
    )
    joint_margin_rad: float = setting(
        0.01, "rad", "a joint closer than this to a limit hits it", low=0
    )
    max_iterations: int = setting(200, "", "IK iterations per pass", low=1)
    residual_m: float = setting(1e-5, "m", "IK stops below this residual", above=0)


@dataclass(frozen=True)
class FeasibilityLimits(IKLimits):
    """What a robot must achieve at every checked sample of a bundle member, and how densely
    samples are taken."""

    angle_tolerance_deg: float = 1.0
    min_manipulability: float = 0.007
    step_m: float = 0.01
    step_deg: float = 5.0
