"""Planner `pick-push`: pushes for constrained segments, pick-and-place for unconstrained ones,
transit motions between them, regrasps and hand-overs. See docs/planning.md."""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

from workbench.hookspecs import hookimpl
from workbench.stages import StageImplementation, parameters_of
from workbench_plugins.planning.settings import Limits, Settings

WORKBENCH_HOOK_API = 1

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


def _planner(**parameters: Any) -> Any:
    from workbench_plugins.planning.pickpush import PickPushPlanner  # loads PyBullet

    return PickPushPlanner(**parameters)


@hookimpl
def workbench_planners() -> list[StageImplementation]:
    """The default planner, `pick-push`."""
    return [
        StageImplementation(
            "pick-push",
            _planner,
            "pushes for constrained segments, pick-and-place for unconstrained ones, with "
            "transits, regrasps and hand-overs",
            PARAMETERS,
        )
    ]
