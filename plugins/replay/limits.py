"""The arm joints' limits in the simulated cell, and how near them the replay lets a joint come."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as p

from workbench.robotics.limits import IKLimits
from workbench.simulation.cell import Cell

# A loop's command this near a joint limit is not sent: the planner's own margin.
LIMIT_MARGIN_RAD = IKLimits().joint_margin_rad
# A joint this near its limit in the simulation is a joint-limit event: it has reached it.
LIMIT_REACHED_RAD = 0.005


@dataclass(frozen=True)
class JointLimits:
    """A robot's arm joints in the simulation: indices, names, lower and upper limits (rad)."""

    joints: tuple[int, ...]
    names: tuple[str, ...]
    lower_rad: np.ndarray
    upper_rad: np.ndarray

    @classmethod
    def of(cls, cell: Cell, name: str) -> JointLimits:
        robot = cell.robots[name]
        infos = [
            p.getJointInfo(robot.body, joint, physicsClientId=cell.client)
            for joint in robot.kinematics.arm_joints
        ]
        return cls(
            tuple(info[0] for info in infos),
            tuple(info[1].decode() for info in infos),
            np.array([info[8] for info in infos]),
            np.array([info[9] for info in infos]),
        )

    def near(self, angles_rad: np.ndarray, margin_rad: float) -> np.ndarray:
        """Whether each arm joint's angle lies within `margin_rad` of a limit."""
        return (angles_rad < self.lower_rad + margin_rad) | (
            angles_rad > self.upper_rad - margin_rad
        )
