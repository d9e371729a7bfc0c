"""The outcome of replaying a plan in simulation, compared with the demonstration."""

from __future__ import annotations

import dataclasses
import glob
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from workbench.errors import DataFileError
from workbench.geometry import matrix_from_pose, rotation_angle_deg
from workbench.io import read_json, read_npz, write_json, write_npz
from workbench.model.codec import Record, array_field, decode_record, encode
from workbench.model.joint_trajectory import (
    CSV_PREFIX,
    RobotTrajectory,
    read_trajectory_csv,
    trajectory_csv_name,
    write_trajectory_csv,
)
from workbench.model.paths import PosePath
from workbench.model.world import World


def beside(path: Path, suffix: str) -> Path:
    """A file beside a result's JSON `path`, named by its stem: replay.json's
    replay_poses.csv, replay_of_program.json's replay_of_program_poses.csv, ..."""
    return path.with_name(f"{path.stem}_{suffix}")


SEPARATE_FIELDS = ("path", "snapshot_times_s", "snapshots", "commands")
NO_FRAMES = {"times_s": np.zeros(0), "frames": np.zeros((0, 0, 0, 3), np.uint8)}


def pose_at_time(path: PosePath, time_s: float) -> np.ndarray:
    """The pose (4x4) of a sampled path at its last sample at or before `time_s` (its first
    sample for an earlier time)."""
    index = max(int(np.searchsorted(path.times_s, time_s, side="right")) - 1, 0)
    return matrix_from_pose(path.positions_m[index], path.quaternions_xyzw[index])


@dataclass(eq=False)
class GoalError(Record):
    """How far the replayed object ended from a goal pose (`goal`: truth or reconstructed)."""

    goal: str
    position_error_m: float
    orientation_error_deg: float

    @classmethod
    def between(cls, goal: str, T_reached: np.ndarray, T_goal: np.ndarray) -> GoalError:
        """The error of the pose `T_reached` (4x4) from the pose `T_goal` (4x4)."""
        return cls(
            goal,
            float(np.linalg.norm(T_reached[:3, 3] - T_goal[:3, 3])),
            float(rotation_angle_deg(T_reached[:3, :3], T_goal[:3, :3])),
        )

    @classmethod
    def of_final(cls, goal: str, T_final: np.ndarray, target: PosePath) -> GoalError:
        """The error of the final pose `T_final` (4x4) from the target path's last valid pose."""
        last = int(np.flatnonzero(target.valid)[-1])
        T_goal = matrix_from_pose(target.positions_m[last], target.quaternions_xyzw[last])
        return cls.between(goal, T_final, T_goal)


@dataclass(eq=False)
class SegmentDeviation(Record):
    """How the replayed object followed one segment of the demonstration.

    `mean_m` / `max_m`: distance from each demonstrated position of the segment to the nearest
    replayed one while the segment's operations ran; `mean_deg` / `max_deg`: the angle between
    each demonstrated orientation and the replayed orientation at that same nearest sample.
    `end_errors` are the replayed pose at `end_time_s` (when the next segment's first operation
    starts, else the end of the replay) against the pose at the segment's last valid frame
    `end_frame`: the demonstrated one ("reconstructed") and, where the scene has truth, the true
    one ("truth"). NaN, -1 and no end errors: no operation of the plan follows the segment
    (or a replay.json written before these figures existed).
    """

    segment: int
    kind: str
    mean_m: float
    max_m: float
    mean_deg: float = math.nan
    max_deg: float = math.nan
    end_frame: int = -1
    end_time_s: float = math.nan
    end_errors: list[GoalError] = field(default_factory=list)

    def end_error(self, goal: str) -> GoalError | None:
        """The end pose error against `goal` ("reconstructed", "truth"), if measured."""
        return next((error for error in self.end_errors if error.goal == goal), None)


@dataclass(eq=False)
class Shortfall(Record):
    """A segment whose replayed end pose missed the demonstrated one by more than the
    executor's tolerance: how far, and why as far as the replay knows (`cause`, "no cause
    recorded" when it knows nothing)."""

    segment: int
    kind: str
    position_error_m: float
    orientation_error_deg: float
    cause: str

    def text(self) -> str:
        """One line: "segment 2 (constrained) ended 4.1 mm, 10.0 deg off: <cause>"."""
        return (
            f"segment {self.segment} ({self.kind}) ended {1000 * self.position_error_m:.1f} mm, "
            f"{self.orientation_error_deg:.1f} deg off: {self.cause}"
        )


@dataclass(eq=False)
class ReplayEvent(Record):
    """Something that happened during the replay (contact lost, joint limit, collision)."""

    time_s: float
    kind: str
    robot: str | None
    detail: str


@dataclass(eq=False)
class ReplayResult(Record):
    """Replay of one demonstration's plan; `path` is the object's simulated pose path.

    `max_slip_m` is the largest motion of the object relative to the hand while held;
    `feedback_used` says whether pushes, regrasps or hand-overs corrected themselves from the
    object's observed pose;
    `uncalibrated_error_m` is how far the tool would have missed its planned positions (the
    largest miss while touching the object) had the plan been made in true coordinates instead
    of the robots' own reported frames: the error that calibrating in the robot's frame cancels.
    `snapshots` [K, H, W, 3] are rendered RGB frames of the replay at `snapshot_times_s` [K].
    `world` is the world the replay was simulated in (where the object started).
    `feedback_sensing` is what the feedback saw of the object: "vision", "exact" (the
    simulator's pose, and what files written before it was recorded ran) or "none".
    `shortfalls` are the segments whose end pose the physics did not reach (none in a
    replay.json written before they were recorded).
    `commands` are per robot the joints and openings the replay commanded, feedback
    included: replayed as a trajectory CSV, they move the robots as this replay did.
    """

    demo: str
    goal_errors: list[GoalError]
    segment_deviations: list[SegmentDeviation]
    events: list[ReplayEvent]
    max_slip_m: float
    feedback_used: bool
    uncalibrated_error_m: float
    path: PosePath
    snapshot_times_s: np.ndarray = array_field(float, (-1,))
    snapshots: np.ndarray = array_field(np.uint8, (-1, -1, -1, 3))
    world: World | None = None
    feedback_sensing: str = "exact"
    shortfalls: list[Shortfall] = field(default_factory=list)
    commands: dict[str, RobotTrajectory] = field(default_factory=dict)

    def save(self, path: Path) -> None:
        """Write replay.json (or another name) and, beside it, the object path as
        replay_poses.csv and the snapshots as replay_frames.npz (named by the JSON's stem), so
        that a program's replay beside the run's leaves the run's files as they were; each
        robot's commands as <stem>_trajectory_<robot>.csv."""
        self.path.save(beside(path, "poses.csv"))
        for robot, commands in self.commands.items():
            write_trajectory_csv(commands, beside(path, trajectory_csv_name(robot)))
        write_npz(
            beside(path, "frames.npz"),
            {"times_s": self.snapshot_times_s, "frames": self.snapshots},
        )
        fields = {
            f.name: encode(getattr(self, f.name))
            for f in dataclasses.fields(self)
            if f.name not in SEPARATE_FIELDS
        }
        write_json(path, fields)

    @classmethod
    def load(cls, path: Path) -> ReplayResult:
        """Read replay.json (or another name), its poses, frames and commands (no snapshots
        or commands when their files are absent)."""
        object_path = PosePath.load(beside(path, "poses.csv"))
        prefix = beside(path, CSV_PREFIX).name
        commands = {
            file.stem.removeprefix(prefix): file
            for file in sorted(path.parent.glob(f"{glob.escape(prefix)}*.csv"))
        }
        frames_path = beside(path, "frames.npz")
        frames = read_npz(frames_path) if frames_path.exists() else NO_FRAMES
        try:
            return decode_record(
                cls,
                read_json(path),
                path=object_path,
                snapshot_times_s=frames["times_s"],
                snapshots=frames["frames"],
                commands={
                    robot: read_trajectory_csv(file, [robot]) for robot, file in commands.items()
                },
            )
        except (ValueError, TypeError, KeyError) as error:
            raise DataFileError(f"{path}: {error}") from None
