"""The pieces a plan is built from: samples of a gripper motion being built, a solved leg of
one arm, the robots' states, and the timing of poses and joint steps."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from workbench.robotics.arm import Arm, WaypointFailure


@dataclass
class Samples:
    """A gripper motion being built: tool poses (reference frame), commanded openings, the
    opening the fingers really take (for collision checks), durations from the previous
    sample, and where the object stands meanwhile (`object_pose` until told otherwise)."""

    object_pose: np.ndarray
    poses: list[np.ndarray] = field(default_factory=list)
    commands_m: list[float] = field(default_factory=list)
    openings_m: list[float] = field(default_factory=list)
    durations_s: list[float] = field(default_factory=list)
    objects: list[np.ndarray] = field(default_factory=list)
    hints: list[np.ndarray | None] = field(default_factory=list)
    phases: list[str] = field(default_factory=list)
    phase: str = "transit"

    def add(
        self,
        poses: np.ndarray,
        command_m: float | np.ndarray,
        opening_m: float | np.ndarray,
        durations_s: np.ndarray,
        objects: np.ndarray | None = None,
        hints: np.ndarray | None = None,
    ) -> None:
        """Add poses [K, 4, 4] in the current phase; openings are one for all or one each."""
        if len(poses) == 0:
            return
        objects = np.repeat(self.object_pose[None], len(poses), 0) if objects is None else objects
        hints = [None] * len(poses) if hints is None else list(hints)
        commands = np.broadcast_to(command_m, len(poses)).tolist()
        openings = np.broadcast_to(opening_m, len(poses)).tolist()
        self.poses += list(poses)
        self.commands_m += commands
        self.openings_m += openings
        self.durations_s += [float(duration) for duration in durations_s]
        self.objects += list(objects)
        self.hints += hints
        self.phases += [self.phase] * len(poses)
        self.object_pose = objects[-1]

    def hold(self, command_m: float, opening_m: float, duration_s: float) -> None:
        """Stay at the last pose while the gripper moves to a new opening."""
        hint = None if self.hints[-1] is None else np.array([self.hints[-1]])
        self.add(
            np.array([self.poses[-1]]), command_m, opening_m, np.array([duration_s]), None, hint
        )

    @property
    def last(self) -> np.ndarray:
        return self.poses[-1]


@dataclass
class RobotState:
    """Where a robot stands while the plan is built."""

    joints_rad: np.ndarray
    opening_m: float


@dataclass
class Leg:
    """A candidate motion of one arm, solved: its samples and joints."""

    arm: Arm
    samples: Samples
    joints_rad: np.ndarray


@dataclass(frozen=True)
class Attempt:
    """One way to do an operation: what a failure calls it (`label`), the operation's
    description, and how to solve its leg (raises WaypointFailure when it cannot be done)."""

    label: str
    description: str
    solve: Callable[[], Leg]


def durations(poses: np.ndarray, speed_m_s: float, turn_deg_s: float) -> np.ndarray:
    """Time [K] to reach each pose from the previous one (0 for the first) at the given
    speeds."""
    moved = np.r_[0.0, np.linalg.norm(np.diff(poses[:, :3, 3], axis=0), axis=1)]
    relative = np.einsum("kji,kjl->kil", poses[:-1, :3, :3], poses[1:, :3, :3])
    turned = (
        np.r_[0.0, np.degrees(Rotation.from_matrix(relative).magnitude())]
        if len(poses) > 1
        else np.zeros(1)
    )
    return np.maximum(moved / speed_m_s, turned / turn_deg_s)


def joint_steps(start_rad: np.ndarray, end_rad: np.ndarray, step_rad: float) -> np.ndarray:
    """Joint vectors from `start_rad` (excluded) to `end_rad` (included), at most `step_rad`
    apart in every joint."""
    count = max(int(np.ceil(np.max(np.abs(end_rad - start_rad)) / step_rad)), 1)
    return np.linspace(start_rad, end_rad, count + 1)[1:]


def offset_along(T: np.ndarray, axis: int, distance_m: float) -> np.ndarray:
    """A pose moved `distance_m` along its own axis (0 x, 1 y, 2 z)."""
    moved = T.copy()
    moved[:3, 3] += T[:3, axis] * distance_m
    return moved


def check_ends(arm: Arm, tools: np.ndarray, opening_m: float) -> None:
    """Raise WaypointFailure unless the arm reaches the first and last tool poses of a
    contact: a quick test before a whole leg is solved."""
    for phase, index in (("first contact", 0), ("last contact", len(tools) - 1)):
        try:
            arm.solve(tools[index], opening_m, arm.start_rad)
        except WaypointFailure as error:
            error.waypoint, error.phase = index, phase
            raise
