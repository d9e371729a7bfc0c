"""The planner's settings, apart from the PyBullet code that uses them (so that registering
the plugin does not load PyBullet)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

from workbench.framework.stages import parameters_of
from workbench.robotics.limits import IKLimits


@dataclass(frozen=True)
class Limits(IKLimits):
    """What every waypoint must achieve: the IK tolerances, clearance from the table, and the
    largest joint move between waypoints."""

    table_margin_m: float = 0.005
    max_joint_step_rad: float = 0.6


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


_DESCRIPTIONS = {
    "carry_speed_m_s": ("m/s", "fastest carry along the demonstrated path"),
    "push_speed_m_s": ("m/s", "pushing speed"),
    "transit_speed_m_s": ("m/s", "speed of motions between operations"),
    "turn_speed_deg_s": ("deg/s", "fastest turn of the gripper"),
    "joint_speed_rad_s": ("rad/s", "fastest joint speed of a transit's swing"),
    "joint_step_rad": ("rad", "largest joint step between samples of a swing"),
    "step_m": ("m", "waypoints are solved each time the gripper moved this far"),
    "step_deg": ("deg", "... or turned this far"),
    "safe_height_m": ("m", "transit height above the object's largest extent"),
    "approach_m": ("m", "approach and retreat distance before and after contact"),
    "grasp_depth_m": ("m", "how deep the fingertips reach past the object's face"),
    "grasp_clearance_m": ("m", "opening beyond the object on each side"),
    "gripper_s": ("s", "time to open or close the gripper"),
    "place_lift_m": (
        "m",
        "a put-down (regrasp, hand-over) lets the object go this high above the table",
    ),
    "push_gap_m": ("m", "planned gap between fingers and face while pushing"),
    "push_tilt_deg": ("deg", "the gripper leans into a push by this angle"),
    "face_push_max_deg": (
        "deg",
        "push on a face, not a corner, when moving this close to its normal",
    ),
    "push_approach_m": ("m", "a push starts and ends this far behind the object"),
    "min_stroke_m": ("m", "a push changes contact (a new stroke) no more often than this"),
    "push_settle_s": ("s", "time at a push's end for the executor to correct the last error"),
    "push_opening_m": ("m", "gap between the fingers while pushing (two contacts on the face)"),
    "position_tolerance_m": ("m", "largest IK position error (checked by FK)"),
    "angle_tolerance_deg": ("deg", "largest IK orientation error (checked by FK)"),
    "joint_margin_rad": ("rad", "a joint closer than this to a limit hits it"),
    "table_margin_m": ("m", "least height of the gripper above the table"),
    "max_joint_step_rad": ("rad", "largest joint move between waypoints"),
    "max_iterations": ("", "IK iterations per pass"),
    "residual_m": ("m", "IK stops below this residual"),
}
PARAMETERS = parameters_of({**asdict(Settings()), **asdict(Limits())}, _DESCRIPTIONS)
