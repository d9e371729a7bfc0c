"""Time parameterisation of a plan: the waypoints' times stretched, where they must be, so
that no arm joint moves faster or accelerates harder than its limits (docs/planning.md,
"Timing").

The path is the replay's: joint angles interpolated linearly between waypoints. A joint's
velocity on a stretch between two waypoints is its change over the stretch's duration; its
acceleration at a waypoint is the change of velocity over the mean duration of the stretches
on either side. The plan's times are warped by one monotone map shared by every robot (a
hand-over stays in step): each interval between two of the plan's distinct times is
stretched by a factor of at least 1. Passes stretch the intervals under a stretch that is too
fast by the velocity ratio, and those on both sides of a waypoint that accelerates too hard by
the square root of the acceleration ratio (a stretch by s divides velocities by s and
accelerations by s squared), until none is left; a last uniform stretch by what remains
makes the limits hold whatever the passes left. A plan within its limits keeps its times.

Velocity limits are the URDF's (`<limit velocity>`, as PyBullet reads it); URDFs declare no
acceleration, so acceleration limits come from the robot maker's data sheet where the model is
known (`ACCELERATION_LIMITS_RAD_S2`, by URDF file name) and `DEFAULT_ACCELERATION_RAD_S2`
for every joint of any other model.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet as p

from workbench.errors import PlanningError
from workbench.model import Plan
from workbench.robotics.joint_limits import urdf_joint_limits
from workbench.scene import Scene

ACCELERATION_LIMITS_RAD_S2: dict[str, tuple[float, ...]] = {
    # Franka Emika Panda, the maker's data sheet (joints 1-7).
    "panda.urdf": (15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0),
}
"""Joint acceleration limits (rad/s^2) of the robot models whose maker publishes them."""

DEFAULT_ACCELERATION_RAD_S2 = 5.0
"""The acceleration limit of every arm joint of a model without published limits (rad/s^2)."""

PASSES = 60
"""At most this many passes of local stretching before the last uniform stretch."""

_EPSILON_S = 1e-9

RobotPath = tuple[np.ndarray, np.ndarray, list[slice]]
"""A robot's waypoints, one per time: each one's knot index, its joints [waypoint, joint] and
per stretch to the next the knot intervals it spans."""


@dataclass(frozen=True)
class MotionLimits:
    """A robot's arm joints in program order and their velocity (rad/s) and acceleration
    (rad/s^2) limits."""

    names: tuple[str, ...]
    velocity_rad_s: np.ndarray
    acceleration_rad_s2: np.ndarray


def robot_motion_limits(scene: Scene, robot: str) -> MotionLimits:
    """`motion_limits` of one of the scene's robots, its gripper's joints left out."""
    spec = scene.robots[robot]
    return motion_limits(spec.urdf, spec.gripper.finger_joints)


def motion_limits(urdf: Path, fingers: Sequence[str] = ()) -> MotionLimits:
    """The arm joints of `urdf` (revolute and continuous, in URDF order, but the gripper's
    `fingers`) with their limits: velocity from the URDF, acceleration from
    `ACCELERATION_LIMITS_RAD_S2` or the default. Raises PlanningError for a joint without a
    positive velocity limit."""
    names = urdf_joint_limits(urdf, fingers).names
    client = p.connect(p.DIRECT)
    try:
        body = p.loadURDF(str(urdf), useFixedBase=True, physicsClientId=client)
        infos = [
            p.getJointInfo(body, joint, physicsClientId=client)
            for joint in range(p.getNumJoints(body, physicsClientId=client))
        ]
    finally:
        p.disconnect(client)
    velocity = {info[1].decode(): float(info[11]) for info in infos}
    for name in names:
        if not velocity.get(name, 0.0) > 0.0:
            raise PlanningError(
                f"{urdf}: joint '{name}' has no velocity limit (<limit velocity> in the URDF); "
                "a program cannot be timed without one"
            )
    published = ACCELERATION_LIMITS_RAD_S2.get(Path(urdf).name)
    acceleration = published if published and len(published) == len(names) else None
    return MotionLimits(
        names,
        np.array([velocity[name] for name in names]),
        np.array(acceleration or [DEFAULT_ACCELERATION_RAD_S2] * len(names), float),
    )


def joint_velocities(times_s: np.ndarray, joints_rad: np.ndarray) -> np.ndarray:
    """Velocities (rad/s) [sample, joint] of a trajectory interpolated linearly: at each
    waypoint the mean of the velocities of the stretches before and after it; zero at the
    first and the last waypoint. Waypoints at one time (where an operation hands on to the
    next) share the velocity."""
    first = _first_at_each_time(times_s)
    stretch = _stretch_velocities(times_s[first], joints_rad[first])
    velocities = np.zeros((int(first.sum()), joints_rad.shape[1]))
    velocities[1:-1] = 0.5 * (stretch[:-1] + stretch[1:])
    return velocities[np.cumsum(first) - 1]


def peak_ratios(times_s: np.ndarray, joints_rad: np.ndarray, limits: MotionLimits) -> np.ndarray:
    """The largest velocity and acceleration of a trajectory as shares of their limits:
    [velocity ratio, acceleration ratio] (1 is at the limit). Of waypoints at one time, the
    first counts (the others are where an operation hands on to the next)."""
    keep = _first_at_each_time(times_s)
    velocity, acceleration = _ratios(times_s[keep], joints_rad[keep], limits)
    return np.array([velocity.max(initial=0.0), acceleration.max(initial=0.0)])


def time_parameterised(plan: Plan, limits: Mapping[str, MotionLimits]) -> Plan:
    """The plan with its waypoints' times warped so that every robot keeps within `limits`
    (by robot); the waypoints themselves are unchanged. Raises PlanningError when a robot
    moves between two waypoints of the same time."""
    knots = np.unique(np.concatenate([op.times_s for op in plan.operations]))
    robots = {robot: _robot_path(plan, robot, knots) for robot in _moving(plan)}
    stretch = np.ones(max(len(knots) - 1, 0))
    for _ in range(PASSES):
        if not _stretch_pass(stretch, knots, robots, limits):
            break
    stretch *= _remaining(stretch, knots, robots, limits)
    warped = _warped(knots, stretch)
    operations = [
        dataclasses.replace(op, times_s=np.interp(op.times_s, knots, warped))
        for op in plan.operations
    ]
    return dataclasses.replace(plan, operations=operations)


def _moving(plan: Plan) -> list[str]:
    return [robot for robot in plan.robots if any(op.robot == robot for op in plan.operations)]


def _robot_path(plan: Plan, robot: str, knots: np.ndarray) -> RobotPath:
    """A robot's waypoints in time order, one per time: the index of each one's time among
    the knots, its joints, and per stretch to the next the knot intervals it spans (a slice).
    Raises PlanningError when the robot moves between two waypoints of the same time."""
    ops = [op for op in plan.operations if op.robot == robot]
    at = np.searchsorted(knots, np.concatenate([op.times_s for op in ops]))
    joints = np.concatenate([op.joint_positions_rad for op in ops])
    again = np.flatnonzero(np.diff(at) == 0)
    jumps = again[np.any(joints[again + 1] != joints[again], axis=1)]
    if len(jumps):
        raise PlanningError(
            f"the plan moves robot '{robot}' between two waypoints at the same time "
            f"({knots[at[jumps[0]]]:.3f} s): no velocity limit can be kept"
        )
    keep = np.concatenate([[True], np.diff(at) > 0])
    at, joints = at[keep], joints[keep]
    spans = [slice(int(a), int(b)) for a, b in itertools.pairwise(at)]
    return at, joints, spans


def _warped(knots: np.ndarray, stretch: np.ndarray) -> np.ndarray:
    """The knots' times after stretching: each one delayed by what the intervals before it
    gained (exactly its own time before the first stretch)."""
    return knots + np.concatenate([[0.0], np.cumsum((stretch - 1.0) * np.diff(knots))])


def _stretch_pass(
    stretch: np.ndarray,
    knots: np.ndarray,
    robots: Mapping[str, RobotPath],
    limits: Mapping[str, MotionLimits],
) -> bool:
    """One pass of local stretching; True when it stretched anything."""
    stretched = False
    for robot, (at, joints, spans) in robots.items():
        times = _warped(knots, stretch)[at]
        velocity, acceleration = _ratios(times, joints, limits[robot])
        for k in np.flatnonzero(velocity > 1.0):
            stretch[spans[k]] *= velocity[k] * (1 + 1e-6)
            stretched = True
        for k in np.flatnonzero(acceleration > 1.0):
            factor = np.sqrt(acceleration[k]) * (1 + 1e-6)
            stretch[spans[k].start : spans[k + 1].stop] *= factor
            stretched = True
    return stretched


def _remaining(
    stretch: np.ndarray,
    knots: np.ndarray,
    robots: Mapping[str, RobotPath],
    limits: Mapping[str, MotionLimits],
) -> float:
    """The uniform stretch that brings the worst ratio left to 1 (1 when none is over)."""
    worst = 1.0
    for robot, (at, joints, _) in robots.items():
        velocity, acceleration = peak_ratios(_warped(knots, stretch)[at], joints, limits[robot])
        worst = max(worst, velocity * (1 + 1e-6), np.sqrt(acceleration) * (1 + 1e-6))
    return worst


def _first_at_each_time(times_s: np.ndarray) -> np.ndarray:
    """Which waypoints are the first at their time (in time order)."""
    return np.concatenate([[True], np.diff(times_s) > _EPSILON_S])


def _stretch_velocities(times_s: np.ndarray, joints_rad: np.ndarray) -> np.ndarray:
    """Per stretch between consecutive waypoints, the joints' velocities (rad/s); zero over
    a stretch of no duration."""
    durations = np.diff(times_s)
    moves = np.diff(joints_rad, axis=0)
    safe = np.where(durations > _EPSILON_S, durations, 1.0)
    return np.where((durations > _EPSILON_S)[:, None], moves / safe[:, None], 0.0)


def _ratios(
    times_s: np.ndarray, joints_rad: np.ndarray, limits: MotionLimits
) -> tuple[np.ndarray, np.ndarray]:
    """Per stretch, the largest velocity ratio over the joints; per interior waypoint, the
    largest acceleration ratio (both against `limits`)."""
    velocities = _stretch_velocities(times_s, joints_rad)
    durations = np.diff(times_s)
    velocity = np.max(np.abs(velocities) / limits.velocity_rad_s, axis=1, initial=0.0)
    mean_s = 0.5 * (durations[:-1] + durations[1:])
    change = np.diff(velocities, axis=0)
    safe = np.where(mean_s > _EPSILON_S, mean_s, 1.0)
    acceleration = np.where(
        mean_s > _EPSILON_S,
        np.max(np.abs(change) / limits.acceleration_rad_s2, axis=1, initial=0.0) / safe,
        0.0,
    )
    return velocity, acceleration
