"""The planner's settings, apart from the PyBullet code that uses them (so that registering
the plugin does not load PyBullet)."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class Limits:
    """What every waypoint must achieve."""

    position_tolerance_m: float = 0.001
    angle_tolerance_deg: float = 0.5
    joint_margin_rad: float = 0.01
    table_margin_m: float = 0.005
    max_joint_step_rad: float = 0.6
    max_iterations: int = 200
    residual_m: float = 1e-5


@dataclass(frozen=True)
class Settings:
    """Speeds, distances and times of the planned motions, and the waypoint limits."""

    carry_speed_m_s: float = 0.1
    push_speed_m_s: float = 0.03
    transit_speed_m_s: float = 0.15
    turn_speed_deg_s: float = 45.0
    joint_speed_rad_s: float = 0.5
    joint_step_rad: float = 0.05
    step_m: float = 0.01
    step_deg: float = 5.0
    safe_height_m: float = 0.06
    approach_m: float = 0.05
    grasp_depth_m: float = 0.025
    grasp_clearance_m: float = 0.01
    gripper_s: float = 0.8
    place_lift_m: float = 0.002
    push_gap_m: float = 0.0
    push_tilt_deg: float = 30.0
    face_push_max_deg: float = 15.0
    min_stroke_m: float = 0.04
    push_opening_m: float = 0.03
    push_settle_s: float = 1.5
    push_approach_m: float = 0.03
    limits: Limits = field(default_factory=Limits)

    @classmethod
    def from_parameters(cls, parameters: dict[str, float]) -> Settings:
        """Settings from the flat parameter names of the stage."""
        limit_names = set(Limits.__dataclass_fields__)
        limits = Limits(**{k: v for k, v in parameters.items() if k in limit_names})
        return cls(**{k: v for k, v in parameters.items() if k not in limit_names}, limits=limits)
