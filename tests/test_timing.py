"""The time parameterisation (workbench.robotics.timing): a plan within its joints' limits
keeps its times, one beyond them is stretched until it keeps them, robots stay in step, and a
waypoint's velocity is the mean of the stretches on either side."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.errors import PlanningError
from workbench.model import Operation, Plan
from workbench.robotics.timing import (
    MotionLimits,
    joint_velocities,
    motion_limits,
    peak_ratios,
    time_parameterised,
)
from workbench.urdf import urdf_folders

LIMITS = MotionLimits(("a", "b"), np.array([1.0, 2.0]), np.array([4.0, 4.0]))


def _operation(robot: str, times_s: np.ndarray, joints_rad: np.ndarray) -> Operation:
    samples = len(times_s)
    return Operation(
        kind="transit",
        robot=robot,
        demo="demo",
        segment=None,
        description="move",
        times_s=np.asarray(times_s, float),
        positions_m=np.zeros((samples, 3)),
        quaternions_xyzw=np.tile([0.0, 0.0, 0.0, 1.0], (samples, 1)),
        joint_positions_rad=np.asarray(joints_rad, float),
        gripper_opening_m=np.full(samples, 0.04),
        object_positions_m=np.zeros((samples, 3)),
        object_quaternions_xyzw=np.tile([0.0, 0.0, 0.0, 1.0], (samples, 1)),
        phases=["transit"] * samples,
    )


def _ramp(speed_rad_s: float, samples: int = 21, duration_s: float = 2.0) -> np.ndarray:
    """Joint a moving at `speed` after a smooth start, joint b at half of it."""
    times = np.linspace(0.0, duration_s, samples)
    a = speed_rad_s * (times - duration_s / np.pi * np.sin(np.pi * times / duration_s))
    return np.column_stack([a, a / 2])


def test_a_plan_within_its_limits_keeps_its_times() -> None:
    times = np.linspace(0.0, 2.0, 21)
    plan = Plan("r", ["r"], [_operation("r", times, _ramp(0.4))])
    timed = time_parameterised(plan, {"r": LIMITS})
    assert np.array_equal(timed.operations[0].times_s, times)
    assert np.array_equal(timed.operations[0].joint_positions_rad, _ramp(0.4))


@pytest.mark.parametrize("speed", [1.5, 6.0, 40.0])
def test_a_fast_plan_is_stretched_until_it_keeps_its_limits(speed: float) -> None:
    times = np.linspace(0.0, 2.0, 21)
    plan = Plan("r", ["r"], [_operation("r", times, _ramp(speed))])
    before = peak_ratios(times, _ramp(speed), LIMITS)
    assert before.max() > 1.0  # the plan as made is too fast
    timed = time_parameterised(plan, {"r": LIMITS}).operations[0]
    velocity, acceleration = peak_ratios(timed.times_s, timed.joint_positions_rad, LIMITS)
    assert velocity <= 1.0 and acceleration <= 1.0
    assert max(velocity, acceleration) > 0.5  # stretched at most twice as much as needed
    assert np.all(np.diff(timed.times_s) > 0)


def test_two_robots_stay_in_step() -> None:
    """A stretch of one robot's operation delays the other robot's later one by as much."""
    fast = _operation("r", np.linspace(0.0, 2.0, 21), _ramp(6.0))
    slow = _operation("s", np.linspace(2.5, 4.5, 21), _ramp(0.2))
    plan = Plan("r", ["r", "s"], [fast, slow])
    timed = time_parameterised(plan, {"r": LIMITS, "s": LIMITS})
    gap = timed.operations[1].times_s[0] - timed.operations[0].times_s[-1]
    assert gap == pytest.approx(0.5)
    assert np.allclose(np.diff(timed.operations[1].times_s), 0.1)


def test_a_move_in_no_time_is_refused() -> None:
    joints = np.array([[0.0, 0.0], [0.1, 0.0]])
    plan = Plan("r", ["r"], [_operation("r", np.array([1.0, 1.0]), joints)])
    with pytest.raises(PlanningError, match=r"robot 'r' between two waypoints at the same time"):
        time_parameterised(plan, {"r": LIMITS})


def test_velocities_are_the_mean_of_the_neighbouring_stretches() -> None:
    times = np.array([0.0, 1.0, 1.0, 3.0])
    joints = np.array([[0.0], [1.0], [1.0], [2.0]])
    assert joint_velocities(times, joints)[:, 0].tolist() == [0.0, 0.75, 0.75, 0.0]


def test_the_pandas_limits_come_from_its_urdf_and_data_sheet() -> None:
    limits = motion_limits(urdf_folders()[0] / "franka_panda" / "panda.urdf")
    assert limits.names == tuple(f"panda_joint{k}" for k in range(1, 8))
    assert limits.velocity_rad_s.tolist() == [2.175] * 4 + [2.61] * 3
    assert limits.acceleration_rad_s2.tolist() == [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0]
