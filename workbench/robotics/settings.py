"""The planner's settings, apart from the PyBullet code that uses them (so that registering
the plugin does not load PyBullet)."""

from __future__ import annotations

from dataclasses import dataclass, field

from workbench.framework.stages import parameters_of, setting, settings_from
from workbench.robotics.limits import IKLimits


@dataclass(frozen=True)
class Limits(IKLimits):
    """What every waypoint must achieve: the IK tolerances, clearance from the table, and the
    largest joint move between waypoints."""

    table_margin_m: float = setting(
        0.005, "m", "least height of the gripper above the table", low=0
    )
    max_joint_step_rad: float = setting(0.6, "rad", "largest joint move between waypoints", above=0)


@dataclass(frozen=True)
class Settings:
    """Speeds, distances and times of the planned motions, and the waypoint limits."""

    carry_speed_m_s: float = setting(
        0.1, "m/s", "fastest carry along the demonstrated path", above=0
    )
    push_speed_m_s: float = setting(0.03, "m/s", "pushing speed", above=0)
    transit_speed_m_s: float = setting(0.15, "m/s", "speed of motions between operations", above=0)
    turn_speed_deg_s: float = setting(45.0, "deg/s", "fastest turn of the gripper", above=0)
    joint_speed_rad_s: float = setting(
        0.5, "rad/s", "fastest joint speed of a transit's swing", above=0
    )
    joint_step_rad: float = setting(
        0.05, "rad", "largest joint step between samples of a swing", above=0
    )
    step_m: float = setting(
        0.01, "m", "waypoints are solved each time the gripper moved this far", above=0
    )
    step_deg: float = setting(5.0, "deg", "... or turned this far", above=0)
    safe_height_m: float = setting(
        0.06, "m", "transit height above the object's largest extent", low=0
    )
    approach_m: float = setting(
        0.05, "m", "approach and retreat distance before and after contact", low=0
    )
    grasp_depth_m: float = setting(
        0.025, "m", "how deep the fingertips reach past the object's face", above=0
    )
    grasp_clearance_m: float = setting(0.01, "m", "opening beyond the object on each side", low=0)
    gripper_s: float = setting(0.8, "s", "time to open or close the gripper", low=0)
    place_lift_m: float = setting(
        0.002,
        "m",
        "a put-down (regrasp, hand-over) lets the object go this high above the table",
        low=0,
    )
    push_gap_m: float = setting(0.0, "m", "planned gap between fingers and face while pushing")
    push_tilt_deg: float = setting(
        30.0, "deg", "the gripper leans into a push by this angle", low=0, high=90
    )
    face_push_max_deg: float = setting(
        15.0,
        "deg",
        "push on a face, not a corner, when moving this close to its normal",
        low=0,
        high=90,
    )
    push_approach_m: float = setting(
        0.03, "m", "a push starts and ends this far behind the object", low=0
    )
    min_stroke_m: float = setting(
        0.04, "m", "a push changes contact (a new stroke) no more often than this", above=0
    )
    push_settle_s: float = setting(
        1.5, "s", "time at a push's end for the executor to correct the last error", low=0
    )
    push_opening_m: float = setting(
        0.03, "m", "gap between the fingers while pushing (two contacts on the face)", low=0
    )
    limits: Limits = field(default_factory=Limits)

    @classmethod
    def from_parameters(cls, parameters: dict[str, float]) -> Settings:
        """Settings from the flat parameter names of the stage."""
        return settings_from(cls, parameters, limits=settings_from(Limits, parameters))


PARAMETERS = parameters_of(Settings, Limits)
