"""The hand-off from a push's feedback loop back to the plan.

A push's loop moves the fingers off the plan's poses by what the carton does under them: a
contact that slid along a face ends with the fingers where the carton took them, not where the
plan put them. The plan's next command is where the fingers would be had the carton gone
exactly as planned; sent at once, it moves the fingers across that difference within a few
physics steps, through the carton they have just let go of. So the push's retreat keeps the
loop's last offset of the hand from its planned pose, in the hand's own frame, and the robot's
next phase of motion (its next operation's first: the lift away from the table) draws it to
none: the plan's retreat and lift, from where the loop left the fingers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from workbench.model import Operation, Plan
from workbench.simulation.cell import Kinematics, UnreachableError


@dataclass(frozen=True)
class Handoff:
    """The offset of the hand from its planned pose that a loop left, held until `hold_until_s`
    and drawn to none by `fade_until_s`."""

    kinematics: Kinematics
    T_planned_from_commanded: np.ndarray
    hold_until_s: float
    fade_until_s: float

    @classmethod
    def after(
        cls,
        kinematics: Kinematics,
        commanded_rad: np.ndarray,
        planned_rad: np.ndarray,
        window: tuple[float, float],
    ) -> Handoff:
        """The hand-off from a loop whose last command was `commanded_rad` where the plan
        commands `planned_rad`; held and faded over `window` (start and end of the fade)."""
        T_planned = kinematics.T_robot_from_hand(planned_rad)
        T_commanded = kinematics.T_robot_from_hand(commanded_rad)
        return cls(kinematics, np.linalg.inv(T_planned) @ T_commanded, *window)

    def active(self, time_s: float) -> bool:
        return time_s < self.fade_until_s

    def command(self, time_s: float, planned_rad: np.ndarray, seed_rad: np.ndarray) -> np.ndarray:
        """Joints putting the hand at its planned pose with the offset's share of now."""
        share = 1.0
        if time_s > self.hold_until_s and np.isfinite(self.fade_until_s):
            span = self.fade_until_s - self.hold_until_s
            share = max(self.fade_until_s - time_s, 0.0) / span
        T_hand = self.kinematics.T_robot_from_hand(planned_rad) @ blend_pose(
            np.eye(4), self.T_planned_from_commanded, share
        )
        try:
            return self.kinematics.angles_for_hand(T_hand, seed_rad)
        except UnreachableError:
            return planned_rad


def handoff_window(op: Operation, plan: Plan) -> tuple[float, float]:
    """When a loop's offset is held until (the end of `op`) and drawn to none by (the end of
    the first phase of the robot's next operation; never, when `op` is its last)."""
    later = [
        other
        for other in plan.operations
        if other.robot == op.robot and other.times_s[0] >= op.times_s[-1] and other is not op
    ]
    if not later:
        return op.times_s[-1], np.inf
    following = min(later, key=lambda other: other.times_s[0])
    first = np.flatnonzero(np.asarray(following.phases) != following.phases[0])
    end = following.times_s[first[0] - 1] if len(first) else following.times_s[-1]
    return op.times_s[-1], float(max(end, op.times_s[-1] + 1e-6))


def blend_pose(start: np.ndarray, end: np.ndarray, fraction: float) -> np.ndarray:
    """The pose `fraction` of the way from `start` to `end`."""
    rotations = Rotation.from_matrix(np.stack([start[:3, :3], end[:3, :3]]))
    step = Rotation.from_rotvec(fraction * (rotations[0].inv() * rotations[1]).as_rotvec())
    blended = np.eye(4)
    blended[:3, :3] = (rotations[0] * step).as_matrix()
    blended[:3, 3] = start[:3, 3] + fraction * (end[:3, 3] - start[:3, 3])
    return blended
