"""The world a replay is simulated in, and a replay graded against the scene's truth/.

The pipeline builds the executor's `World` here (where the carton truly starts: from
truth/<demo>/poses.csv when the scene has it, otherwise from the reconstruction) and, after
the replay, adds its error from the true goal. No stage reads truth/ itself. Only
truth/<demo>/poses.csv is needed: a scene whose truth/ lacks the other files still runs.
"""

from __future__ import annotations

import csv
import dataclasses
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from workbench.errors import DataFileError
from workbench.geometry import rotation_angle_deg
from workbench.model import GoalError, PosePath, ReplayResult, World

POSE_COLUMNS = ("t", "x", "y", "z", "qx", "qy", "qz", "qw")


def true_poses_path(scene_root: Path, demo: str) -> Path:
    """truth/<demo>/poses.csv of a scene (it may not exist)."""
    return Path(scene_root) / "truth" / demo / "poses.csv"


def load_true_poses(scene_root: Path, demo: str) -> PosePath | None:
    """The demonstration's true poses (every frame valid); None when the scene has none."""
    path = true_poses_path(scene_root, demo)
    if not path.is_file():
        return None
    with path.open(encoding="utf-8") as stream:
        rows = list(csv.DictReader(stream))
    try:
        frames = np.array([int(row["frame"]) for row in rows])
        values = np.array([[float(row[key]) for key in POSE_COLUMNS] for row in rows])
    except (KeyError, TypeError, ValueError) as error:
        raise DataFileError(
            f"{path}: expected the columns frame,{','.join(POSE_COLUMNS)} ({error!r})"
        ) from None
    values = values.reshape(-1, len(POSE_COLUMNS))
    return PosePath(frames, values[:, 0], values[:, 1:4], values[:, 4:8], np.ones(len(rows), bool))


def world_of(scene_root: Path, demo: str, poses: PosePath) -> World:
    """The world to replay a demonstration in: the carton at its true start when the scene
    has truth/<demo>/poses.csv, else at the first valid reconstructed pose (`poses`)."""
    truth = load_true_poses(scene_root, demo)
    if truth is None:
        return World.starting_at(poses, "reconstruction")
    return World.starting_at(truth, "truth")


def goal_error(goal: str, replayed: PosePath, target: PosePath) -> GoalError:
    """How far the replayed path's last pose ended from the target's last valid pose."""
    last = int(np.flatnonzero(target.valid)[-1])
    rotations = Rotation.from_quat([replayed.quaternions_xyzw[-1], target.quaternions_xyzw[last]])
    return GoalError(
        goal,
        float(np.linalg.norm(replayed.positions_m[-1] - target.positions_m[last])),
        float(rotation_angle_deg(*rotations.as_matrix())),
    )


def graded_against_truth(result: ReplayResult, scene_root: Path) -> ReplayResult:
    """The replay with its error from the true goal ("truth") added after the others, when the
    scene has truth/<demo>/poses.csv; unchanged otherwise."""
    truth = load_true_poses(scene_root, result.demo)
    if truth is None:
        return result
    errors = [error for error in result.goal_errors if error.goal != "truth"]
    return dataclasses.replace(
        result, goal_errors=[*errors, goal_error("truth", result.path, truth)]
    )
