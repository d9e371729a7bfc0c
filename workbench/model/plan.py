"""The robot plan: ordered operations, each a timed gripper path with its joint trajectory."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from workbench.model.codec import Record, array_field


@dataclass(eq=False)
class Operation(Record):
    """One robot operation (e.g. pick_place, push, transit, regrasp), sampled at `times_s`.

    Gripper poses are in the operating robot's own base frame: `positions_m` [sample, xyz]
    and `quaternions_xyzw`; `joint_positions_rad` [sample, joint]; `gripper_opening_m` is the
    distance between the fingers (0 closes them with the executor's force). `object_positions_m`
    and `object_quaternions_xyzw` say where the object should be at each sample, in the same
    robot frame. `phases` names what each sample belongs to (transit, approach, grasp, carry,
    release, push, settle, retreat). `segment` indexes the demonstration's segments, or is None
    for motions between segments.
    """

    kind: str
    robot: str
    demo: str
    segment: int | None
    description: str
    times_s: np.ndarray = array_field(float, (-1,))
    positions_m: np.ndarray = array_field(float, (-1, 3))
    quaternions_xyzw: np.ndarray = array_field(float, (-1, 4))
    joint_positions_rad: np.ndarray = array_field(float, (-1, -1))
    gripper_opening_m: np.ndarray = array_field(float, (-1,))
    object_positions_m: np.ndarray = array_field(float, (-1, 3))
    object_quaternions_xyzw: np.ndarray = array_field(float, (-1, 4))
    phases: list[str] = field(default_factory=list)

    def check(self) -> None:
        samples = len(self.times_s)
        if samples == 0:
            raise ValueError("Operation.times_s: expected at least one sample")
        if len(self.phases) != samples:
            raise ValueError(f"Operation.phases: expected {samples} samples like times_s")
        for name in (
            "positions_m",
            "quaternions_xyzw",
            "joint_positions_rad",
            "gripper_opening_m",
            "object_positions_m",
            "object_quaternions_xyzw",
        ):
            if len(getattr(self, name)) != samples:
                raise ValueError(f"Operation.{name}: expected {samples} samples like times_s")


@dataclass(frozen=True, eq=False)
class Carry(Record):
    """One carry of the object by the demonstrator's hand: frame indices of the hand's approach
    start, grasp, release and retreat end; the object's segment it holds; the opening it holds
    with (m, NaN when the hand's opening is unknown while it carries); whether the grasp and
    release were seen in the opening (else they are the object's start and stop)."""

    segment: int
    approach_start: int
    grasp: int
    release: int
    retreat_end: int
    holding_opening_m: float
    from_opening: bool


@dataclass(eq=False)
class Plan(Record):
    """Operations in execution order; `robots` lists every robot that takes part; `demo` is the
    demonstration planned for; `carries` the hand's carries a planner that follows the hand
    followed (empty for other planners). Files without `demo` or `carries` load with "" and
    an empty list."""

    reference_robot: str
    robots: list[str]
    operations: list[Operation]
    demo: str = ""
    carries: list[Carry] = field(default_factory=list)

    def check(self) -> None:
        for operation in self.operations:
            if operation.robot not in self.robots:
                raise ValueError(f"Plan.operations: robot '{operation.robot}' is not in robots")
